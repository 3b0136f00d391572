"""The compiled closed loop (msbs_core.fast_loop) gives exactly the Python loop's run."""

import os
import subprocess
import sys

import numpy as np
import pytest

from msbs_core import jit
from msbs_core.control.controller import (Controller, controller_step, Measurement,
                                          request_switch, solve2, step_output)
from msbs_core.params import load_params, override_params
from msbs_core.sensor import SensorParams, StuckFault
from msbs_core.control import STRATEGIES
from msbs_core.simulation import _switch_schedule, simulate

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


def test_the_switch_schedule_holds_the_first_step_at_or_after_each_request_in_order():
    dt = PARAMS.timing.control_period
    pending = [(0.0, ('switch', 'geometric')), (0.1, ('switch', 'pid')),
               (0.1, ('setpoint', (0.001, 0.001))), (0.1 + dt / 2, ('switch', 'geometric')),
               (10.0, ('switch', 'pid'))]
    schedule = _switch_schedule(pending, 1000, dt)
    assert schedule.steps.tolist() == [0, 200, 201]
    assert [STRATEGIES[c] for c in schedule.codes] == ['geometric', 'pid', 'geometric']


def _settled_controller(strategy, **kw):
    ctrl = Controller(PARAMS, strategy=strategy, **kw)
    y = np.array([0.0, 0.0, *ctrl.bias])
    for k in range(200):
        command = ctrl.update(k, k * ctrl.dt, y[:2], y[2:], np.ones(4, dtype=bool))
    return ctrl, y, command


def test_the_kernel_answers_a_stale_measurement_with_the_bias_voltage_and_counts_it():
    ctrl, y, _ = _settled_controller('geometric', max_measurement_age=0.001)
    out = step_output()
    invalid = np.array([False, False, True, True])
    # no valid positions for longer than the age: the fail-safe output, R I_bias
    t = 200 * ctrl.dt + 0.002
    controller_step(*ctrl.arrays, Measurement(t, np.nan, y, invalid, 1), out)
    state = ctrl.arrays.state
    assert state.failsafe and state.needs_init and state.stale == 1
    resistance = np.array([PARAMS.coils.resistance_front, PARAMS.coils.resistance_rear])
    assert np.allclose(out.voltage, resistance * ctrl.bias, rtol=1e-9)
    assert np.isnan(out.demand).all() and not out.saturated.any()
    # fresh again: the kernel restarts the strategy from that voltage and leaves the fail-safe
    controller_step(*ctrl.arrays, Measurement(t + ctrl.dt, np.nan, y, np.ones(4, dtype=bool),
                                              1), out)
    assert not state.failsafe and not state.needs_init
    assert np.allclose(out.voltage, resistance * ctrl.bias, atol=0.05)


def test_a_switch_requested_in_the_state_record_is_applied_by_the_kernel():
    ctrl, y, before = _settled_controller('pid')
    assert request_switch(ctrl.arrays.state, STRATEGIES.index('geometric'), 1.0)
    assert ctrl.strategy == 'geometric'                 # requested: it already counts
    assert not request_switch(ctrl.arrays.state, STRATEGIES.index('geometric'), 1.0)
    command = ctrl.update(200, 200 * ctrl.dt, y[:2], y[2:], np.ones(4, dtype=bool))
    # settled at the setpoints: quiet, so the switch applies at once and is bumpless
    assert command.strategy == 'geometric' and command.previous_strategy == 'pid'
    assert command.switch_count == 1 and command.last_switch_time == 1.0
    [record] = ctrl.switches
    assert (record.from_strategy, record.to_strategy, record.step) == ('pid', 'geometric', 200)
    assert np.max(np.abs(record.voltage_jump)) < 1e-3
    assert np.max(np.abs(command.voltage - before.voltage)) < 1e-3


def _interpreted_and_compiled(tmp_path, script, *args):
    """Run ``script`` (saving an array to argv[-1]) with MSBS_JIT=0 and 1; return both."""
    results = {}
    for flag in ('0', '1'):
        env = dict(os.environ, MSBS_JIT=flag)
        path = tmp_path / f'run{flag}.npy'
        subprocess.run([sys.executable, '-c', script, *args, str(path)], env=env, check=True,
                       timeout=300)
        results[flag] = np.load(path)
    return results['0'], results['1']


def test_interpreted_kernels_give_the_compiled_run(tmp_path):
    """The same source run by Python (MSBS_JIT=0) and compiled gives the same closed loop."""
    script = (
        'import sys, numpy as np\n'
        'from msbs_core.params import load_params\n'
        'from msbs_core.simulation import simulate\n'
        'r = simulate(load_params(), strategy=sys.argv[1], duration=0.1, pitch0_deg=0.57,'
        ' seed=5, engine="python")\n'
        'np.save(sys.argv[2], np.hstack([r.truth, r.voltage, r.state_estimate]))\n')
    interpreted, compiled = _interpreted_and_compiled(tmp_path, script, 'geometric')
    assert np.array_equal(interpreted, compiled)


def test_interpreted_kernels_give_the_compiled_loop_through_a_staged_switch(tmp_path):
    """The compiled loop's switch, staged capture and transfers, run by Python, are the same."""
    script = (
        'import sys, numpy as np\n'
        'from msbs_core.params import load_params\n'
        'from msbs_core.simulation import simulate\n'
        'r = simulate(load_params(), strategy="pid", duration=0.25, pitch0_deg=0.57, seed=5,'
        ' switch_at=[(0.01, "feedback_decoupling")], engine="compiled")\n'
        'assert [s.to_strategy for s in r.switches] == ["geometric", "feedback_decoupling"]\n'
        'np.save(sys.argv[1], np.hstack([r.truth, r.voltage, r.state_estimate]))\n')
    interpreted, compiled = _interpreted_and_compiled(tmp_path, script)
    assert np.array_equal(interpreted, compiled)


def test_solve2_gives_numpy_linalg_solve_to_the_bit():
    rng = np.random.default_rng(7)
    out = np.empty(2)
    for _ in range(2000):
        a = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 3, size=(2, 2))
        b = rng.normal(size=2)
        solve2(a, b, out)
        assert np.array_equal(out, np.linalg.solve(a, b))
