"""Tests of the nonlinear vector field (msbs_core.physics)."""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from msbs_core import jit, physics
from msbs_core.params import load_params, override_params
from msbs_core.physics import (
    aero_force, aero_loads, dipole_field, end_kinematics, end_positions, fast_model, loads,
    MIN_DISTANCE, nonlinear_deriv, nonlinear_integrate, nonlinear_loads, pair_field,
    pair_forces, pair_g, pair_g_dz, pitch_from_ends, pitch_from_ends_array, plant_input,
    rk4, state_derivative, state_from_xv, stop_force, xv_from_state)
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference_rk4 import rk4_reference  # noqa: E402

PARAMS = load_params()
FM = fast_model(PARAMS)
KERNELS = [dipole_field, pair_field, end_kinematics, pair_forces, stop_force, aero_force,
           nonlinear_loads, nonlinear_deriv, plant_input, nonlinear_integrate]


def eq6_force(k_m, current, x_e1, z_e1, length):
    """Eq. 6 exactly as printed (x_e1, z_e1: magnet centre relative to the coil)."""
    a = z_e1 ** 2 + (x_e1 + length / 2) ** 2
    b = z_e1 ** 2 + (x_e1 - length / 2) ** 2
    return k_m * current * (3 * z_e1 ** 2 * a ** -2.5 - a ** -1.5
                            - 3 * z_e1 ** 2 * b ** -2.5 + b ** -1.5)


@pytest.mark.parametrize('z_end', [-0.01, 0.0, 0.004, 0.012])
def test_pair_force_at_zero_pitch_reduces_to_eq6(z_end):
    c = PARAMS.coils
    length = PARAMS.model.magnet_length
    current = 4.2
    expected = (eq6_force(c.k_m, current, -c.x_front, c.gap_upper - z_end, length)
                + eq6_force(c.k_m, current, -c.x_front, c.gap_lower + z_end, length))
    x = np.array([z_end, 0.0, 0.0, 0.0, current, 0.0])
    assert loads(x, PARAMS).force_front == pytest.approx(expected, rel=1e-13)
    # the rear pair is the mirror image with reversed polarity (positive current lifts)
    x = np.array([z_end, 0.0, 0.0, 0.0, 0.0, current])
    assert loads(x, PARAMS).force_rear == pytest.approx(expected, rel=1e-13)


def test_positive_pair_current_lifts_at_both_ends():
    x = np.array([0.0, 0.0, 0.0, 0.0, 3.0, 3.0])
    ld = loads(x, PARAMS)
    assert ld.force_front > 0.0 and ld.force_rear > 0.0


def test_dipole_field_on_axis_is_two_over_d_cubed():
    assert dipole_field(0.0, 0.05) == pytest.approx(2.0 / 0.05 ** 3)


def test_nearer_upper_core_makes_the_pair_destabilising():
    # gap_upper < gap_lower: the force grows as the end rises (k_z > 0, open-loop unstable)
    assert PARAMS.coils.gap_upper < PARAMS.coils.gap_lower
    assert pair_g_dz(PARAMS, 'front', 0.0) > 0.0
    assert pair_g_dz(PARAMS, 'rear', 0.0) > 0.0


def test_symmetric_gaps_cancel_the_positional_stiffness():
    sym = override_params(PARAMS, {'coils.gap_lower': PARAMS.coils.gap_upper})
    assert abs(pair_g_dz(sym, 'front', 0.0)) < 1e-9 * pair_g_dz(PARAMS, 'front', 0.0)


@pytest.mark.parametrize('pair', ['front', 'rear'])
@pytest.mark.parametrize('z_end', [-0.01, 0.0, 0.008])
def test_analytic_field_gradient_matches_finite_difference(pair, z_end):
    h = 1e-6
    fd = (pair_g(PARAMS, pair, z_end + h) - pair_g(PARAMS, pair, z_end - h)) / (2 * h)
    assert pair_g_dz(PARAMS, pair, z_end) == pytest.approx(fd, rel=1e-7)


def test_pitch_moment_uses_the_exact_lever_arm():
    # only the front pair carries current: J theta'' = F_f (L/2) cos(theta)
    th = 0.05  # ends at +-10 mm, inside the stops
    x = np.array([0.0, th, 0.0, 0.0, 5.0, 0.0])
    dx = state_derivative(x, [0.0, 0.0], PARAMS)
    f_f = loads(x, PARAMS).force_front
    m = PARAMS.model
    assert dx[3] == pytest.approx(f_f * 0.5 * m.magnet_length * math.cos(th) / m.pitch_inertia,
                                  rel=1e-12)
    assert dx[2] == pytest.approx(f_f / m.mass - PARAMS.gravity, rel=1e-12)


