"""A live switch out of the pid limit cycle into geometric recovers (scenario 4's case)."""

import numpy as np
from msbs_core.params import load_params
from msbs_core.simulation import simulate
import pytest

PARAMS = load_params()


@pytest.mark.parametrize('t_switch', [2.0, 2.007, 2.02])
def test_geometric_switched_in_during_the_pid_limit_cycle_settles_the_pitch(t_switch):
    run = simulate(PARAMS, strategy='pid', duration=t_switch + 1.5, variant='nonlinear',
                   pitch0_deg=0.57, seed=1, switch_at=[(t_switch, 'geometric')])
    k = int(np.searchsorted(run.t, t_switch))
    before = np.degrees(np.abs(run.pitch[k - 200:k]))
    assert before.max() > 0.1            # the pid limit cycle was running at the switch
    assert run.strategy[k] == 'geometric'
    # recovered: off the stops for the last second and within a third of the initial 0.57 deg
    # offset 1.4 s after the switch (before the bounded transfer: 1.4-4.1 deg, on the stops).
    # The limit cycle's state at the switch varies with its phase, so does the transient: the
    # bound is on recovery, not on convergence accuracy (scenario 2 tests that from rest).
    late = run.t >= t_switch + 1.4
    assert np.degrees(np.abs(run.pitch[late])).max() < 0.19
    assert not np.any(run.contact[run.t >= t_switch + 0.5])
    assert np.all(np.isfinite(run.voltage))
