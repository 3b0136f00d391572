"""The estimator's zero-order-hold discretisation (scipy.signal.cont2discrete)."""

import numpy as np
import pytest
from scipy.linalg import expm

from msbs_core.control.estimator import discretise
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params

PARAMS = load_params()
DT = PARAMS.timing.control_period


def test_double_integrator_discretises_to_the_hand_worked_zoh_matrices():
    ad, bd = discretise([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], DT)
    assert ad == pytest.approx(np.array([[1.0, DT], [0.0, 1.0]]), rel=1e-14, abs=1e-18)
    assert bd == pytest.approx(np.array([[DT ** 2 / 2], [DT]]), rel=1e-12)


def test_controller_model_discretisation_equals_the_block_matrix_exponential():
    # Van Loan: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]] (the matrices used before)
    lin = analytic_linear_model(PARAMS)
    n, m = lin.B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = lin.A
    block[:n, n:] = lin.B
    reference = expm(block * DT)
    ad, bd = discretise(lin.A, lin.B, DT)
    assert np.abs(ad - reference[:n, :n]).max() < 1e-12 * np.abs(reference[:n, :n]).max()
    assert np.abs(bd - reference[:n, n:]).max() < 1e-12 * np.abs(reference[:n, n:]).max()
