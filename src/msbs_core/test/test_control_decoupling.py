"""Feedback decoupling (Eq. 23-29) on the project's linear model, checked with python-control."""

import numpy as np
import pytest

control = pytest.importorskip('control')

from msbs_core.control.feedback_decoupling import (  # noqa: E402
    decoupling_law, FeedbackDecouplingController, relative_degrees, SingularDecouplingError)
from msbs_core.control.gains import default_gains  # noqa: E402
from msbs_core.linearization import analytic_linear_model  # noqa: E402
from msbs_core.params import load_params  # noqa: E402


@pytest.fixture(scope='module')
def model():
    return analytic_linear_model(load_params())


def test_relative_degrees_are_computed_as_two_for_the_project_model(model):
    assert relative_degrees(model.A, model.B, model.C) == (2, 2)


def test_relative_degree_is_computed_not_assumed():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    assert relative_degrees(a, b, [[1.0, 0.0]]) == (1,)
    assert relative_degrees(a, b, [[0.0, 1.0]]) == (0,)
    assert relative_degrees(a, np.zeros((2, 1)), [[1.0, 0.0]]) == (1,)


def test_singular_decoupling_matrix_raises_a_clear_error(model):
    b = model.B.copy()
    b[5, 1] = 0.0
    b[2, 1] = b[2, 0]                   # both inputs drive the front coil: E_v singular
    with pytest.raises(SingularDecouplingError, match='Eq. 25'):
        decoupling_law(model.A, b, model.C)
    assert issubclass(SingularDecouplingError, ValueError)


def test_decoupling_law_is_eq_24_to_27_written_out(model):
    # relative degree 2 for both outputs: E_v = C A^2 B (Eq. 24), L_v = C A^3 (Eq. 26)
    law = decoupling_law(model.A, model.B, model.C)
    a, b, c = model.A, model.B, model.C
    assert np.allclose(law.E, c @ a @ a @ b, rtol=1e-12, atol=0.0)
    assert np.allclose(law.L, c @ a @ a @ a, rtol=1e-12, atol=0.0)
    assert np.allclose(law.F_bar, np.linalg.inv(law.E))
    assert np.allclose(law.K_bar, law.F_bar @ law.L)


def test_decoupled_loop_is_diag_one_over_s_cubed_from_1_to_1000_hz(model):
    law = decoupling_law(model.A, model.B, model.C)
    closed = control.ss(model.A - model.B @ law.K_bar, model.B @ law.F_bar, model.C,
                        np.zeros((2, 2)))                                   # Eq. 28
    omega = 2 * np.pi * np.logspace(0, 3, 200)
    response = closed.frequency_response(omega)
    mag = np.abs(response.complex)                                          # (2, 2, n)
    diag = np.minimum(mag[0, 0], mag[1, 1])
    off = np.maximum(mag[0, 1], mag[1, 0])
    assert np.all(off < 1e-9 * diag)
    assert np.allclose(mag[0, 0], omega ** -3.0, rtol=1e-6)
    assert np.allclose(mag[1, 1], omega ** -3.0, rtol=1e-6)


def test_nominal_controllers_make_every_closed_loop_pole_stable(model):
    law = decoupling_law(model.A, model.B, model.C)
    k = default_gains().feedback_decoupling
    n = 6
    # augmented state [x, integral(e_1), integral(e_2)]; v = -(ki q + kp y + kd y' + kdd y'')
    maps = [np.vstack([m, np.zeros((3 - m.shape[0], n))]) for m in law.derivative_maps]
    g = np.array([k.kp, k.kd, k.kdd])
    kx = np.array([g @ m for m in maps])                                    # (2, 6)
    a_cl = np.zeros((n + 2, n + 2))
    a_cl[:n, :n] = model.A - model.B @ law.K_bar - model.B @ law.F_bar @ kx
    a_cl[:n, n:] = -model.B @ law.F_bar * k.ki
    a_cl[n:, :n] = model.C
    poles = control.ss(a_cl, np.zeros((n + 2, 1)), np.eye(n + 2), 0).poles()
    assert np.all(poles.real < 0.0)
    assert np.max(poles.real) == pytest.approx(-2.0, rel=0.05)


def test_a_filtered_pid_alone_cannot_stabilise_one_over_s_cubed():
    s = control.tf('s')
    for kp, ki, kd, n in [(17.0, 53.0, 0.95, 373.0), (1.0, 0.15, 0.05, 800.0),
                          (1e4, 1e3, 1e3, 100.0)]:
        pid = kp + ki / s + kd * n / (1 + n / s)                           # Eq. 38
        loop = control.feedback(pid / s ** 3, 1)
        assert np.any(loop.poles().real > 0.0), (kp, ki, kd, n)


def test_update_integrates_the_error_only_while_no_voltage_is_clipped(model):
    # conditional integration, the one rule of the law (docs/control.md, "Integration rule")
    dt, v_max = 5e-4, 20.0
    law = FeedbackDecouplingController(model.A, model.B, model.C,
                                       gains=default_gains().feedback_decoupling, dt=dt)
    u_op = np.asarray(model.u_op, dtype=float)
    r = np.array([1e-4, -2e-4])
    small = np.zeros(6)
    out = law.update(small, r, u_op=u_op, v_max=v_max)
    assert not out.saturated.any() and np.all(np.abs(out.voltage) < v_max)
    assert np.array_equal(out.errors, -r)            # y = 0 at the operating point
    assert np.array_equal(law.integral, dt * -r)     # integrated: I = dt e
    before = law.integral
    large = np.array([5e-2, 0.0, 0.0, -5e-2, 0.0, 0.0])    # a pitch error far off
    out = law.update(large, r, u_op=u_op, v_max=v_max)
    assert out.saturated.any() and np.max(np.abs(out.voltage)) == v_max
    assert np.array_equal(law.integral, before)      # frozen while clipped
