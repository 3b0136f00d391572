"""Tests of the nonlinear vector field (msbs_core.physics)."""

import math

from msbs_core.params import load_params, override_params
from msbs_core.physics import (
    aero_loads, dipole_field, end_positions, loads, pair_g, pair_g_dz, state_derivative,
    state_from_xv, xv_from_state)
import numpy as np
import pytest

PARAMS = load_params()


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
