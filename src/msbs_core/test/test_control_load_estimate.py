"""The Kalman filter's load states and the decoupling law on the load-augmented model."""

import math

import numpy as np
import scipy.linalg

from msbs_core.control.controller import Controller, EstimatorSettings
from msbs_core.control.estimator import load_augmented, SteadyStateKalman
from msbs_core.control.feedback_decoupling import decoupling_law
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params

PARAMS = load_params()
DT = PARAMS.timing.control_period


def _truth_step(lin, load):
    """Return (Phi, Gamma_u, gamma_load) of the exact ZOH step with a constant load [m/s^2]."""
    n = 6
    big = np.zeros((n + 4, n + 4))
    big[:n, :n] = lin.A
    big[:n, n:n + 2] = lin.B
    big[1, n + 2] = 1.0             # the load accelerates the front end ...
    big[4, n + 3] = 1.0             # ... and the rear end
    phi = scipy.linalg.expm(big * DT)
    return phi[:n, :n], phi[:n, n:n + 2], phi[:n, n + 2:] @ np.asarray(load)


def test_the_load_states_converge_to_a_constant_end_acceleration_through_latency():
    lin = analytic_linear_model(PARAMS)
    load = np.array([0.3, -0.12])                   # [m/s^2], e.g. a lift and a nose-up moment
    kf = SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op, dt=DT, latency_steps=1,
                           load_std=EstimatorSettings().load_std)
    phi, gamma, push = _truth_step(lin, load)
    x = np.zeros(6)
    prev = x.copy()
    for k in range(600):                            # 0.3 s
        kf.update(lin.x_op[[0, 3, 2, 5]] + prev[[0, 3, 2, 5]], [True] * 4)
        u = np.array([0.2 * math.sin(k * 0.05), -0.2 * math.cos(k * 0.03)])
        kf.push_input(lin.u_op + u)
        prev = x.copy()
        x = phi @ x + gamma @ u + push
    assert np.allclose(kf.load, load, rtol=0.01, atol=1e-3)
    assert np.allclose(kf.deviation[[1, 4]], prev[[1, 4]], rtol=1e-3)   # rates of step k


def test_without_load_states_the_filter_is_the_six_state_one():
    lin = analytic_linear_model(PARAMS)
    kf = SteadyStateKalman(lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op, dt=DT)
    assert kf.ad.shape == (6, 6) and kf.gain.shape == (6, 4)
    assert np.all(kf.load == 0.0)


def test_the_augmented_decoupling_law_keeps_eq_24_to_27_and_sees_the_load_in_d2y():
    lin = analytic_linear_model(PARAMS)
    plain = decoupling_law(lin.A, lin.B, lin.C)
    law = decoupling_law(*load_augmented(lin.A, lin.B, lin.C))
    assert law.relative_degrees == plain.relative_degrees == (2, 2)
    assert np.allclose(law.E, plain.E)                              # Eq. 24
    assert np.allclose(law.K_bar[:, :6], plain.K_bar)               # Eq. 27
    # d2y/dt2 of each end is its acceleration: the model's plus the load state's
    for i, (row, col) in enumerate(((1, 6), (4, 7))):
        d2 = law.derivative_maps[i][2]
        assert np.allclose(d2[:6], lin.A[row])
        assert d2[col] == 1.0 and d2[13 - col] == 0.0


def test_the_controller_reports_the_load_as_lift_and_pitching_moment():
    ctrl = Controller(PARAMS, strategy='feedback_decoupling')
    m = PARAMS.model
    lift, moment = 0.5, 0.002                       # [N], [N m]
    half = 0.5 * m.magnet_length
    accel = np.array([lift / m.mass + half * moment / m.pitch_inertia,
                      lift / m.mass - half * moment / m.pitch_inertia])
    ctrl.estimator.reset(x0=np.concatenate([ctrl.x_op, accel]), initialised=True)
    assert np.allclose(ctrl.load_estimate(), [lift, moment], rtol=1e-9)