def test_coil_electrics_follow_eq15():
    x = np.array([0.0, 0.0, 0.0, 0.0, 2.0, -1.0])
    dx = state_derivative(x, [3.0, -4.0], PARAMS)
    c = PARAMS.coils
    assert dx[4] == pytest.approx((3.0 - c.resistance_front * 2.0) / c.inductance_front)
    assert dx[5] == pytest.approx((-4.0 + c.resistance_rear * 1.0) / c.inductance_rear)


def test_input_is_saturated_at_v_max():
    x = np.zeros(6)
    assert np.allclose(state_derivative(x, [1e3, -1e3], PARAMS),
                       state_derivative(x, [PARAMS.coils.v_max, -PARAMS.coils.v_max], PARAMS))


def test_current_cannot_be_driven_beyond_the_limit():
    i_max = PARAMS.coils.i_max
    x = np.array([0.0, 0.0, 0.0, 0.0, i_max, -i_max])
    dx = state_derivative(x, [20.0, -20.0], PARAMS)
    assert dx[4] == 0.0 and dx[5] == 0.0
    dx = state_derivative(x, [0.0, 0.0], PARAMS)
    assert dx[4] < 0.0 and dx[5] > 0.0


def test_stop_pushes_back_and_never_pulls():
    s = PARAMS.stops
    below = np.array([s.z_min - 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0])
    ld = loads(below, PARAMS)
    assert ld.in_contact_front and ld.in_contact_rear
    assert ld.contact_front == pytest.approx(s.stiffness * 1e-3)
    leaving = below.copy()
    leaving[2] = 10.0  # moving up fast out of the stop: damping would pull, clipped to zero
    assert loads(leaving, PARAMS).contact_front == 0.0
    above = np.array([s.z_max + 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert loads(above, PARAMS).contact_front < 0.0
    inside = np.zeros(6)
    assert loads(inside, PARAMS).contact_front == 0.0
    assert not loads(inside, PARAMS).in_contact_front


def test_aero_loads_follow_the_coefficients():
    a = PARAMS.aero
    lift, moment = aero_loads(0.02, 4000.0, PARAMS)
    assert lift == pytest.approx(4000.0 * a.reference_area * (a.cl0 + a.cl_alpha * 0.02))
    assert moment == pytest.approx(
        4000.0 * a.reference_area * a.reference_length * (a.cm0 + a.cm_alpha * 0.02))
    x = np.array([0.0, 0.02, 0.0, 0.0, 0.0, 0.0])
    dx_wind = state_derivative(x, [0, 0], PARAMS, dynamic_pressure=4000.0)
    dx_off = state_derivative(x, [0, 0], PARAMS)
    assert dx_wind[2] - dx_off[2] == pytest.approx(lift / PARAMS.model.mass)
    assert dx_wind[3] - dx_off[3] == pytest.approx(moment / PARAMS.model.pitch_inertia)


def test_end_positions_use_exact_kinematics_eq13():
    x = np.array([0.003, 0.05, 0.0, 0.0, 0.0, 0.0])
    half = 0.5 * PARAMS.model.magnet_length
    assert np.allclose(end_positions(x, PARAMS),
                       [0.003 + half * math.sin(0.05), 0.003 - half * math.sin(0.05)])


def test_xv_round_trip_is_exact():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, 6)) * [0.005, 0.02, 0.1, 0.5, 3.0, 3.0]
    xv = xv_from_state(x, PARAMS)
    assert np.allclose(state_from_xv(xv, PARAMS), x, rtol=0, atol=1e-12)
    assert np.allclose(xv_from_state(x[0], PARAMS), xv[0])


# ---------------------------------------------------------------- compiled kernels


def bits(values):
    """Return the exact bits of a float / bool tuple (float.hex tells -0.0 from 0.0)."""
    if not isinstance(values, tuple):
        values = (values,)
    return tuple(bool(v) if isinstance(v, (bool, np.bool_)) else float(v).hex() for v in values)


