"""
The continuous LQR closed loop of the python-control comparison, compiled (run_all, section c).

RK4 over the core's compiled vector field (:func:`msbs_core.physics.nonlinear_deriv`) with the
benchmark's continuous LQR state feedback on X_v (Eq. 13 kinematics) evaluated at every stage,
the same loop that ``run_all._core_rk4`` integrates with numpy stages. Module-level kernels, so
numba caches them next to this file instead of compiling them in every benchmark run.
"""

import numpy as np

from msbs_core.jit import kernel
from msbs_core.physics import end_kinematics, nonlinear_deriv

__all__ = ['lqr_rk4']


@kernel
def _closed_loop_deriv(p, gain, x_op, u_op, v_max, q, x):
    """Return dx/dt under u = clip(u_op - K (X_v - x_op), +-v_max)."""
    _, ze1, ze5, zd1, zd5 = end_kinematics(p, x[0], x[1], x[2], x[3])      # Eq. 13
    xv = np.array([ze1, zd1, x[4], ze5, zd5, x[5]]) - x_op
    u = np.empty(2)
    for j in range(2):
        u[j] = min(max(u_op[j] - np.dot(gain[j], xv), -v_max), v_max)
    return np.array(nonlinear_deriv(p, (x[0], x[1], x[2], x[3], x[4], x[5]), u[0], u[1], q))


@kernel
def lqr_rk4(p, gain, x_op, u_op, v_max, q, x0, n_samples, h, substeps):
    """
    Integrate the loop with fixed-step RK4 (``substeps`` steps of ``h`` per sample).

    Returns the states at the ``n_samples`` sample times, shape (n_samples, 6).
    """
    out = np.empty((n_samples, 6))
    x = x0.copy()
    out[0] = x
    for k in range(1, n_samples):
        for _ in range(substeps):
            k1 = _closed_loop_deriv(p, gain, x_op, u_op, v_max, q, x)
            k2 = _closed_loop_deriv(p, gain, x_op, u_op, v_max, q, x + 0.5 * h * k1)
            k3 = _closed_loop_deriv(p, gain, x_op, u_op, v_max, q, x + 0.5 * h * k2)
            k4 = _closed_loop_deriv(p, gain, x_op, u_op, v_max, q, x + h * k3)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[k] = x
    return out
