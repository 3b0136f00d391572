"""
Live switches out of the pid limit cycle into geometric and feedback_decoupling (scenario 4).

Offline core (same plant, sensor and controller modules as the graph): pid from 0.57 deg for
2 s (a sustained anti-phase limit cycle), then a switch request at every STEP over one period
of the cycle; prints, per request time and target, how long the switch waited for a braking
phase, the largest |pitch| after the request, whether an end touched a stop, the time until
both ends stay within 50 um of their setpoints and the voltage step at the switch.

    PYTHONPATH=src/msbs_core python benchmarks/switch_recovery.py [STEP_S]
"""

import argparse

import numpy as np

from msbs_core.params import load_params
from msbs_core.simulation import simulate


def main(step=0.002):
    """Print the recovery table."""
    params = load_params()
    dt = params.timing.control_period
    print('target | request [s] | waited [ms] | max |pitch| after [deg] | contact | '
          'within 50 um after [s] | voltage step [V]')
    print('|'.join(['---'] * 7))
    for target in ('geometric', 'feedback_decoupling'):
        worst = [0.0, 0.0]
        for t_switch in np.arange(2.0, 2.028 + 1e-9, step):
            run = simulate(params, strategy='pid', duration=t_switch + 0.5, seed=1,
                           pitch0_deg=0.57, switch_at=[(t_switch, target)])
            k = int(np.searchsorted(run.t, t_switch - 1e-12))
            first = run.switches[0].step
            pitch = np.degrees(np.abs(run.pitch[k:]))
            err = np.max(np.abs(run.z_true[k:]), axis=1)
            outside = np.nonzero(err > 50e-6)[0]
            settle = 0.0 if outside.size == 0 else (outside[-1] + 1) * dt
            jump = float(np.max(np.abs(run.voltage[first] - run.voltage[first - 1])))
            worst = [max(worst[0], pitch.max()), max(worst[1], settle)]
            print(f'{target} | {t_switch:.3f} | {(first - k) * dt * 1e3:.1f} | '
                  f'{pitch.max():.3f} | {bool(run.contact[k:].any())} | {settle:.3f} | '
                  f'{jump:.1f}')
        print(f'{target} | worst | | {worst[0]:.3f} | | {worst[1]:.3f} |')


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('step', nargs='?', type=float, default=0.002, metavar='STEP_S',
                        help='spacing of the switch requests [s] (default %(default)s)')
    main(parser.parse_args().step)
