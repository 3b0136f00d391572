"""
The model mismatch that makes feedback decoupling oscillate (the paper's Fig. 8).

Offline core (nonlinear plant, sensor model, 0.57 deg start), three tables:

1. the 40 plants of the robustness sweep's 10 % draws (``msbs_analysis.sweep.draw_factors(0.1, 40,
   0)``, applied to the plant as the sweep does) run for 4 s instead of the sweep's 1 s: end
   peak-to-peak in 0.5-1 s (the transient the sweep judges) and in 3-4 s, the 150 Hz line,
   stop contact after 1 s;
2. single factors on the controller's model (4 s): end peak-to-peak in 3-4 s, contact;
3. the controller's model inductance over-estimated by a factor: the spectral line above 50 Hz
   over 2-3 s (frequency, amplitude per end), mean end heights, share of the time at the voltage
   limit, contact.

    PYTHONPATH=src/msbs_core:src/msbs_analysis python benchmarks/decoupling_mismatch.py
"""

import numpy as np

from msbs_analysis.spectrum import dominant_vibration
from msbs_core.params import load_params
from msbs_core.simulation import simulate
from msbs_analysis.sweep import draw_factors


def _line(run, start, stop):
    window = (run.t >= start) & (run.t < stop)
    return [dominant_vibration(run.t[window], run.z_true[window, end], threshold=1e-6,
                               f_min=50.0) for end in (0, 1)]


def main():
    """Print the three tables."""
    params = load_params()
    _draws(params)
    print()
    print('controller model factor | p-p 3-4 s front/rear [um] | contact')
    for name, values in (('inductance', (0.3, 0.5, 2.0, 8.0, 13.0)),
                         ('stiffness', (0.3, 1.5, 2.5, 4.0)), ('resistance', (2.0, 5.0, 10.0)),
                         ('current_gain', (0.5, 2.0, 4.0)), ('mass', (0.7, 1.4)),
                         ('inertia', (0.6, 1.5))):
        for value in values:
            with np.errstate(all='ignore'):
                run = simulate(params, strategy='feedback_decoupling', duration=4.0,
                               pitch0_deg=0.57, seed=1,
                               controller_params=params.mismatched(**{name: value}))
            late = np.ptp(run.z_true[run.t >= 3.0], axis=0) * 1e6
            print(f'{name} {value:g} | {late[0]:.0f} / {late[1]:.0f} | '
                  f'{bool(run.contact.any())}')
    _inductance(params)


def _draws(params):
    print('draw | factors | p-p 0.5-1 s [um] | p-p 3-4 s front/rear [um] | line > 50 Hz [um] '
          '| contact after 1 s')
    for i, factors in enumerate(draw_factors(0.1, 40, 0)):
        with np.errstate(all='ignore'):
            run = simulate(params.mismatched(**factors), strategy='feedback_decoupling',
                           duration=4.0, pitch0_deg=0.57, controller_params=params, seed=i)
        t, z = run.t, run.z_true
        early = np.ptp(z[(t >= 0.5) & (t < 1.0), 0]) * 1e6
        late = np.ptp(z[t >= 3.0], axis=0) * 1e6
        line = max(v.amplitude for v in _line(run, 3.0, 4.0)) * 1e6
        text = ' '.join(f'{k[:4]}={v:.2f}' for k, v in factors.items())
        print(f'{i:4d} | {text} | {early:7.0f} | {late[0]:5.0f} / {late[1]:5.0f} | '
              f'{line:6.2f} | {bool(run.contact[t >= 1.0].any())}')


def _inductance(params):
    print()
    print('L model / L plant | line front [Hz, um] | line rear [Hz, um] | mean front/rear [um] '
          '| at the voltage limit | contact')
    for factor in (1.0, 8.0, 12.0, 14.0, 16.0, 20.0, 30.0):
        run = simulate(params, strategy='feedback_decoupling', duration=3.0, pitch0_deg=0.57,
                       controller_params=params.mismatched(inductance=factor), seed=1)
        front, rear = _line(run, 2.0, 3.0)
        mean = run.z_true[run.t >= 2.0].mean(axis=0) * 1e6
        sat = run.voltage_saturated[run.t >= 2.0].mean()
        print(f'{factor:17.1f} | {front.frequency:5.1f} {front.amplitude * 1e6:6.2f} | '
              f'{rear.frequency:5.1f} {rear.amplitude * 1e6:6.2f} | {mean[0]:6.1f} / '
              f'{mean[1]:6.1f} | {sat:5.2f} | {bool(run.contact.any())}')


if __name__ == '__main__':
    main()
