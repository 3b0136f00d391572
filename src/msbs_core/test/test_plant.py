"""Tests of the stepped plant (msbs_core.plant): accuracy, stops, input handling."""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

import msbs_core
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params, override_params
from msbs_core.physics import (
    end_positions, end_velocities, fast_model, loads, state_derivative, xv_from_state)
from msbs_core.plant import Plant
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference_rk4 import rk4_reference  # noqa: E402

PARAMS = load_params()
DT = PARAMS.timing.control_period
STEPS_1S = int(round(1.0 / DT))
REF = dict(method='DOP853', rtol=1e-10, atol=1e-13)


def lqr_gain(lin):
    """Return a stabilising state-feedback gain for the test (LQR on the linear model)."""
    q = np.diag([1e6, 1.0, 0.0, 1e6, 1.0, 0.0])
    r = np.eye(2)
    p = solve_continuous_are(lin.A, lin.B, q, r)
    return np.linalg.solve(r, lin.B.T @ p)


def _dipole_b(x, z):
    """Return one term of Eq. 6 as printed: 3 z^2 (z^2 + x^2)^(-5/2) - (z^2 + x^2)^(-3/2)."""
    return 3.0 * z ** 2 * (z ** 2 + x ** 2) ** -2.5 - (z ** 2 + x ** 2) ** -1.5


def eq6_pair_forces(state, params=PARAMS):
    """
    Return (F_f, F_b) [N] from Eq. 6 and Eq. 13, transcribed independently of msbs_core.

    Front pole at x = +(L/2) cos(theta), rear pole at -(L/2) cos(theta); both at the end height
    z_e = z_o +- (L/2) sin(theta); upper coil at distance gap_upper - z_e, lower coil at
    gap_lower + z_e (docs/plant.md); the rear pair has reversed polarity.
    """
    z_o, theta, _, _, i_f, i_b = (float(v) for v in state)
    c = params.coils
    half = 0.5 * params.model.magnet_length
    hc = half * math.cos(theta)
    forces = []
    for z_end, x_coil, current, sign in ((z_o + half * math.sin(theta), c.x_front, i_f, 1.0),
                                         (z_o - half * math.sin(theta), c.x_rear, i_b, -1.0)):
        g = 0.0
        for d in (c.gap_upper - z_end, c.gap_lower + z_end):
            g += _dipole_b(hc - x_coil, d) - _dipole_b(-hc - x_coil, d)
        forces.append(sign * c.k_m * current * g)
    return tuple(forces)


def test_forces_and_accelerations_at_the_centred_level_pose_match_the_hand_worked_eq_5_6():
    # z_o = 0, theta = 0: each pole is right under its coil pair (dx = 0, b = 2/d^3) and the
    # other pole is 2 h = L_per away: G = 2/d_u^3 + 2/d_l^3 - b(L, d_u) - b(L, d_l)
    c, m = PARAMS.coils, PARAMS.model
    assert c.x_front == pytest.approx(0.5 * m.magnet_length)       # premise of the hand sum
    length = m.magnet_length

    def far(d):
        r2 = length ** 2 + d ** 2
        return (3.0 * d ** 2 / r2 - 1.0) / r2 ** 1.5

    g = 2.0 / c.gap_upper ** 3 + 2.0 / c.gap_lower ** 3 - far(c.gap_upper) - far(c.gap_lower)
    current = 5.0
    expected = c.k_m * current * g                 # 1.04e-4 * 5 * 11285.1 = 5.868 N
    assert expected == pytest.approx(5.868, abs=2e-3)
    state = [0.0, 0.0, 0.0, 0.0, current, current]
    ld = loads(state, PARAMS)
    assert (ld.force_front, ld.force_rear) == pytest.approx((expected, expected), rel=1e-12)
    # Eq. 5: m z'' = F_f + F_b - m g, J theta'' = (F_f - F_b) L/2
    dx = state_derivative(state, [0.0, 0.0], PARAMS)
    assert dx[2] == pytest.approx(2.0 * expected / m.mass - PARAMS.gravity, rel=1e-12)
    assert dx[3] == pytest.approx(0.0, abs=1e-9)


