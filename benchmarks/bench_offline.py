"""
Offline closed-loop figures of every strategy (the table of docs/control.md).

Run from the repository root:

    PYTHONPATH=src/msbs_core .venv/bin/python benchmarks/bench_offline.py

Each row is one :func:`msbs_core.simulation.simulate` run (plant + sensor model + controller,
no ROS) from 0.57 deg initial pitch, seed 1, 3 s. Figures (pitch in degrees, ends in mm):
settling time into the 2 % band of the initial offset (inf = never), overshoot in % of the
initial offset, peak-to-peak pitch and end motion over the last second, the front/rear phase
at the dominant frequency of the last second, and the wall time of the run.
"""

import math
import time

import numpy as np

from msbs_core.control.controller import EstimatorSettings
from msbs_core.params import load_params
from msbs_core.simulation import response_metrics, simulate

PITCH0 = 0.57
DURATION = 3.0


def _dominant(t, a, b):
    fa = np.fft.rfft(a - a.mean())
    fb = np.fft.rfft(b - b.mean())
    k = int(np.argmax(np.abs(fa[1:]))) + 1
    return np.fft.rfftfreq(len(a), t[1] - t[0])[k], math.degrees(np.angle(fa[k] / fb[k]))


def main():
    """Print the Markdown table."""
    params = load_params()
    wrong = params.mismatched(mass=1.15, inertia=0.85, stiffness=1.3, current_gain=0.9,
                              resistance=1.2, inductance=0.8)
    paper_filter = EstimatorSettings(load_std=0.0)      # the 6-state filter, no load states
    runs = [('pid', 'nonlinear', None, None), ('geometric', 'nonlinear', None, None),
            ('feedback_decoupling', 'nonlinear', None, None), ('pid', 'linear', None, None),
            ('feedback_decoupling', 'linear', None, None),
            ('feedback_decoupling', 'linear', wrong, None),
            ('feedback_decoupling', 'linear', wrong, paper_filter),
            ('geometric', 'nonlinear', wrong, None)]
    print('| strategy | plant | controller model | settling 2 % [s] | overshoot [%] | '
          'pitch p-p last 1 s [deg] | front end p-p last 1 s [mm] | mean end error last 1 s '
          '[um] | front/rear phase, freq | voltage saturated [%] | wall [s] |')
    print('|' + '---|' * 11)
    for strategy, variant, model, estimator in runs:
        t0 = time.perf_counter()
        r = simulate(params, strategy=strategy, variant=variant, duration=DURATION,
                     pitch0_deg=PITCH0, seed=1, controller_params=model, estimator=estimator)
        wall = time.perf_counter() - t0
        pitch = np.degrees(r.pitch)
        m = response_metrics(r.t, pitch, initial=PITCH0, window=1.0)
        last = r.t >= DURATION - 1.0
        zf, zr = r.z_true[last].T
        freq, phase = _dominant(r.t[last], zf, zr)
        osc = np.ptp(zf) > 1e-4
        phase_text = f'{phase:+.0f} deg at {freq:.0f} Hz' if osc else 'no oscillation'
        mean_err = np.max(np.abs(r.z_true[last].mean(axis=0))) * 1e6
        label = ('mismatched' if model else 'exact') + (', no load states' if estimator else '')
        print(f'| {strategy} | {variant} | {label} | '
              f'{m.settling_time:.3f} | {m.overshoot_percent:.2f} | '
              f'{m.residual_peak_to_peak:.4f} | {np.ptp(zf) * 1e3:.3f} | {mean_err:.1f} | '
              f'{phase_text} | {100 * r.voltage_saturated[last].mean():.0f} | {wall:.1f} |')


if __name__ == '__main__':
    main()
