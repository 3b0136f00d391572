"""Controller facade: strategy names, lockstep repeat, fail-safe, bumpless switching, gains."""

import math

import numpy as np
import pytest

from msbs_core.control import STRATEGIES
from msbs_core.control.controller import (
    Controller, controller_step, EstimatorSettings, Measurement, step_output,
    StepOutput, UnknownStrategyError)
from msbs_core.control.estimator import SteadyStateKalman
from msbs_core.control.gains import GainError
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params
from msbs_core.plant import Plant
from msbs_core.sensor import SensorModel, SensorParams
from msbs_core.simulation import simulate

PARAMS = load_params()
ALL_VALID = (True, True, True, True)


def _controller(**kw):
    return Controller(PARAMS, **kw)


def _feed(ctrl, steps, start=0, z=(0.0, 0.0), i=None, valid=ALL_VALID):
    i = ctrl.bias if i is None else i
    out = None
    for k in range(start, start + steps):
        out = ctrl.update(k, k * ctrl.dt, z, i, valid)
    return out


def test_unknown_strategy_is_rejected_naming_the_valid_ones_and_nothing_changes():
    ctrl = _controller(strategy='geometric')
    with pytest.raises(UnknownStrategyError) as info:
        ctrl.switch('bogus', 0.1)
    for name in STRATEGIES:
        assert name in str(info.value)
    assert ctrl.strategy == 'geometric'
    assert _feed(ctrl, 3).strategy == 'geometric'
    assert ctrl.switches == []


def test_the_same_step_twice_returns_the_same_command_without_advancing():
    ctrl = _controller()
    first = ctrl.update(0, 0.0, (1e-4, -1e-4), ctrl.bias, ALL_VALID)
    again = ctrl.update(0, 0.0, (5e-3, 5e-3), ctrl.bias, ALL_VALID)
    assert again is first
    fresh = _controller()
    fresh.update(0, 0.0, (1e-4, -1e-4), fresh.bias, ALL_VALID)
    a = ctrl.update(1, 5e-4, (1e-4, -1e-4), ctrl.bias, ALL_VALID)
    b = fresh.update(1, 5e-4, (1e-4, -1e-4), fresh.bias, ALL_VALID)
    assert np.array_equal(a.voltage, b.voltage)


def test_stale_measurements_put_the_controller_in_its_fail_safe():
    ctrl = _controller(max_measurement_age=0.005)
    nan = (math.nan, math.nan)
    _feed(ctrl, 5)
    out = _feed(ctrl, 9, start=5, z=nan, valid=(False, False, True, True))
    assert not out.failsafe_active                      # 4.5 ms without positions
    out = _feed(ctrl, 3, start=14, z=nan, valid=(False, False, True, True))
    assert out.failsafe_active
    assert np.allclose(out.voltage, ctrl.u_op)
    assert out.stale_measurements >= 1
    assert out.invalid_measurements == 12
    late = ctrl.update(17, 17 * ctrl.dt, (0.0, 0.0), ctrl.bias, ALL_VALID, now=1.0)
    assert late.failsafe_active, 'a measurement older than the age limit is stale too'
    back = _feed(ctrl, 1, start=18)
    assert not back.failsafe_active


@pytest.mark.parametrize('strategy', ['pid', 'geometric', 'feedback_decoupling'])
def test_non_finite_input_never_gives_a_non_finite_voltage(strategy):
    ctrl = _controller(strategy=strategy)
    rng = np.random.default_rng(1)
    for k in range(200):
        z = rng.choice([math.nan, math.inf, -math.inf, 1e300, 1e-3], size=2)
        i = rng.choice([math.nan, 1e300, 5.0], size=2)
        valid = rng.random(4) < 0.5
        out = ctrl.update(k, k * ctrl.dt, z, i, valid)
        assert np.all(np.isfinite(out.voltage))
        assert np.all(np.abs(out.voltage) <= PARAMS.coils.v_max)


def test_invalid_channel_is_not_used_by_the_estimator():
    lin = analytic_linear_model(PARAMS)
    kf = SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op,
                           dt=PARAMS.timing.control_period)
    ref = SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op,
                            dt=PARAMS.timing.control_period)
    y = np.array([1e-3, 0.0, lin.x_op[2], lin.x_op[5]])
    kf.update(y, [True] * 4)
    ref.update(y, [True] * 4)
    out = kf.update([123.0, 0.0, lin.x_op[2], lin.x_op[5]], [False, True, True, True])
    expected = ref.update([np.nan, 0.0, lin.x_op[2], lin.x_op[5]], [True, True, True, True])
    assert np.allclose(out.state, expected.state)
    assert list(out.used) == [False, True, True, True]


