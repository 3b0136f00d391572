"""Tests of the linear models and decoupling matrices (msbs_core.linearization)."""

from msbs_core.control.feedback_decoupling import decoupling_law
from msbs_core.linearization import (
    analytic_linear_model, max_relative_error, numerical_linear_model)
from msbs_core.params import load_params, override_params
import numpy as np
import pytest

PARAMS = load_params()


def _law(lin):
    return decoupling_law(lin.A, lin.B, lin.C)


@pytest.mark.parametrize('z_cm', [0.0, 0.005, -0.008])
def test_analytic_and_numerical_linearizations_agree(z_cm):
    ana = analytic_linear_model(PARAMS, z_cm=z_cm)
    num = numerical_linear_model(PARAMS, z_cm=z_cm)
    assert max_relative_error(ana.A, num.A) < 1e-4
    assert max_relative_error(ana.B, num.B) < 1e-4
    assert np.array_equal(ana.C, num.C)
    assert np.allclose(ana.x_op, num.x_op) and np.allclose(ana.u_op, num.u_op)
    for name in ('k_fi', 'k_fz', 'k_bi', 'k_bz'):
        assert getattr(num, name) == pytest.approx(getattr(ana, name), rel=1e-4)


def test_max_relative_error_detects_a_wrong_entry():
    ana = analytic_linear_model(PARAMS)
    wrong = ana.A.copy()
    wrong[1, 3] *= 1.001
    assert max_relative_error(ana.A, wrong) == pytest.approx(1e-3, rel=1e-6)


def test_open_loop_model_has_a_positive_real_eigenvalue():
    poles = analytic_linear_model(PARAMS).poles()
    real_positive = [p for p in poles if abs(p.imag) < 1e-9 and p.real > 0.0]
    assert real_positive
    # heave pole sqrt(2 k_z / m) in the intended 15-25 rad/s band
    lin = analytic_linear_model(PARAMS)
    heave = np.sqrt((lin.k_fz + lin.k_bz) / PARAMS.model.mass)
    assert 15.0 < heave < 25.0
    assert np.min(np.abs(poles - heave)) < 1e-9 * heave


def test_stiffness_sign_is_destabilising_and_scalable():
    lin = analytic_linear_model(PARAMS)
    assert lin.k_fz > 0 and lin.k_bz > 0 and lin.k_fi > 0 and lin.k_bi > 0
    stiff = analytic_linear_model(PARAMS.mismatched(stiffness=1.3))
    assert stiff.k_fz == pytest.approx(1.3 * lin.k_fz)
    assert stiff.k_fi == pytest.approx(lin.k_fi)


def test_numerical_model_includes_the_aerodynamic_derivatives():
    q = 5000.0
    windy = override_params(PARAMS, {'aero.dynamic_pressure': q})
    a = PARAMS.aero
    # same operating point (currents carry weight minus lift); analytic model has no aero terms
    wind = numerical_linear_model(windy)
    off = analytic_linear_model(windy)
    m = PARAMS.model
    half = 0.5 * m.magnet_length
    # d(z_e1'')/d(z_e1) changes by (dF_L/dtheta / m + half dM/dtheta / J) / L_per
    d_lift = q * a.reference_area * a.cl_alpha
    d_moment = q * a.reference_area * a.reference_length * a.cm_alpha
    expected = (d_lift / m.mass + half * d_moment / m.pitch_inertia) / m.magnet_length
    assert wind.A[1, 0] - off.A[1, 0] == pytest.approx(expected, rel=1e-5)


def test_decoupling_gives_two_triple_integrators():
    lin = analytic_linear_model(PARAMS)
    dec = decoupling_law(lin.A, lin.B, lin.C)
    assert dec.relative_degrees == (2, 2)
    a_cl = lin.A - lin.B @ dec.K_bar
    b_cl = lin.B @ dec.F_bar
    c = lin.C
    assert np.allclose(c @ b_cl, 0.0)
    assert np.allclose(c @ a_cl @ b_cl, 0.0)
    assert np.allclose(c @ a_cl @ a_cl @ b_cl, np.eye(2))          # Eq. 28: 1/s^3
    assert np.allclose(c @ np.linalg.matrix_power(a_cl, 3), 0.0, atol=1e-9)


def test_decoupling_gain_has_the_structure_of_notes_md():
    lin = analytic_linear_model(PARAMS)
    dec = decoupling_law(lin.A, lin.B, lin.C)
    c = PARAMS.coils
    k = dec.K_bar
    scale = np.max(np.abs(k))
    for i, j in [(0, 0), (0, 3), (0, 4), (0, 5), (1, 0), (1, 1), (1, 2), (1, 3)]:
        assert abs(k[i, j]) < 1e-12 * scale, (i, j)
    assert k[0, 2] == pytest.approx(-c.resistance_front)
    assert k[1, 5] == pytest.approx(-c.resistance_rear)
    assert k[0, 1] == pytest.approx(c.inductance_front * lin.k_fz / lin.k_fi)
    assert k[1, 4] == pytest.approx(c.inductance_rear * lin.k_bz / lin.k_bi)


def test_input_transformation_off_diagonal_sign_follows_inertia():
    # J < m L^2 / 4 here: F_bar off-diagonal positive (Eq. 40 prints it negative)
    m = PARAMS.model
    assert m.pitch_inertia < m.mass * m.magnet_length ** 2 / 4
    f_bar = _law(analytic_linear_model(PARAMS)).F_bar
    assert f_bar[0, 1] > 0 and f_bar[1, 0] > 0
    heavy = PARAMS.mismatched(inertia=3.0)
    assert heavy.model.pitch_inertia > m.mass * m.magnet_length ** 2 / 4
    assert _law(analytic_linear_model(heavy)).F_bar[0, 1] < 0