def random_cases(n=400, seed=7):
    """
    Return random (state, voltages, q) cases that cover contact and the current clamp.

    Heave spans both stops by +-3 mm, pitch up to 0.06 rad, the currents +-1.2 i_max with a
    quarter of them exactly at +-i_max, the voltages +-v_max.
    """
    rng = np.random.default_rng(seed)
    s, c = PARAMS.stops, PARAMS.coils
    x = np.column_stack([
        rng.uniform(s.z_min - 3e-3, s.z_max + 3e-3, n), rng.uniform(-0.06, 0.06, n),
        rng.uniform(-0.5, 0.5, n), rng.uniform(-5.0, 5.0, n),
        rng.uniform(-1.2, 1.2, (n, 2)) * c.i_max])
    at_limit = rng.random((n, 2)) < 0.25
    x[:, 4:][at_limit] = np.sign(rng.uniform(-1, 1, at_limit.sum())) * c.i_max
    u = rng.uniform(-1.0, 1.0, (n, 2)) * c.v_max
    q = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 6000.0, n))
    return [(tuple(float(v) for v in x[k]), float(u[k, 0]), float(u[k, 1]), float(q[k]))
            for k in range(n)]


def test_plant_config_holds_the_parameters_in_si_units_as_floats():
    cfg = FM.config
    m, c, st, a = PARAMS.model, PARAMS.coils, PARAMS.stops, PARAMS.aero
    expected = {
        'mass': m.mass, 'inertia': m.pitch_inertia, 'half_length': m.magnet_length / 2,
        'k_m': c.k_m, 'gap_upper': c.gap_upper, 'gap_lower': c.gap_lower,
        'x_front': c.x_front, 'x_rear': c.x_rear, 'r_front': c.resistance_front,
        'r_rear': c.resistance_rear, 'l_front': c.inductance_front,
        'l_rear': c.inductance_rear, 'v_max': c.v_max, 'i_max': c.i_max, 'z_min': st.z_min,
        'z_max': st.z_max, 'stop_stiffness': st.stiffness, 'stop_damping': st.damping,
        'damping_depth': st.damping_depth, 'area': a.reference_area,
        'chord': a.reference_length, 'cl0': a.cl0, 'cl_alpha': a.cl_alpha, 'cm0': a.cm0,
        'cm_alpha': a.cm_alpha, 'gravity': PARAMS.gravity}
    assert set(cfg._fields) == set(expected)
    for name, value in expected.items():
        assert type(getattr(cfg, name)) is float and getattr(cfg, name) == value, name


@pytest.mark.skipif(not jit.ENABLED, reason='numba not available or MSBS_JIT=0')
def test_kernels_are_compiled():
    for k in KERNELS:
        assert jit.python_source(k) is not k, k.__name__


def test_compiled_kernels_equal_their_python_source_bit_for_bit():
    p = FM.config
    py = {k.__name__: jit.python_source(k) for k in KERNELS}
    contact = clamped = 0
    for x, u_f, u_b, q in random_cases():
        z, th, zd, thd, i_f, i_b = x
        ends = end_kinematics(p, z, th, zd, thd)
        assert bits(ends) == bits(py['end_kinematics'](p, z, th, zd, thd))
        hc, ze1, ze5, zd1, zd5 = ends
        for ze, xc in ((ze1, FM.config.x_front), (ze5, FM.config.x_rear)):
            assert bits(pair_field(hc, ze, xc, FM.config.gap_upper, FM.config.gap_lower)) == bits(
                py['pair_field'](hc, ze, xc, FM.config.gap_upper, FM.config.gap_lower))
            assert bits(dipole_field(hc - xc, FM.config.gap_upper - ze)) == bits(
                py['dipole_field'](hc - xc, FM.config.gap_upper - ze))
        assert bits(pair_forces(p, hc, ze1, ze5, i_f, i_b)) == bits(
            py['pair_forces'](p, hc, ze1, ze5, i_f, i_b))
        for ze, zde in ((ze1, zd1), (ze5, zd5)):
            assert bits(stop_force(p, ze, zde)) == bits(py['stop_force'](p, ze, zde))
        assert bits(aero_force(p, th, q)) == bits(py['aero_force'](p, th, q))
        ld = nonlinear_loads(p, x, q)
        assert bits(ld) == bits(py['nonlinear_loads'](p, x, q))
        dx = nonlinear_deriv(p, tuple(x), u_f, u_b, q)
        assert bits(dx) == bits(py['nonlinear_deriv'](p, x, u_f, u_b, q))
        contact += ld[8] or ld[9]
        clamped += (abs(i_f) >= FM.config.i_max and dx[4] == 0.0) or (
            abs(i_b) >= FM.config.i_max and dx[5] == 0.0)
    # the random cases do cover the stops and the amplifier clamp
    assert contact > 100 and clamped > 20


