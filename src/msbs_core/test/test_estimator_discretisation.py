"""The estimator's zero-order-hold discretisation (that of scipy.signal.cont2discrete)."""

import numpy as np
import pytest
from scipy.linalg import expm

from msbs_core.control.estimator import discretise, load_augmented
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


def test_controller_model_discretisation_is_bit_for_bit_that_of_scipy_cont2discrete():
    # the estimator computes what cont2discrete(method='zoh') does without importing
    # scipy.signal: the same bits, so a run's bag does not depend on which one is used
    from scipy.signal import cont2discrete
    lin = analytic_linear_model(PARAMS)
    mismatched = analytic_linear_model(PARAMS.mismatched(mass=1.15, inductance=16.0))
    for a, b in ((lin.A, lin.B), (mismatched.A, mismatched.B), load_augmented(lin.A, lin.B)):
        n, m = b.shape
        expected = cont2discrete((a, b, np.zeros((1, n)), np.zeros((1, m))), DT, method='zoh')
        ad, bd = discretise(a, b, DT)
        assert np.array_equal(ad, expected[0]) and np.array_equal(bd, expected[1])


def test_controller_module_does_not_import_scipy_signal():
    # scipy.signal (and scipy.stats with it) is most of a controller process's import time
    import subprocess
    import sys
    code = ('import sys, msbs_core.control.controller; '
            'sys.exit(int("scipy.signal" in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
