"""The compiled closed loop (msbs_core.fast_loop) gives exactly the Python loop's run."""

import os
import subprocess
import sys

import numpy as np
import pytest

from msbs_core import jit
from msbs_core.control.controller import Controller, controller_step, Measurement, step_output
from msbs_core.params import load_params, override_params
from msbs_core.sensor import SensorParams, StuckFault
from msbs_core.simulation import _switch_steps, simulate

PARAMS = load_params()
FIELDS = ('t', 'truth', 'z_true', 'measured', 'measured_valid', 'voltage', 'current_demand',
          'voltage_saturated', 'failsafe', 'strategy', 'state_estimate', 'pitch_estimate',
          'contact')

needs_jit = pytest.mark.skipif(not jit.ENABLED, reason='kernels not compiled (MSBS_JIT=0)')


def _assert_same(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert x.dtype == y.dtype, name
        if x.dtype.kind == 'f':
            assert np.array_equal(x, y, equal_nan=True), \
                f'{name}: largest difference {np.nanmax(np.abs(x - y))}'
        else:
            assert np.array_equal(x, y), name
    assert len(a.switches) == len(b.switches)
    for s, r in zip(a.switches, b.switches):
        assert (s.t, s.from_strategy, s.to_strategy, s.step) == \
            (r.t, r.from_strategy, r.to_strategy, r.step)
        assert np.array_equal(s.voltage_jump, r.voltage_jump)


def _both(**kw):
    return (simulate(PARAMS, engine='compiled', **kw), simulate(PARAMS, engine='python', **kw))


@needs_jit
@pytest.mark.parametrize('strategy', ['pid', 'geometric', 'feedback_decoupling'])
def test_compiled_run_equals_the_python_run_bit_for_bit(strategy):
    _assert_same(*_both(strategy=strategy, duration=0.5, pitch0_deg=0.57, seed=3))


@needs_jit
def test_compiled_run_with_switches_equals_the_python_run():
    compiled, python = _both(strategy='pid', duration=0.6, pitch0_deg=0.57, seed=1,
                             switch_at=[(0.2, 'geometric'), (0.35, 'feedback_decoupling'),
                                        (0.5, 'pid')])
    _assert_same(compiled, python)
    assert [s.to_strategy for s in compiled.switches] == ['geometric', 'feedback_decoupling',
                                                          'pid']
    assert set(compiled.strategy) == {'pid', 'geometric', 'feedback_decoupling'}


@needs_jit
def test_compiled_run_with_a_deferred_and_a_staged_switch_equals_the_python_run():
    # out of the pid limit cycle: the switch waits for a braking phase, then geometric
    # captures before feedback_decoupling takes over (every step of that through Python)
    compiled, python = _both(strategy='pid', duration=2.5, pitch0_deg=0.57, seed=1,
                             switch_at=[(2.006, 'feedback_decoupling')])
    _assert_same(compiled, python)
    assert [s.to_strategy for s in compiled.switches] == ['geometric', 'feedback_decoupling']
    assert compiled.switches[0].step > int(round(2.006 / PARAMS.timing.control_period))


@needs_jit
def test_compiled_run_through_dropouts_faults_and_the_failsafe_equals_the_python_run():
    sensor = SensorParams(dropout_probability=0.3, latency_samples=2,
                          stuck_at=(StuckFault('off'), StuckFault('hold', start_time=0.3),
                                    StuckFault('off'), StuckFault('off')))
    compiled, python = _both(strategy='geometric', duration=0.4, pitch0_deg=0.57, seed=2,
                             sensor_params=sensor, max_measurement_age=0.0015)
    _assert_same(compiled, python)
    assert compiled.failsafe.any() and not compiled.failsafe.all()    # Python steps ran
    assert not compiled.measured_valid.all()


@needs_jit
def test_compiled_run_with_a_mismatched_controller_and_a_load_step_equals_the_python_run():
    plant = override_params(PARAMS, {'aero.step_time': 0.1,
                                     'aero.dynamic_pressure_after': 2000.0})
    wrong = PARAMS.mismatched(mass=1.1, inertia=0.9, current_gain=0.95, resistance=1.1,
                              inductance=0.9)
    kw = dict(strategy='feedback_decoupling', duration=0.3, controller_params=wrong,
              pitch0_deg=0.3, seed=4)
    compiled = simulate(plant, engine='compiled', **kw)
    _assert_same(compiled, simulate(plant, engine='python', **kw))
    # the load step reached the plant: the run differs from one without it
    assert not np.array_equal(compiled.truth, simulate(PARAMS, engine='compiled', **kw).truth)


def test_the_compiled_engine_refuses_the_linear_plant_and_unknown_engines():
    with pytest.raises(ValueError, match='nonlinear'):
        simulate(PARAMS, engine='compiled', variant='linear', duration=0.01)
    with pytest.raises(ValueError, match='engine'):
        simulate(PARAMS, engine='numba', duration=0.01)


def test_switch_steps_are_the_first_steps_at_or_after_the_request():
    dt = PARAMS.timing.control_period
    steps = _switch_steps([(0.0, 'pid'), (0.1, 'pid'), (0.1 + dt / 2, 'pid'), (10.0, 'pid')],
                          1000, dt)
    assert steps.tolist() == [0, 200, 201]


def test_controller_step_declines_a_stale_measurement_without_changing_anything():
    ctrl = Controller(PARAMS, strategy='geometric', max_measurement_age=0.001)
    y = np.array([0.0, 0.0, *ctrl.bias])
    assert controller_step(*ctrl.arrays, Measurement(0.0, np.nan, y, np.ones(4, dtype=bool), 1),
                           step_output()) == 0
    before = [np.copy(a) for a in (ctrl.arrays.state, ctrl.estimator.arrays.x_delayed)]
    # no valid positions for longer than the age: stale, declined, nothing touched
    invalid = np.array([False, False, True, True])
    assert controller_step(*ctrl.arrays, Measurement(0.005, np.nan, y, invalid, 1),
                           step_output()) == 1
    after = (ctrl.arrays.state, ctrl.estimator.arrays.x_delayed)
    assert before[0].tobytes() == np.copy(after[0]).tobytes()
    assert np.array_equal(before[1], after[1], equal_nan=True)


def test_interpreted_kernels_give_the_compiled_run(tmp_path):
    """The same source run by Python (MSBS_JIT=0) and compiled gives the same closed loop."""
    script = (
        'import sys, numpy as np\n'
        'from msbs_core.params import load_params\n'
        'from msbs_core.simulation import simulate\n'
        'r = simulate(load_params(), strategy=sys.argv[1], duration=0.1, pitch0_deg=0.57,'
        ' seed=5, engine="python")\n'
        'np.save(sys.argv[2], np.hstack([r.truth, r.voltage, r.state_estimate]))\n')
    results = {}
    for flag in ('0', '1'):
        env = dict(os.environ, MSBS_JIT=flag)
        path = tmp_path / f'run{flag}.npy'
        subprocess.run([sys.executable, '-c', script, 'geometric', str(path)], env=env,
                       check=True, timeout=300)
        results[flag] = np.load(path)
    assert np.array_equal(results['0'], results['1'])