def test_pair_field_floors_the_coil_distance():
    hc = FM.config.half_length
    z_end = FM.config.gap_upper - 0.2 * MIN_DISTANCE  # nearer the upper coil than the floor allows
    dxa, dxb = hc - FM.config.x_front, -hc - FM.config.x_front
    d_l = FM.config.gap_lower + z_end
    expected = 0.0
    expected += dipole_field(dxa, MIN_DISTANCE) - dipole_field(dxb, MIN_DISTANCE)
    expected += dipole_field(dxa, d_l) - dipole_field(dxb, d_l)
    for f in (pair_field, jit.python_source(pair_field)):
        cfg = FM.config
        assert f(hc, z_end, cfg.x_front, cfg.gap_upper, cfg.gap_lower) == expected


def test_plant_input_saturates_or_rejects_and_compiled_equals_python_source():
    v = FM.config.v_max
    py = jit.python_source(plant_input)
    # a command at the limit (a controller that clipped itself) reached it: saturated
    cases = {(3.0, -4.0): (3.0, -4.0, False, False, True),
             (-0.0, v): (-0.0, v, False, True, True),
             (-v, 0.999 * v): (-v, 0.999 * v, True, False, True),
             (v * (1 - 1e-7), -v * (1 - 1e-5)): (v * (1 - 1e-7), -v * (1 - 1e-5), True, False,
                                                 True),
             (2 * v, -1e9): (v, -v, True, True, True),
             (-1.5 * v, 1.0): (-v, 1.0, True, False, True),
             (math.nan, 1.0): (7.0, -2.0, False, False, False),
             (1.0, -math.inf): (7.0, -2.0, False, False, False)}
    for (u_f, u_b), expected in cases.items():
        out = plant_input(FM.config, u_f, u_b, 7.0, -2.0)
        assert bits(out) == bits(expected) == bits(py(FM.config, u_f, u_b, 7.0, -2.0))


def integrate_cases():
    """Return integrate cases: random ones plus runs that drive the currents into the clamp."""
    cases = random_cases(n=120, seed=11)
    i_max, v_max = FM.config.i_max, FM.config.v_max
    cases += [((0.0, 0.01, 0.0, 0.0, 0.999 * i_max, -0.999 * i_max), v_max, -v_max, 0.0),
              ((0.0, 0.0, 0.0, 0.0, i_max, i_max), v_max, v_max, 3000.0)]
    return cases


@pytest.mark.parametrize('substeps', [1, 4])
def test_compiled_integrate_equals_python_source_and_the_reference_rk4(substeps):
    p = FM.config
    dt = PARAMS.timing.control_period / substeps
    py_integrate = jit.python_source(nonlinear_integrate)
    i_max = FM.config.i_max
    clamped = 0
    for x, u_f, u_b, q in integrate_cases():
        out = nonlinear_integrate(p, tuple(x), u_f, u_b, q, dt, substeps)
        assert bits(out) == bits(py_integrate(p, x, u_f, u_b, q, dt, substeps))
        ref = rk4_reference(lambda s, u_f=u_f, u_b=u_b, q=q: FM.deriv(*s, u_f, u_b, q), x, dt,
                            substeps, clip={4: (-i_max, i_max), 5: (-i_max, i_max)})
        assert bits(out) == bits(tuple(ref))
        assert bits(FM.integrate(x, u_f, u_b, q, dt * substeps, substeps)) == bits(out)
        assert abs(out[4]) <= FM.config.i_max and abs(out[5]) <= FM.config.i_max
        clamped += abs(out[4]) == FM.config.i_max or abs(out[5]) == FM.config.i_max
    assert clamped >= 2


def _oscillator(cfg, x, u_f, u_b, q):
    """x0'' = -cfg[0]^2 x0 (x1 = x0'), x2' = u_f, x3' = u_b, x4' = q, x5' = 0."""
    return x[1], -cfg[0] * cfg[0] * x[0], u_f, u_b, q, 0.0


_oscillator_kernel = jit.numba.njit(_oscillator) if jit.ENABLED else _oscillator
_NO_BOUNDS = ((-math.inf,) * 6, (math.inf,) * 6)


