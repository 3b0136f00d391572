"""
Linear models of the vertical suspension about an equilibrium (Eq. 7-12, 17-22).

Coordinates are those of Eq. 17, ``X_v = [z_e1, dz_e1/dt, I_vf, z_e5, dz_e5/dt, I_vb]``, and
the models act on DEVIATIONS from the operating point: d(dX_v)/dt = A dX_v + B du,
dy = C dX_v, with dX_v = X_v - x_op and du = u - u_op.

Stiffness sign convention (differs from the paper, documented in docs/plant.md): here
``k_fz = dF_f/dz_e1`` and ``k_bz = dF_b/dz_e5`` [N/m], so a positive value is destabilising
(the force grows as the end rises towards the nearer, upper core). Eq. 9/10 write
F = k_i I + k_z (z_op - z), i.e. the paper's k_vfz equals ``-k_fz``. ``k_fi = dF_f/dI_vf``,
``k_bi = dF_b/dI_vb`` [N/A] (positive: positive current lifts).

With p = 1/m and q = L_per^2 / (4 J_y), Eq. 20/21 become

    a21 = (p + q) k_fz, a23 = (p + q) k_fi, a24 = (p - q) k_bz, a26 = (p - q) k_bi,
    a51 = (p - q) k_fz, a53 = (p - q) k_fi, a54 = (p + q) k_bz, a56 = (p + q) k_bi,
    a33 = -R_vf / L_vf, a66 = -R_vb / L_vb, b31 = 1 / L_vf, b62 = 1 / L_vb.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .equilibrium import Equilibrium, solve_equilibrium
from .params import MsbsParams
from .physics import fast_model, pair_g, pair_g_dz, state_derivative, xv_from_state

__all__ = [
    'LinearModel',
    'analytic_linear_model',
    'max_relative_error',
    'numerical_linear_model',
    'output_matrix',
]


def output_matrix() -> np.ndarray:
    """Return C_v of Eq. 22 (outputs z_e1, z_e5), shape (2, 6)."""
    c = np.zeros((2, 6))
    c[0, 0] = 1.0
    c[1, 3] = 1.0
    return c


@dataclass(frozen=True, eq=False)
class LinearModel:
    """
    Linear model in X_v coordinates (Eq. 22) about an operating point.

    Attributes
    ----------
    A : numpy.ndarray, shape (6, 6)
        State matrix A_v [1/s, 1/s^2, ... per entry].
    B : numpy.ndarray, shape (6, 2)
        Input matrix B_v [A/(V s)].
    C : numpy.ndarray, shape (2, 6)
        Output matrix C_v [-].
    x_op : numpy.ndarray, shape (6,)
        X_v at the operating point.
    u_op : numpy.ndarray, shape (2,)
        Voltages at the operating point [V].
    k_fi, k_bi : float
        Current stiffness of the front / rear pair [N/A] (Eq. 9/10).
    k_fz, k_bz : float
        Positional stiffness dF/dz_end of the front / rear pair [N/m] (positive = destabilising;
        the paper's k_vfz, k_vbz are the negatives).
    equilibrium : Equilibrium
        The operating point in plant coordinates.
    method : str
        ``'analytic'`` (Eq. 20-22) or ``'numerical'`` (Jacobian of the nonlinear model).

    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x_op: np.ndarray
    u_op: np.ndarray
    k_fi: float
    k_fz: float
    k_bi: float
    k_bz: float
    equilibrium: Equilibrium
    method: str

    @property
    def D(self) -> np.ndarray:  # noqa: N802 (matrix name)
        """Return the zero feedthrough matrix, shape (2, 2)."""
        return np.zeros((2, 2))

    @property
    def y_op(self) -> np.ndarray:
        """Return the outputs [z_e1, z_e5] at the operating point [m]."""
        return self.C @ self.x_op

    def poles(self) -> np.ndarray:
        """Return the eigenvalues of A [1/s], sorted by real part (descending)."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-ev.real)]


def _stiffnesses(params: MsbsParams, eq: Equilibrium):
    """Return (k_fi, k_fz, k_bi, k_bz) at an equilibrium from Eq. 6-10."""
    fm = fast_model(params)
    h = fm.config.half_length
    th = eq.pitch
    ze1 = eq.z_cm + h * math.sin(th)
    ze5 = eq.z_cm - h * math.sin(th)
    k_fi = fm.config.k_m * pair_g(params, 'front', ze1, th)
    k_bi = fm.config.k_m * pair_g(params, 'rear', ze5, th)
    scale = params.coils.stiffness_scale
    k_fz = scale * fm.config.k_m * eq.currents[0] * pair_g_dz(params, 'front', ze1, th)
    k_bz = scale * fm.config.k_m * eq.currents[1] * pair_g_dz(params, 'rear', ze5, th)
    return float(k_fi), float(k_fz), float(k_bi), float(k_bz)


def analytic_linear_model(params: MsbsParams, *, z_cm: float = 0.0,
                          pitch: float = 0.0) -> LinearModel:
    """
    Return the analytic A_v, B_v, C_v of Eq. 20-22 at the equilibrium (z_cm, pitch).

    The stiffnesses are evaluated at the operating point (Eq. 7-10); the rigid-body part uses
    the small-angle kinematics of Eq. 14 and the wind-off loads of Eq. 5 (no aerodynamic
    derivatives), exactly as in the paper. It equals :func:`numerical_linear_model` at zero
    pitch and zero dynamic pressure.

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    z_cm : float
        Heave of the operating point [m].
    pitch : float
        Pitch of the operating point [rad].

    Returns
    -------
    LinearModel

    """
    eq = solve_equilibrium(params, z_cm=z_cm, pitch=pitch)
    k_fi, k_fz, k_bi, k_bz = _stiffnesses(params, eq)
    m = params.model
    c = params.coils
    p = 1.0 / m.mass
    q = m.magnet_length ** 2 / (4.0 * m.pitch_inertia)
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[3, 4] = 1.0
    a[1, 0], a[1, 2], a[1, 3], a[1, 5] = (p + q) * k_fz, (p + q) * k_fi, \
        (p - q) * k_bz, (p - q) * k_bi                                     # Eq. 20
    a[4, 0], a[4, 2], a[4, 3], a[4, 5] = (p - q) * k_fz, (p - q) * k_fi, \
        (p + q) * k_bz, (p + q) * k_bi                                     # Eq. 21
    a[2, 2] = -c.resistance_front / c.inductance_front                     # Eq. 15
    a[5, 5] = -c.resistance_rear / c.inductance_rear                       # Eq. 16
    b = np.zeros((6, 2))
    b[2, 0] = 1.0 / c.inductance_front
    b[5, 1] = 1.0 / c.inductance_rear
    return LinearModel(A=a, B=b, C=output_matrix(), x_op=xv_from_state(eq.state, params),
                       u_op=eq.voltages.copy(), k_fi=k_fi, k_fz=k_fz, k_bi=k_bi, k_bz=k_bz,
                       equilibrium=eq, method='analytic')


def _state_to_xv_jacobian(params: MsbsParams, pitch: float) -> np.ndarray:
    """Return dX_v/dx at rest (zero rates) for the exact kinematics of Eq. 13."""
    hc = 0.5 * params.model.magnet_length * math.cos(pitch)
    t = np.zeros((6, 6))
    t[0, 0], t[0, 1] = 1.0, hc
    t[1, 2], t[1, 3] = 1.0, hc
    t[2, 4] = 1.0
    t[3, 0], t[3, 1] = 1.0, -hc
    t[4, 2], t[4, 3] = 1.0, -hc
    t[5, 5] = 1.0
    return t


def numerical_linear_model(params: MsbsParams, *, z_cm: float = 0.0, pitch: float = 0.0,
                           eps: float = 1e-6,
                           dynamic_pressure: Optional[float] = None) -> LinearModel:
    """
    Return the Jacobian of the nonlinear model at the equilibrium, in X_v coordinates.

    Central differences of :func:`msbs_core.physics.state_derivative` in plant coordinates,
    then A_v = T A_x T^-1, B_v = T B_x with T = dX_v/dx (Eq. 13 at zero rates).

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    z_cm, pitch : float
        Operating point [m], [rad].
    eps : float
        Central-difference step in SI units of each state / input component.
    dynamic_pressure : float, optional
        q [Pa]; default ``params.aero.dynamic_pressure`` (the aerodynamic derivatives are
        included).

    Returns
    -------
    LinearModel
        ``k_*`` are recovered from the Jacobian: k_fi, k_bi from dF/dI and k_fz, k_bz from
        dF/dz_end (at zero pitch they equal the analytic ones).

    """
    if not (math.isfinite(eps) and eps > 0.0):
        raise ValueError(f'eps must be finite and > 0, got {eps!r}')
    eq = solve_equilibrium(params, z_cm=z_cm, pitch=pitch, dynamic_pressure=dynamic_pressure)
    q = eq.dynamic_pressure
    x0 = eq.state
    u0 = eq.voltages

    def f(x, u):
        return state_derivative(x, u, params, dynamic_pressure=q, saturate=False)

    a_x = np.zeros((6, 6))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = eps
        a_x[:, j] = (f(x0 + dx, u0) - f(x0 - dx, u0)) / (2.0 * eps)
    b_x = np.zeros((6, 2))
    for j in range(2):
        du = np.zeros(2)
        du[j] = eps
        b_x[:, j] = (f(x0, u0 + du) - f(x0, u0 - du)) / (2.0 * eps)
    t = _state_to_xv_jacobian(params, eq.pitch)
    a_v = t @ a_x @ np.linalg.inv(t)
    b_v = t @ b_x
    # recover the pair stiffnesses from the end accelerations (inverse of Eq. 20/21)
    m = params.model
    p = 1.0 / m.mass
    qq = m.magnet_length ** 2 / (4.0 * m.pitch_inertia)
    mix = np.array([[p + qq, p - qq], [p - qq, p + qq]])
    k_i = np.linalg.solve(mix, a_v[[1, 4]][:, [2, 5]])
    k_z = np.linalg.solve(mix, a_v[[1, 4]][:, [0, 3]])
    return LinearModel(A=a_v, B=b_v, C=output_matrix(), x_op=xv_from_state(x0, params),
                       u_op=u0.copy(), k_fi=float(k_i[0, 0]), k_fz=float(k_z[0, 0]),
                       k_bi=float(k_i[1, 1]), k_bz=float(k_z[1, 1]), equilibrium=eq,
                       method='numerical')


def max_relative_error(a, b) -> float:
    """
    Return the largest element-wise relative difference between two matrices.

    Entries where the reference ``a`` is (near) zero are compared relative to ``max|a|``.

    Parameters
    ----------
    a, b : array_like
        Reference and compared matrix of equal shape.

    Returns
    -------
    float

    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f'shapes differ: {a.shape} vs {b.shape}')
    scale = np.max(np.abs(a))
    floor = 1e-12 * scale
    denom = np.where(np.abs(a) > floor, np.abs(a), scale)
    return float(np.max(np.abs(a - b) / denom))