def test_estimator_recovers_the_rates_of_the_linear_model_through_latency():
    lin = analytic_linear_model(PARAMS)
    dt = PARAMS.timing.control_period
    kf = SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op, dt=dt,
                           latency_steps=1)
    x = np.array([1e-4, 0.0, 0.0, -1e-4, 0.0, 0.0])
    prev = x.copy()
    rng = np.random.default_rng(0)
    errors = []
    for k in range(400):
        y = lin.x_op[[0, 3, 2, 5]] + prev[[0, 3, 2, 5]] + rng.normal(0, [5e-6, 5e-6, .01, .01])
        est = kf.update(y, [True] * 4)
        errors.append(est.deviation - x)
        u = np.array([0.5 * math.sin(k * 0.05), -0.5 * math.cos(k * 0.03)])
        kf.push_input(lin.u_op + u)
        prev = x.copy()
        x = kf.ad @ x + kf.bd @ u
    errors = np.array(errors[100:])
    assert np.sqrt(np.mean(errors[:, [1, 4]] ** 2)) < 2e-3          # rates [m/s]
    assert np.sqrt(np.mean(errors[:, [0, 3]] ** 2)) < 5e-6          # positions [m]


def _gap_run(kf, lin, *, every, use_steps):
    """Truth of the linear model; the estimator sees every ``every``-th step, input held."""
    x = np.array([2e-4, 0.0, 0.0, -1e-4, 0.0, 0.0])
    u = np.zeros(2)
    errors = []
    prev = x.copy()
    for k in range(600):
        if k % every == 0:
            y = lin.x_op[[0, 3, 2, 5]] + prev[[0, 3, 2, 5]]
            est = kf.update(y, [True] * 4, steps=every if use_steps else 1)
            errors.append(est.deviation - x)
            u = np.array([0.5 * math.sin(k * 0.05), -0.5 * math.cos(k * 0.03)])
            kf.push_input(lin.u_op + u)
        prev = x.copy()
        x = kf.ad @ x + kf.bd @ u              # the plant holds the last command
    return np.array(errors[len(errors) // 3:])


def test_estimator_propagates_over_skipped_steps_with_the_held_command():
    lin = analytic_linear_model(PARAMS)
    dt = PARAMS.timing.control_period

    def kf():
        return SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op, dt=dt,
                                 latency_steps=1)
    gap_aware = _gap_run(kf(), lin, every=3, use_steps=True)
    one_step = _gap_run(kf(), lin, every=3, use_steps=False)
    rms = np.sqrt(np.mean(gap_aware[:, [1, 4]] ** 2))
    assert rms < 1e-6                                       # rates [m/s]: exact model
    assert np.sqrt(np.mean(gap_aware[:, [0, 3]] ** 2)) < 1e-8
    assert np.sqrt(np.mean(one_step[:, [1, 4]] ** 2)) > 100 * rms


def test_controller_passes_the_step_gap_to_the_estimator():
    ctrl = _controller(strategy='geometric')
    reference = _controller(strategy='geometric').estimator
    y = np.concatenate([[1e-4, -1e-4], ctrl.bias])
    voltages = []
    for k, gap in zip((0, 1, 4, 5, 9), (1, 1, 3, 1, 4)):
        out = ctrl.update(k, k * ctrl.dt, y[:2], y[2:], ALL_VALID)
        reference.update(y, ALL_VALID, steps=gap)
        reference.push_input(out.voltage)
        voltages.append(out.voltage)
        np.testing.assert_allclose(out.state_estimate, reference.state, rtol=0, atol=1e-15)
    # the same inputs without the gaps give another estimate
    plain = _controller(strategy='geometric').estimator
    for voltage in voltages:
        plain.update(y, ALL_VALID, steps=1)
        plain.push_input(voltage)
    assert np.max(np.abs(plain.state - reference.state)) > 1e-9


def test_gains_are_validated_and_applied_live():
    ctrl = _controller()
    with pytest.raises(GainError):
        ctrl.set_gains('pid', kp=-1.0)
    with pytest.raises(GainError):
        ctrl.set_gains('geometric', kp_theta=math.nan)
    with pytest.raises(GainError):
        ctrl.set_gains('feedback_decoupling', ki=1e12)
    ctrl.set_gains('pid', kp=1000.0)
    assert ctrl.pid.gains[0].kp == 1000.0
    ctrl.set_gains('feedback_decoupling', pole=40.0, integral_pole=1.0)
    assert ctrl.decoupling.gains.kdd == pytest.approx(121.0)
    ctrl.set_gains('current_loop', bandwidth=50.0)
    assert ctrl.current_loop.pi_gains[0][0] == pytest.approx(
        PARAMS.coils.inductance_front * 2 * math.pi * 50.0)


@pytest.mark.parametrize('old,new', [('pid', 'geometric'), ('geometric', 'feedback_decoupling')])
def test_a_switch_at_steady_state_moves_the_voltage_no_more_than_the_outgoing_law_does(old, new):
    # the controller's model is off by 5 % in current gain, so at steady state the
    # integrators hold a load that a switch which ignored it would lose. The transfer starts
    # the incoming law from the measured state and the observed load; it is as smooth as
    # the outgoing law itself: within 1 % of v_max, or within the outgoing law's own
    # step-to-step change over the 10 ms before (pid chatters on the 14 um quantization).
    model = PARAMS.mismatched(current_gain=0.95)
    kwargs = dict(strategy=old, duration=0.2, controller_params=model, seed=3)
    base = simulate(PARAMS, **kwargs)
    switched = simulate(PARAMS, switch_at=[(0.15, new)], **kwargs)
    k = int(np.searchsorted(base.t, 0.15))
    assert switched.strategy[k] == new and switched.strategy[k - 1] == old
    assert np.allclose(switched.voltage[:k], base.voltage[:k])
    own = np.max(np.abs(np.diff(base.voltage[k - 20:k + 1], axis=0)))
    bound = max(0.01 * PARAMS.coils.v_max, own)
    jump = np.abs(switched.voltage[k] - base.voltage[k])
    assert np.all(jump < bound), (jump, own)
    record = switched.switches[0]
    assert (record.from_strategy, record.to_strategy, record.step) == (old, new, k)
    assert np.all(np.abs(record.voltage_jump) < bound)


def test_a_switch_from_a_slow_transient_lets_the_incoming_law_act_on_the_measured_error():
    # feedback_decoupling with the paper's filter (no load states) on a 5 % wrong model is
    # still 0.43 mm off its setpoint at 0.15 s (integral pole 2 rad/s): the incoming pid
    # does not inherit that command, its proportional action on the measured error moves the
    # voltage through the current loop by about L w_c kp |e| (a step by design), and the
    # model does not touch a stop
    model = PARAMS.mismatched(current_gain=0.95)
    kwargs = dict(strategy='feedback_decoupling', duration=0.4, controller_params=model, seed=3,
                  estimator=EstimatorSettings(load_std=0.0))
    base = simulate(PARAMS, **kwargs)
    switched = simulate(PARAMS, switch_at=[(0.15, 'pid')], **kwargs)
    k = int(np.searchsorted(base.t, 0.15))
    error = np.max(np.abs(base.measured[k, :2]))
    ctrl = Controller(model, estimator=kwargs['estimator'])
    expected = ctrl.current_loop.pi_gains[0][0] * ctrl.gains.pid.kp * error
    jump = np.abs(switched.voltage[k] - base.voltage[k])
    assert np.all(jump < 0.01 * PARAMS.coils.v_max + 1.2 * expected), (jump, expected)
    assert not switched.contact.any()
    assert np.max(np.abs(switched.z_true[k:])) < 2e-3


#: The ControlOutput field of each StepOutput array.
_OUTPUT_FIELDS = dict(voltage='voltage', demand='current_demand', saturated='voltage_saturated',
                      errors='errors', used='channels_used')


#: The ControlReport fields of each StepOutput array (all but the channels used; None: the
#: field of the same name).
_REPORT_FIELDS = dict(voltage=('voltage_front', 'voltage_rear'),
                      demand=('current_demand_front', 'current_demand_rear'),
                      saturated=('voltage_saturated_front', 'voltage_saturated_rear'),
                      errors=None)
#: The scalars a ControlReport and a ControlOutput both have.
_SCALARS = ('failsafe_active', 'invalid_measurements', 'stale_measurements', 'z_cm_estimate',
            'pitch_estimate', 'previous_strategy', 'last_switch_time', 'switch_count')


def _kernel_step(ctrl, t, y, valid, out):
    """One step of controller_step on the controller's arrays, as a tuple, taken afresh."""
    controller_step(*ctrl.arrays, Measurement(t, math.nan, np.array(y, dtype=float),
                                              np.array(valid, dtype=bool), 1), out)
    return ctrl.estimator.state


def test_answer_and_update_give_the_kernel_step_on_the_arrays_of_the_moment_bit_for_bit():
    # three controllers see the same readings of one closed loop and the same live changes
    # (switches, new setpoints, gains, fail-safe age, lost positions): answer() and update()
    # must give what controller_step gives on the arrays the controller holds at that step
    # (new arrays after a re-linearisation or a new age), every bit of every output
    plant = Plant(PARAMS, pitch0=math.radians(0.3))
    sensor = SensorModel(SensorParams(seed=5, dropout_probability=0.02),
                         control_period=PARAMS.timing.control_period)
    lean, public, reference = (_controller(strategy='pid') for _ in range(3))
    out = step_output()
    sample = plant.sample()
    switched = []                       # (step, incoming strategy) of the reference's switches
    changes = {150: lambda c: c.switch('geometric', 150 * c.dt),
               300: lambda c: c.set_setpoints(2e-4, -1e-4),
               420: lambda c: c.set_gains('geometric', kp_z=c.gains.geometric.kp_z * 1.1),
               500: lambda c: c.set_max_measurement_age(0.0008),
               560: lambda c: c.switch('feedback_decoupling', 560 * c.dt)}
    for k in range(700):
        t = k * lean.dt
        if k in changes:
            for ctrl in (lean, public, reference):
                changes[k](ctrl)
        r = sensor.sample(k, t, sample.z_front, sample.z_rear, sample.current_front,
                          sample.current_rear)
        y = (r.z_front, r.z_rear, r.current_front, r.current_rear)
        valid = (r.z_front_valid, r.z_rear_valid, r.current_front_valid, r.current_rear_valid)
        if 600 <= k < 606:              # positions lost for longer than the age: fail-safe
            valid = (False, False, True, True)
        a = lean.answer(k, t, y, valid)
        b = public.update(k, t, y[:2], y[2:], valid)
        x_hat = _kernel_step(reference, t, y, valid, out)
        for name, expected in zip(StepOutput._fields, out):
            assert np.array_equal(getattr(b, _OUTPUT_FIELDS[name]), expected,
                                  equal_nan=True), (k, name)
            if name in _REPORT_FIELDS:
                fields = _REPORT_FIELDS[name]
                reported = getattr(a, name) if fields is None else \
                    [getattr(a, field) for field in fields]
                assert np.array_equal(reported, expected, equal_nan=True), (k, name)
        assert a.measurement_valid == bool(out.used.all()) == b.measurement_valid, k
        assert np.array_equal(b.state_estimate, x_hat), k
        assert np.array_equal(a.state_estimate, x_hat), k
        assert a.strategy == b.strategy == reference._strategy, k
        for name in _SCALARS:
            u, v = getattr(a, name), getattr(b, name)
            assert u == v or (math.isnan(u) and math.isnan(v)), (k, name)
        sample = plant.step((a.voltage_front, a.voltage_rear))
        if reference._field('switch_count') > len(switched):
            switched.append((k, reference._strategy))
    for ctrl in (lean, public):
        assert [(s.step, s.to_strategy) for s in ctrl.switches] == switched
    assert [s.to_strategy for s in lean.switches] == ['geometric', 'feedback_decoupling']
    assert a.stale_measurements > 0 and a.invalid_measurements > 0    # fail-safe, dropouts


def test_update_gives_new_arrays_each_step():
    public = _controller(strategy='geometric')
    y, valid = (1e-4, -1e-4, *public.bias), ALL_VALID
    first, second = (public.update(k, k * public.dt, y[:2], y[2:], valid) for k in (0, 1))
    assert first.voltage is not second.voltage
    assert first.state_estimate is not second.state_estimate


def test_answer_repeats_its_report_for_the_same_step_without_stepping():
    lean = _controller(strategy='geometric')
    y, valid = (1e-4, -1e-4, *lean.bias), ALL_VALID
    first = lean.answer(0, 0.0, y, valid)
    again = lean.answer(0, 0.0, (0.0, 0.0, 0.0, 0.0), valid)      # other readings: ignored
    assert again == first
    reference = _controller(strategy='geometric')
    reference.answer(0, 0.0, y, valid)
    assert lean.answer(1, lean.dt, y, valid) == reference.answer(1, reference.dt, y, valid)