def test_forces_and_accelerations_at_a_tilted_raised_pose_follow_eq_5_6():
    state = [0.0012, math.radians(0.8), 0.0, 0.0, 4.0, 6.5]
    f_f, f_b = eq6_pair_forces(state)
    ld = loads(state, PARAMS)
    assert (ld.force_front, ld.force_rear) == pytest.approx((f_f, f_b), rel=1e-12)
    m = PARAMS.model
    hc = 0.5 * m.magnet_length * math.cos(state[1])
    dx = state_derivative(state, [0.0, 0.0], PARAMS, dynamic_pressure=0.0)
    assert dx[2] == pytest.approx((f_f + f_b) / m.mass - PARAMS.gravity, rel=1e-12)
    assert dx[3] == pytest.approx((f_f - f_b) * hc / m.pitch_inertia, rel=1e-12)


def test_open_loop_until_contact_matches_dop853_within_a_micrometre():
    plant = Plant(PARAMS)
    x0 = plant.state
    u = plant.sample().voltage_front
    u_hold = np.array([u + 0.02, u])  # small front imbalance: diverges, then hits the stops
    traj = [x0] + [plant.step(u_hold).state for _ in range(STEPS_1S)]
    ref = solve_ivp(lambda t, x: state_derivative(x, u_hold, PARAMS), (0.0, STEPS_1S * DT), x0,
                    t_eval=np.arange(STEPS_1S + 1) * DT, **REF)
    assert ref.success
    err = np.abs(end_positions(np.array(traj), PARAMS) - end_positions(ref.y.T, PARAMS))
    ends = end_positions(np.array(traj), PARAMS)
    assert np.any(ends > PARAMS.stops.z_max), 'the run must reach a stop'
    assert np.max(err) < 1e-6


def test_stabilised_run_matches_dop853_within_a_micrometre():
    lin = analytic_linear_model(PARAMS)
    gain = lqr_gain(lin)
    v_max = PARAMS.coils.v_max

    def control(x):
        return np.clip(lin.u_op - gain @ (xv_from_state(x, PARAMS) - lin.x_op), -v_max, v_max)

    plant = Plant(PARAMS, z_cm0=0.004, pitch0=math.radians(0.57))
    x = plant.state
    traj = [x]
    ref = [x]
    for _ in range(STEPS_1S):
        traj.append(plant.step(control(traj[-1])).state)
        u = control(ref[-1])
        sol = solve_ivp(lambda t, y: state_derivative(y, u, PARAMS), (0.0, DT), ref[-1], **REF)
        ref.append(sol.y[:, -1])
    traj = np.array(traj)
    err = np.abs(end_positions(traj, PARAMS) - end_positions(np.array(ref), PARAMS))
    assert np.max(np.abs(end_positions(traj, PARAMS) - end_positions(traj[0], PARAMS))) > 1e-3
    assert np.max(err) < 1e-6
    assert np.max(np.abs(end_positions(traj[-1], PARAMS))) < 1e-5  # it did stabilise


@pytest.mark.parametrize('variant', ['nonlinear', 'linear'])
@pytest.mark.parametrize('volts', [20.0, -20.0, 500.0])
def test_run_pushed_into_the_stops_reports_contact_and_stays_finite(variant, volts):
    plant = Plant(PARAMS, variant=variant)
    for _ in range(2000):
        s = plant.step([volts, volts])
        assert np.all(np.isfinite(s.state))
    assert s.contact_front and s.contact_rear
    assert s.voltage_saturated_front == (abs(volts) >= PARAMS.coils.v_max)
    stops = PARAMS.stops
    if volts > 0:
        assert s.current_limited_front and s.current_limited_rear
        assert s.current_front == pytest.approx(PARAMS.coils.i_max)
        assert s.contact_force_front < 0 and s.contact_force_rear < 0
        assert abs(s.z_front - stops.z_max) < 1e-3
    else:
        # resting on the lower supports: the stops carry the weight
        weight = PARAMS.model.mass * PARAMS.gravity
        total = s.contact_force_front + s.contact_force_rear + s.force_front + s.force_rear
        assert total == pytest.approx(weight, rel=1e-3)
        assert abs(s.z_front - stops.z_min) < 1e-3


