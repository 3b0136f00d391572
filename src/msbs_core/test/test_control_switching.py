"""Live strategy switches are safe from any state: limit cycle, transient, wind-on load."""

import math

import numpy as np
import pytest

from msbs_core.control.design import design_pid
from msbs_core.control.gains import default_gains, PID_DESIGN
from msbs_core.params import load_params, override_params
from msbs_core.simulation import simulate

PARAMS = load_params()
#: The acceptance bounds: peak |pitch| after a switch below the paper's initial offset, both
#: ends within 50 um of their setpoints within 0.3 s (and from then on).
PEAK_PITCH = math.radians(0.57)
BAND = 50e-6
SETTLE = 0.3


def _check_after(run, t_switch, *, setpoints=(0.0, 0.0), settle=SETTLE):
    k = int(np.searchsorted(run.t, t_switch - 1e-12))
    assert not run.contact[k:].any(), 'an end touched a stop after the switch'
    peak = float(np.max(np.abs(run.pitch[k:])))
    assert peak < PEAK_PITCH, f'peak pitch {math.degrees(peak):.3f} deg'
    late = run.t >= t_switch + settle
    error = np.max(np.abs(run.z_true[late] - np.asarray(setpoints)), axis=1)
    assert error.max() < BAND, f'end error {error.max() * 1e6:.1f} um {settle} s after'
    return peak


def _limit_cycle_ran(run, t_switch):
    k = int(np.searchsorted(run.t, t_switch - 1e-12))
    assert np.max(np.abs(run.pitch[k - 200:k])) > math.radians(0.1)


# switch instants over one period (28 ms) of the pid limit cycle: while the coil currents
# brake the pitch motion, while they push it on, at a turning point
@pytest.mark.parametrize('t_switch', [2.0, 2.007, 2.017, 2.03])
@pytest.mark.parametrize('target', ['geometric', 'feedback_decoupling'])
def test_a_switch_out_of_the_pid_limit_cycle_is_safe_and_settles(target, t_switch):
    run = simulate(PARAMS, strategy='pid', duration=t_switch + 0.5, pitch0_deg=0.57, seed=1,
                   switch_at=[(t_switch, target)])
    _limit_cycle_ran(run, t_switch)
    _check_after(run, t_switch)
    assert run.strategy[-1] == target
    first = run.switches[0]
    # it waited at most SWITCH_MAX_DELAY (0.02 s) for a braking phase of the limit cycle
    assert 0.0 <= (first.step * PARAMS.timing.control_period - t_switch) <= 0.0205


def test_geometric_to_pid_to_geometric_comes_back_safely():
    # geometric from 0.57 deg, pid from 1.0 s (its limit cycle grows), geometric again at 2 s
    run = simulate(PARAMS, strategy='geometric', duration=2.5, pitch0_deg=0.57, seed=2,
                   switch_at=[(1.0, 'pid'), (2.0, 'geometric')])
    assert [(s.from_strategy, s.to_strategy) for s in run.switches] == [
        ('geometric', 'pid'), ('pid', 'geometric')]
    assert not run.contact.any()
    _limit_cycle_ran(run, 2.0)
    _check_after(run, 2.0)


@pytest.fixture(scope='module')
def windy():
    """Return the plant with a wind-on step (q: 0 -> 2000 Pa at 0.5 s)."""
    return override_params(PARAMS, {'aero.step_time': 0.5,
                                    'aero.dynamic_pressure_after': 2000.0})


@pytest.mark.parametrize('old,t_switch', [
    ('pid', 1.2),                                     # out of the limit cycle, wind on
    ('feedback_decoupling', 0.6),                     # 0.1 s into the load transient
])
def test_a_switch_into_geometric_under_a_wind_on_load_is_safe_and_settles(
        windy, old, t_switch):
    run = simulate(windy, strategy=old, duration=t_switch + 0.6, pitch0_deg=0.57, seed=3,
                   switch_at=[(t_switch, 'geometric')])
    assert run.strategy[-1] == 'geometric'
    _check_after(run, t_switch)


@pytest.mark.parametrize('old,t_switch', [
    ('pid', 1.2),                                     # out of the limit cycle, wind on
    ('geometric', 0.6),                               # 0.1 s into the load transient
])
def test_a_switch_into_feedback_decoupling_under_a_wind_on_load_is_safe_and_settles(
        windy, old, t_switch):
    run = simulate(windy, strategy=old, duration=t_switch + 0.6, pitch0_deg=0.57, seed=3,
                   switch_at=[(t_switch, 'feedback_decoupling')])
    assert run.strategy[-1] == 'feedback_decoupling'
    _check_after(run, t_switch)


def test_feedback_decoupling_rejects_a_wind_on_step_within_the_switch_bounds(windy):
    # settled at the setpoints when the wind comes on at 0.5 s: the load estimate takes it
    run = simulate(windy, strategy='feedback_decoupling', duration=1.1, seed=3)
    before = run.t < 0.5
    assert np.max(np.abs(run.z_true[before])) < BAND          # settled before the step
    _check_after(run, 0.5)
    assert np.max(np.abs(run.z_true[run.t >= 0.5])) > BAND    # the step did disturb it


@pytest.fixture(scope='module')
def front_step():
    return simulate(PARAMS, strategy='geometric', duration=0.8, seed=1,
                    setpoint_at=[(0.1, (1e-3, 0.0))])


def test_geometric_tracks_a_1_mm_front_step_with_little_overshoot_and_rear_coupling(front_step):
    after = front_step.t >= 0.1
    front, rear = front_step.z_true[after, 0], front_step.z_true[after, 1]
    assert (front.max() - 1e-3) / 1e-3 < 0.10
    assert np.max(np.abs(rear)) / 1e-3 < 0.05
    assert abs(front[-1] - 1e-3) < BAND and abs(rear[-1]) < BAND


def test_geometric_tracks_a_pitch_step_with_little_overshoot():
    run = simulate(PARAMS, strategy='geometric', duration=0.8, seed=1,
                   setpoint_at=[(0.1, (5e-4, -5e-4))])
    target = math.asin(1e-3 / PARAMS.model.magnet_length)
    assert (run.pitch.max() - target) / target < 0.10
    assert abs(run.pitch[-1] - target) < 0.02 * target
    assert np.max(np.abs(run.truth[:, 0])) < 0.05e-3          # z_c stays put


def test_default_pid_gains_are_the_heave_loop_shaping_design_with_the_minimum_margins():
    designed = design_pid(PARAMS, current_bandwidth=default_gains().current_loop.bandwidth,
                          **PID_DESIGN)
    pid = default_gains().pid
    for name in ('kp', 'ki', 'kd'):
        assert getattr(pid, name) == pytest.approx(getattr(designed, name), rel=5e-4), name
    crossover, phase_margin, gain_margin = designed.heave_margins
    assert crossover == pytest.approx(PID_DESIGN['crossover'], rel=0.02)
    assert phase_margin >= 30.0 and 20.0 * math.log10(gain_margin) >= 6.0
    assert designed.pitch_margins[1] < 0.0          # the pitch mode is the unstable one
