"""
How geometric recovers when switched in live out of the pid limit cycle (scenario 4's case).

Offline core (same plant, sensor and controller modules as the graph): pid from 0.57 deg for
2 s (a sustained anti-phase limit cycle), then a live switch to geometric at several phases of
the cycle; prints, per switch time, the largest |pitch| after the switch, |pitch| 0.5 s and
1.5 s after it, whether an end touched a stop, and the voltage step at the switch.

    PYTHONPATH=src/msbs_core python benchmarks/switch_recovery.py
"""

import numpy as np

from msbs_core.params import load_params
from msbs_core.simulation import simulate


def main():
    """Print the recovery table."""
    params = load_params()
    print('switch [s] | max |pitch| after [deg] | |pitch| +0.5 s | |pitch| +1.5 s | contact '
          '| voltage step [V]')
    for t_switch in (2.0, 2.004, 2.007, 2.0123, 2.02):
        run = simulate(params, strategy='pid', duration=t_switch + 1.6, variant='nonlinear',
                       pitch0_deg=0.57, seed=1, switch_at=[(t_switch, 'geometric')])
        t = run.t
        k = int(np.searchsorted(t, t_switch))
        pitch = np.degrees(np.abs(run.pitch))
        after = t >= t_switch
        at = [int(np.searchsorted(t, t_switch + d)) for d in (0.5, 1.5)]
        contact = bool(np.any(run.contact[after]))
        step = float(np.max(np.abs(run.voltage[k + 1] - run.voltage[k])))
        print(f'{t_switch:10.4f} | {pitch[after].max():22.3f} | {pitch[at[0]]:14.3f} | '
              f'{pitch[at[1]]:14.3f} | {str(contact):7s} | {step:.2f}')


if __name__ == '__main__':
    main()