@pytest.mark.parametrize('variant', ['nonlinear', 'linear'])
def test_nan_command_is_rejected_and_previous_input_held(variant):
    plant = Plant(PARAMS, variant=variant)
    s = plant.step([3.0, 1.0])
    for bad in ([math.nan, 1.0], [1.0, math.inf], None, 'x'):
        s = plant.step(bad)
        assert np.all(np.isfinite(s.state))
        assert (s.voltage_front, s.voltage_rear) == (3.0, 1.0)
    assert s.commands_rejected == 4 and plant.commands_rejected == 4
    assert s.step == 5


def test_step_advances_time_by_one_control_period():
    plant = Plant(PARAMS)
    assert plant.time == 0.0 and plant.step_index == 0
    for k in range(1, 6):
        s = plant.step([1.0, 1.0])
        assert s.step == k and plant.step_index == k
        assert s.time == pytest.approx(k * DT, abs=1e-15)


def test_reset_restores_the_initial_conditions():
    plant = Plant(PARAMS, pitch0=0.01)
    s0 = plant.sample()
    for _ in range(50):
        plant.step([5.0, -5.0])
    s = plant.reset()
    assert s.step == 0 and np.array_equal(s.state, s0.state)
    s = plant.reset(z_cm0=0.002, pitch0=0.0)
    assert s.z_cm == 0.002 and s.pitch == 0.0


def test_plant_starts_in_equilibrium_and_holds_it_under_its_holding_voltages():
    plant = Plant(PARAMS, pitch0=math.radians(0.57))
    s0 = plant.sample()
    # the initial currents balance the weight with no net moment (Eq. 5/6, wind off) ...
    f_f, f_b = eq6_pair_forces(s0.state)
    assert f_f + f_b == pytest.approx(PARAMS.model.mass * PARAMS.gravity, rel=1e-9)
    assert f_f - f_b == pytest.approx(0.0, abs=1e-9)
    # ... and the reported voltages are the holding voltages R I of Eq. 15/16
    c = PARAMS.coils
    assert s0.voltage_front == pytest.approx(c.resistance_front * s0.state[4], rel=1e-12)
    assert s0.voltage_rear == pytest.approx(c.resistance_rear * s0.state[5], rel=1e-12)
    s = plant.step([s0.voltage_front, s0.voltage_rear])
    assert abs(s.pitch - s0.pitch) < 1e-12 and abs(s.z_cm - s0.z_cm) < 1e-12


def test_linear_variant_is_the_exact_zoh_discretisation_without_contact():
    plant = Plant(PARAMS, variant='linear', z_cm0=0.001)
    lin = plant.linear_model
    n = lin.A.shape[0]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = lin.A * DT
    big[:n, n:] = lin.B * DT
    phi = expm(big)
    ad, bd = phi[:n, :n], phi[:n, n:]
    gain = lqr_gain(lin)
    x = xv_from_state(plant.state, PARAMS) * 0.0 + (plant_xv(plant) - lin.x_op)
    for _ in range(400):
        du = -gain @ x
        x = ad @ x + bd @ du
        s = plant.step(lin.u_op + du)
        assert np.allclose(plant_xv(plant) - lin.x_op, x, rtol=0, atol=1e-9)
    assert not s.contact_front


def plant_xv(plant):
    """Return X_v of a plant sample with the small-angle kinematics of Eq. 14."""
    s = plant.sample()
    return np.array([s.z_front, s.z_front_rate, s.current_front,
                     s.z_rear, s.z_rear_rate, s.current_rear])


def test_linear_and_nonlinear_variants_agree_for_small_motion():
    lin = analytic_linear_model(PARAMS)
    gain = lqr_gain(lin)
    runs = {}
    for variant in ('nonlinear', 'linear'):
        plant = Plant(PARAMS, variant=variant, z_cm0=1e-4)
        ends = []
        for _ in range(200):
            s = plant.sample()
            xv = np.array([s.z_front, s.z_front_rate, s.current_front,
                           s.z_rear, s.z_rear_rate, s.current_rear])
            plant.step(lin.u_op - gain @ (xv - lin.x_op))
            ends.append([s.z_front, s.z_rear])
        runs[variant] = np.array(ends)
    assert np.max(np.abs(runs['nonlinear'] - runs['linear'])) < 2e-6  # of a 100 um motion