def test_rk4_is_fourth_order_on_a_harmonic_oscillator():
    omega = 40.0
    errors = []
    for substeps in (50, 100):
        dt = 0.1 / substeps
        x = rk4(_oscillator_kernel, (omega,), (1.0, 0.0, 0.0, 0.0, 0.0, 0.0), (2.0, -3.0), 5.0,
                dt, substeps, _NO_BOUNDS)
        errors.append(abs(x[0] - math.cos(omega * 0.1)))
        # the held inputs integrate exactly (a constant rate)
        assert x[2:5] == pytest.approx((0.2, -0.3, 0.5), rel=1e-12)
    assert 14.0 < errors[0] / errors[1] < 18.0      # 2^4 for half the step


def test_rk4_clips_each_component_to_its_bounds_after_every_step():
    bounds = ((-math.inf, -math.inf, -math.inf, -0.05, -math.inf, -math.inf),
              (math.inf, math.inf, 0.01, math.inf, math.inf, math.inf))
    # x2 rises at 1/s and stops at 0.01; x3 falls at 1/s and stops at -0.05; x4 is free
    x = rk4(_oscillator_kernel, (0.0,), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (1.0, -1.0), 1.0,
            0.001, 100, bounds)
    assert x[2] == 0.01 and x[3] == -0.05 and x[4] == pytest.approx(0.1, rel=1e-12)


_INTERPRETED = """
import json, sys
from msbs_core import jit
from msbs_core.params import load_params
from msbs_core.physics import fast_model, nonlinear_deriv, nonlinear_integrate, nonlinear_loads
assert not jit.ENABLED
p = fast_model(load_params()).config
out = []
for x, u_f, u_b, q in json.load(sys.stdin):
    r = (nonlinear_deriv(p, tuple(x), u_f, u_b, q) + nonlinear_loads(p, tuple(x), q)
         + nonlinear_integrate(p, tuple(x), u_f, u_b, q, 1.25e-4, 4))
    out.append([v if isinstance(v, bool) else float(v).hex() for v in r])
json.dump(out, sys.stdout)
"""


@pytest.mark.skipif(not jit.ENABLED, reason='numba not available or MSBS_JIT=0')
def test_compiled_kernels_equal_an_interpreted_run_bit_for_bit():
    # python_source() of a kernel still calls the compiled kernels it uses: only a process
    # with MSBS_JIT=0 runs the whole chain (integrate -> deriv -> pair_field ...) as Python
    cases = integrate_cases()[::3]
    package_root = os.path.dirname(os.path.dirname(physics.__file__))
    env = dict(os.environ, MSBS_JIT='0',
               PYTHONPATH=os.pathsep.join([package_root] + sys.path))
    run = subprocess.run([sys.executable, '-c', _INTERPRETED], input=json.dumps(cases),
                         capture_output=True, text=True, env=env, timeout=120, check=True)
    interpreted = json.loads(run.stdout)
    p = FM.config
    for (x, u_f, u_b, q), ref in zip(cases, interpreted, strict=True):
        r = (nonlinear_deriv(p, tuple(x), u_f, u_b, q) + nonlinear_loads(p, tuple(x), q)
             + nonlinear_integrate(p, tuple(x), u_f, u_b, q, 1.25e-4, 4))
        assert list(bits(r)) == ref


@pytest.mark.parametrize('theta', [0.0, 0.00995, -0.2, 0.6, 1.2])
def test_pitch_from_ends_inverts_eq_13_where_arctan_does_not(theta):
    length = PARAMS.model.magnet_length
    z_o = 1.5e-3
    z_e1 = z_o + length / 2 * math.sin(theta)                 # Eq. 13 as printed
    z_e5 = z_o - length / 2 * math.sin(theta)
    for function in (pitch_from_ends, jit.python_source(pitch_from_ends)):
        assert function(z_e1, z_e5, length) == pytest.approx(theta, abs=1e-15, rel=1e-13)
    if abs(theta) >= 0.2:     # the paper's arctan form of Eq. 33 is off by ~theta^3 / 2
        assert abs(math.atan((z_e1 - z_e5) / length) - theta) > 1e-3
    # arrays elementwise, the ratio clipped at +-1 (ends further apart than L_per)
    out = pitch_from_ends_array(np.array([z_e1, length, -2.0 * length]),
                                np.array([z_e5, 0.0, 0.0]), length)
    assert out[0] == pytest.approx(theta, abs=1e-15, rel=1e-13)
    assert out[1] == math.pi / 2 and out[2] == -math.pi / 2