def test_dynamic_pressure_steps_at_the_configured_time():
    p = override_params(PARAMS, {'aero.step_time': 0.01, 'aero.dynamic_pressure_after': 3000.0})
    plant = Plant(p)
    qs = [plant.step([1.0, 1.0]).dynamic_pressure for _ in range(40)]
    assert qs[18] == 0.0 and qs[19] == 3000.0  # step applied over [0.01, 0.0105]
    s = plant.sample()
    assert s.aero_lift == pytest.approx(3000.0 * p.aero.reference_area
                                        * (p.aero.cl0 + p.aero.cl_alpha * s.pitch))
    plant.set_dynamic_pressure(1000.0)
    assert plant.step([1.0, 1.0]).dynamic_pressure == 1000.0
    with pytest.raises(ValueError):
        plant.set_dynamic_pressure(-1.0)


def test_dynamic_pressure_schedule_foresees_the_stepped_values():
    p = override_params(PARAMS, {'aero.step_time': 0.01, 'aero.dynamic_pressure_after': 3000.0})
    plant = Plant(p)
    for _ in range(5):
        plant.step([1.0, 1.0])
    schedule = plant.dynamic_pressure_schedule(40)
    assert schedule.shape == (40,)
    stepped = [plant.dynamic_pressure] + [plant.step(plant.applied_voltage).dynamic_pressure
                                          for _ in range(39)]
    assert schedule.tolist() == stepped and stepped[14] == 0.0 and stepped[15] == 3000.0
    assert plant.applied_voltage == (1.0, 1.0)
    assert plant.kernel_config is fast_model(p).config
    assert Plant(PARAMS).dynamic_pressure_schedule(3).tolist() == [0.0, 0.0, 0.0]


def test_unknown_variant_is_rejected():
    with pytest.raises(ValueError, match='variant'):
        Plant(PARAMS, variant='quadratic')


def test_nonlinear_step_is_one_rk4_period_and_the_sample_forces_follow_eq_6():
    # the compiled step equals the classical RK4 written out in the test on the vector field,
    # bit for bit,
    # through saturation, rejection, contact and the current clamp
    fm = fast_model(PARAMS)
    plant = Plant(PARAMS)
    x = list(plant.state)
    u = (plant.sample().voltage_front, plant.sample().voltage_rear)
    bounds = (-fm.config.i_max, fm.config.i_max, -fm.config.i_max, fm.config.i_max)
    rng = np.random.default_rng(5)
    seen_contact = seen_limit = False
    for k in range(600):
        cmd = list(rng.uniform(-1.5, 1.5, 2) * 20.0)
        if k > 300:
            cmd = [30.0, -30.0] if k < 450 else [-30.0, 30.0]
        if k % 97 == 3:
            cmd = [math.nan, 0.0]
        if all(math.isfinite(v) for v in cmd):
            u = tuple(min(max(v, -fm.config.v_max), fm.config.v_max) for v in cmd)
        x = rk4_reference(lambda s, u=u: fm.deriv(*s, u[0], u[1], 0.0), x, DT / plant.substeps,
                          plant.substeps, clip={4: bounds[:2], 5: bounds[2:]})
        s = plant.step(cmd)
        assert s.state.tolist() == x and s.step == k + 1
        # the sample's forces against the closed form of Eq. 6 written out in this test
        f_f, f_b = eq6_pair_forces(s.state)
        assert (s.force_front, s.force_rear) == pytest.approx((f_f, f_b), rel=1e-12, abs=1e-12)
        assert [s.z_front, s.z_rear] == end_positions(s.state, PARAMS).tolist()
        assert [s.z_front_rate, s.z_rear_rate] == pytest.approx(
            end_velocities(s.state, PARAMS).tolist(), rel=1e-14, abs=1e-18)
        assert (s.voltage_front, s.voltage_rear) == u
        seen_contact |= s.contact_front or s.contact_rear
        seen_limit |= s.current_limited_front or s.current_limited_rear
    assert seen_contact and seen_limit and plant.commands_rejected == 7


def test_a_command_at_the_voltage_limit_reads_as_saturated_and_one_below_does_not():
    v_max = PARAMS.coils.v_max
    plant = Plant(PARAMS)
    s = plant.step([v_max, -v_max])             # what a controller that clips itself sends
    assert s.voltage_saturated_front and s.voltage_saturated_rear
    assert s.voltage_front == v_max and s.voltage_rear == -v_max
    s = plant.step([0.99 * v_max, -1.5 * v_max])
    assert not s.voltage_saturated_front and s.voltage_saturated_rear
    s = plant.step([1.0, -1.0])
    assert not (s.voltage_saturated_front or s.voltage_saturated_rear)


def test_the_pid_limit_cycle_drives_the_plant_into_voltage_saturation():
    from msbs_core.control.controller import Controller
    from msbs_core.sensor import SensorModel, SensorParams
    dt = PARAMS.timing.control_period
    plant = Plant(PARAMS, pitch0=np.radians(0.57))
    sensor = SensorModel(SensorParams(seed=1), control_period=dt)
    controller = Controller(PARAMS, strategy='pid')
    sample = plant.reset()
    flags, at_limit = [], []
    for k in range(int(1.5 / dt)):
        r = sensor.sample(k, sample.time, sample.z_front, sample.z_rear, sample.current_front,
                          sample.current_rear)
        out = controller.update(k, sample.time, (r.z_front, r.z_rear),
                                (r.current_front, r.current_rear),
                                (r.z_front_valid, r.z_rear_valid, r.current_front_valid,
                                 r.current_rear_valid))
        sample = plant.step(out.voltage)
        flags.append((sample.voltage_saturated_front, sample.voltage_saturated_rear))
        at_limit.append(np.abs(out.voltage) >= PARAMS.coils.v_max)
    flags, at_limit = np.array(flags)[1000:], np.array(at_limit)[1000:]
    # the controller clips to +-v_max itself: every command at the limit is a saturated step
    assert at_limit.mean() > 0.3
    np.testing.assert_array_equal(flags, at_limit)


_LINEAR_RUN = """
import json, math, sys
import numpy as np
from msbs_core import jit
from msbs_core.params import load_params, override_params
from msbs_core.plant import Plant
params = override_params(load_params(), {'aero.step_time': 0.05,
                                         'aero.dynamic_pressure_after': 2000.0})
plant = Plant(params, variant='linear', z_cm0=0.001, pitch0=0.002)
rng = np.random.default_rng(7)
out = []
for k in range(400):
    cmd = rng.uniform(-1.5, 1.5, 2) * 20.0
    if k >= 200:
        cmd = [40.0, -40.0] if k < 300 else [-40.0, 40.0]
    s = plant.step(cmd)
    out.append([float(v).hex() for v in s.state]
               + [s.contact_front, s.contact_rear, s.current_limited_front,
                  s.current_limited_rear])
json.dump(dict(compiled=jit.ENABLED, run=out), sys.stdout)
"""


def _linear_run(jit_flag):
    package_root = os.path.dirname(os.path.dirname(msbs_core.__file__))
    env = dict(os.environ, MSBS_JIT=jit_flag,
               PYTHONPATH=os.pathsep.join([package_root] + sys.path))
    run = subprocess.run([sys.executable, '-c', _LINEAR_RUN], capture_output=True, text=True,
                         env=env, timeout=300, check=True)
    return json.loads(run.stdout)


def test_linear_variant_compiled_equals_an_interpreted_run_bit_for_bit():
    # through the stops, the current clamp and the step in dynamic pressure
    compiled, interpreted = _linear_run('1'), _linear_run('0')
    assert not interpreted['compiled']
    assert compiled['run'] == interpreted['run']
    flags = np.array([r[6:] for r in compiled['run']])
    assert flags[:, :2].any() and flags[:, 2:].any()
