"""
State-feedback decoupling (Eq. 23-29) and its nominal per-channel controllers.

On the linear model dX = A X + B u, y = C X (Eq. 22, deviations from the operating point):

* relative degree d_i of output i (Eq. 23): the smallest j >= 0 with c_i A^j B != 0, and
  n - 1 if there is none;
* decoupling matrix E_v, row i = c_i A^{d_i} B (Eq. 24), required nonsingular (Eq. 25);
* L_v, row i = c_i A^{d_i + 1} (Eq. 26);
* u = -K_bar X + F_bar v with K_bar = E_v^-1 L_v and F_bar = E_v^-1 (Eq. 27), which makes
  y_i^(d_i + 1) = v_i: for this plant d = (2, 2) and the channels are 1/s^3 (Eq. 28).

A filtered PID cannot stabilise 1/s^3 (its closed-loop polynomial
s^5 + N s^4 + 0 s^3 + ... has a zero s^3 coefficient), so the nominal controller of Eq. 29
feeds back the integral of e, e, de/dt and d2e/dt2 (e = y - r, the derivatives taken from
the estimated state through the model: e^(j) = c_i A^j X for j <= d_i):
v_i = -(ki int(e) + kp e + kd de/dt + kdd d2e/dt2). See ``docs/control.md``.
"""

from typing import NamedTuple, Tuple

import numpy as np

from ..jit import kernel, record_type
from .gains import DecouplingGains

__all__ = [
    'DecouplingArrays',
    'DecouplingLaw',
    'DecouplingRecord',
    'FeedbackDecouplingController',
    'FeedbackDecouplingOutput',
    'SingularDecouplingError',
    'decoupling_absorb',
    'decoupling_absorb_transient',
    'decoupling_law',
    'decoupling_output',
    'decoupling_record',
    'decoupling_start',
    'decoupling_step',
    'relative_degrees',
]

#: Relative tolerance under which c_i A^j B counts as zero (Eq. 23).
_ZERO_RTOL = 1e-10
#: Condition number above which E_v counts as singular (Eq. 25).
_MAX_CONDITION = 1e12


class SingularDecouplingError(ValueError):
    """The decoupling matrix E_v is singular: Eq. 25 is violated, no decoupling exists."""


def _as_matrices(a, b, c):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c = np.asarray(c, dtype=float)
    n = a.shape[0]
    if a.shape != (n, n) or b.ndim != 2 or b.shape[0] != n or c.ndim != 2 or c.shape[1] != n:
        raise ValueError(f'inconsistent shapes A {a.shape}, B {b.shape}, C {c.shape}')
    return a, b, c


def relative_degrees(a, b, c) -> Tuple[int, ...]:
    """
    Return the relative degree d_i of every output (Eq. 23).

    d_i is the smallest j in 0 .. n-1 with c_i A^j B != 0 (relative to the scale
    |c_i| |A|^j |B|); n - 1 when there is none (the paper's convention).

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix A_v.
    b : array_like, shape (n, m)
        Input matrix B_v.
    c : array_like, shape (p, n)
        Output matrix C_v.

    Returns
    -------
    tuple of int, length p

    """
    a, b, c = _as_matrices(a, b, c)
    n = a.shape[0]
    norm_a = max(np.linalg.norm(a, 2), 1e-300)
    norm_b = np.linalg.norm(b, 2)
    degrees = []
    for ci in c:
        row = ci.copy()
        scale = np.linalg.norm(ci) * norm_b
        degree = n - 1
        for j in range(n):
            if np.linalg.norm(row @ b) > _ZERO_RTOL * scale:
                degree = j
                break
            row = row @ a
            scale *= norm_a
        degrees.append(degree)
    return tuple(degrees)


class DecouplingLaw(NamedTuple):
    """Matrices of the decoupling law (Eq. 24-27)."""

    #: Relative degrees d_i (Eq. 23).
    relative_degrees: Tuple[int, ...]
    #: Decoupling matrix E_v (Eq. 24), shape (p, m).
    E: np.ndarray
    #: L_v (Eq. 26), shape (p, n).
    L: np.ndarray
    #: State feedback K_bar = E_v^-1 L_v (Eq. 27), shape (m, n).
    K_bar: np.ndarray
    #: Input transformation F_bar = E_v^-1 (Eq. 27), shape (m, p).
    F_bar: np.ndarray
    #: Output-derivative maps: T[i][j] = c_i A^j for j = 0 .. d_i, shape (d_i + 1, n) each.
    derivative_maps: Tuple[np.ndarray, ...]


def decoupling_law(a, b, c) -> DecouplingLaw:
    """
    Compute E_v, L_v, K_bar and F_bar of Eq. 24-27 from a linear model.

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix A_v.
    b : array_like, shape (n, m)
        Input matrix B_v.
    c : array_like, shape (p, n), p == m
        Output matrix C_v.

    Returns
    -------
    DecouplingLaw

    Raises
    ------
    SingularDecouplingError
        When E_v is singular (Eq. 25: det E_v = 0, here: condition number > 1e12).

    """
    a, b, c = _as_matrices(a, b, c)
    if c.shape[0] != b.shape[1]:
        raise ValueError('decoupling needs as many inputs as outputs')
    degrees = relative_degrees(a, b, c)
    maps = []
    e_rows = []
    l_rows = []
    for ci, d in zip(c, degrees):
        powers = [ci]
        for _ in range(d + 1):
            powers.append(powers[-1] @ a)
        maps.append(np.array(powers[:d + 1]))
        e_rows.append(powers[d] @ b)                                   # Eq. 24
        l_rows.append(powers[d + 1])                                   # Eq. 26
    e = np.array(e_rows)
    el = np.array(l_rows)
    condition = np.linalg.cond(e)
    if not np.isfinite(condition) or condition > _MAX_CONDITION:
        raise SingularDecouplingError(
            f'decoupling matrix E_v is singular (Eq. 25: det E_v = {np.linalg.det(e):.3g}, '
            f'condition number {condition:.3g}); relative degrees {degrees}')
    f_bar = np.linalg.inv(e)                                           # Eq. 27
    return DecouplingLaw(relative_degrees=degrees, E=e, L=el, K_bar=f_bar @ el, F_bar=f_bar,
                         derivative_maps=tuple(maps))


class FeedbackDecouplingOutput(NamedTuple):
    """Output of one :meth:`FeedbackDecouplingController.update` (:func:`decoupling_step`)."""

    #: Voltage u_op + du clipped at +-v_max [V], shape (m,).
    voltage: np.ndarray
    #: The voltage was clipped, bool (m,).
    saturated: np.ndarray
    #: Errors e_i = y_i - r_i [m], shape (p,).
    errors: np.ndarray


class DecouplingArrays(NamedTuple):
    """The decoupling law's arrays, as the kernels take them."""

    #: Output-derivative maps c_i A^j, j = 0, 1, 2 (relative degree 2), (p, 3, n).
    maps: np.ndarray
    #: K_bar of Eq. 27, (m, n).
    k_bar: np.ndarray
    #: F_bar of Eq. 27, (m, p).
    f_bar: np.ndarray
    #: E_v of Eq. 24 (F_bar^-1), (p, m).
    e: np.ndarray
    #: Nominal gains [ki, kp, kd, kdd] of Eq. 29, (4,).
    gains: np.ndarray
    #: Integral of e per channel [m s], (p,); updated.
    integral: np.ndarray


#: The record of :class:`DecouplingArrays` (:func:`msbs_core.jit.record_type`) that the
#: controller's handle holds (:func:`decoupling_record`).
DecouplingRecord = record_type(DecouplingArrays, 'DecouplingRecord')


@kernel
def decoupling_record(law):
    """Return the :data:`DecouplingRecord` of ``law`` (the same arrays)."""
    return DecouplingRecord(*law)


@kernel
def decoupling_output(law, integral, x, r, du, v, error):
    """
    Evaluate Eq. 27 with the nominal K_vn of Eq. 29, without changing any state.

    Parameters
    ----------
    law : DecouplingArrays
        The law (its own ``integral`` is not read).
    integral : ndarray, shape (p,)
        Integral of e per channel [m s].
    x : ndarray, shape (n,)
        State deviation X_v - x_op.
    r : ndarray, shape (p,)
        Output references (deviations) [m].
    du, v, error : ndarray
        Written: voltage deviation (m,), new input v (p,) [m/s^3], e = y - r (p,) [m].

    """
    maps = law.maps
    k_bar = law.k_bar
    f_bar = law.f_bar
    k = law.gains
    p = maps.shape[0]
    n = x.shape[0]
    for i in range(p):
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        for c in range(n):
            d0 += maps[i, 0, c] * x[c]
            d1 += maps[i, 1, c] * x[c]
            d2 += maps[i, 2, c] * x[c]
        error[i] = d0 - r[i]
        v[i] = -(k[0] * integral[i] + k[1] * error[i] + k[2] * d1 + k[3] * d2)   # Eq. 29
    for j in range(du.shape[0]):
        acc = 0.0
        for c in range(n):
            acc -= k_bar[j, c] * x[c]
        for i in range(p):
            acc += f_bar[j, i] * v[i]
        du[j] = acc                                                   # Eq. 27


@kernel(inline=True)
def decoupling_step(law, cfg, x, r, out):
    """
    Advance the decoupling controller one period in place, with conditional integration.

    Writes ``out.voltage`` = u_op + du clipped at +-v_max, ``out.saturated`` (which of its
    components were clipped) and ``out.errors`` (e = y - r); the integrators of e advance
    by dt e, frozen while any component is clipped (docs/control.md, "Integration rule").

    Parameters
    ----------
    law : DecouplingArrays
        The law; ``law.integral`` updated.
    cfg : record with ``dt`` [s], ``u_op`` (m,) [V] and ``v_max`` [V]
        E.g. the controller's :class:`~msbs_core.control.controller.ControllerConfig`.
    x : ndarray, shape (n,)
        State deviation X_v - x_op.
    r : ndarray, shape (p,)
        Output references (deviations) [m].
    out : record with arrays ``voltage``, ``saturated``, ``errors``
        Written.

    """
    u_op = cfg.u_op
    v_max = cfg.v_max
    voltage = out.voltage
    saturated = out.saturated
    error = out.errors
    integral = law.integral
    m = u_op.shape[0]
    du = np.empty(m)
    v = np.empty(law.maps.shape[0])
    decoupling_output(law, integral, x, r, du, v, error)
    clipped = False
    for j in range(m):
        u = u_op[j] + du[j]
        saturated[j] = abs(u) > v_max
        clipped = clipped or saturated[j]
        voltage[j] = min(max(u, -v_max), v_max)
    if not clipped:
        for i in range(integral.shape[0]):
            integral[i] = integral[i] + cfg.dt * error[i]


@kernel
def decoupling_start(law, steady_state, r):
    """
    Set the integrators so that the law holds ``steady_state`` at rest, in place.

    At a steady state the new input v of Eq. 27 is zero, so I = v_0 / ki with v_0 the law's
    v at ``steady_state`` with I = 0 (:meth:`FeedbackDecouplingController.start`); with
    ki = 0 the integrators are zero.
    """
    integral = law.integral
    p = integral.shape[0]
    ki = law.gains[0]
    if ki <= 0.0:
        integral[:] = 0.0
        return
    du = np.empty(law.f_bar.shape[0])
    v = np.empty(p)
    error = np.empty(p)
    decoupling_output(law, np.zeros(p), steady_state, r, du, v, error)
    for i in range(p):
        integral[i] = v[i] / ki


@kernel
def decoupling_absorb_transient(law, x, r):
    """
    Lower the integrators by what they gather while the start transient from ``x`` decays.

    Without the integral each decoupled channel is e^(3) + kdd e^(2) + kd e^(1) + kp e = 0,
    whose error integrates to (kd e_0 + kdd e^(1)_0 + e^(2)_0) / kp
    (:meth:`FeedbackDecouplingController.absorb_transient`).
    """
    integral = law.integral
    k = law.gains
    for i in range(integral.shape[0]):
        d = law.maps[i] @ x                         # [y_i, dy_i/dt, d2y_i/dt2]
        e0 = d[0] - r[i]
        integral[i] = integral[i] - (k[2] * e0 + k[3] * d[1] + d[2]) / k[1]


@kernel
def decoupling_absorb(law, voltage_deviation):
    """Change the integrators so that the output moves by ``voltage_deviation`` [V]."""
    ki = law.gains[0]
    if ki <= 0.0:
        return
    dv = law.e @ voltage_deviation
    integral = law.integral
    for i in range(integral.shape[0]):
        integral[i] = integral[i] - dv[i] / ki


class FeedbackDecouplingController:
    """
    Decoupling law (Eq. 27) with the nominal controllers K_vn of Eq. 29.

    Parameters
    ----------
    a, b, c : array_like
        The controller's linear model (deviation coordinates, Eq. 22).
    gains : DecouplingGains
        Nominal controller gains (same for every channel).
    dt : float
        Control period [s] (integrator step).

    Raises
    ------
    SingularDecouplingError
        When E_v is singular (Eq. 25).
    ValueError
        When a relative degree is not 2 (the gain set is the one of 1/s^3 channels).

    """

    def __init__(self, a, b, c, *, gains: DecouplingGains, dt: float):
        """Compute the decoupling law and reset the integrators."""
        self.law = decoupling_law(a, b, c)
        if any(d != 2 for d in self.law.relative_degrees):
            raise ValueError(f'nominal gains are for 1/s^3 channels (relative degree 2), '
                             f'the model has relative degrees {self.law.relative_degrees}')
        self.dt = float(dt)
        self._maps = np.ascontiguousarray(np.stack(self.law.derivative_maps))
        self._k_bar = np.ascontiguousarray(self.law.K_bar)
        self._f_bar = np.ascontiguousarray(self.law.F_bar)
        self._e = np.ascontiguousarray(self.law.E)
        self._k = np.zeros(4)
        self.set_gains(gains)
        self._integral = np.zeros(len(self.law.relative_degrees))

    @property
    def arrays(self) -> DecouplingArrays:
        """Return the arrays of the kernels (the integral and gains updated in place)."""
        return DecouplingArrays(self._maps, self._k_bar, self._f_bar, self._e, self._k,
                                self._integral)

    def set_gains(self, gains: DecouplingGains):
        """Replace the nominal gains (the integral of e is kept)."""
        self.gains = gains
        self._k[:] = (gains.ki, gains.kp, gains.kd, gains.kdd)

    def reset(self):
        """Zero the integrators."""
        self._integral[:] = 0.0

    def initialise_integral(self, integral):
        """Set the integral of e per channel [m s] (e.g. kept across a re-linearisation)."""
        self._integral[:] = np.asarray(integral, dtype=float).reshape(self._integral.shape)

    @property
    def integral(self) -> np.ndarray:
        """Return the integral of e per channel [m s]."""
        return self._integral.copy()

    def _evaluate(self, x, r, integral=None):
        """Return (du, v, error) of :func:`decoupling_output` (``integral``: default the own)."""
        p = self._maps.shape[0]
        du = np.empty(self._f_bar.shape[0])
        v = np.empty(p)
        error = np.empty(p)
        integral = self._integral if integral is None else integral
        decoupling_output(self.arrays, integral, np.asarray(x, dtype=float).reshape(-1),
                          np.asarray(r, dtype=float).reshape(p), du, v, error)
        return du, v, error

    def initialise(self, *, voltage_deviation, x, r):
        """
        Set the integrators so that the law outputs ``voltage_deviation`` now (bumpless).

        Solves E_v (du + K_bar x) = v for v, then v = -(ki I + ...) for the integral I: with
        v_0 the law's v at I = 0 (:func:`decoupling_output`), I = (v_0 - v) / ki. With ki = 0
        the integrators stay at zero.
        """
        du = np.asarray(voltage_deviation, dtype=float)
        x = np.asarray(x, dtype=float)
        v_needed = self.law.E @ (du + self.law.K_bar @ x)
        k = self.gains
        if k.ki <= 0.0:
            self._integral[:] = 0.0
            return
        v_zero = self._evaluate(x, r, integral=np.zeros_like(self._integral))[1]
        self._integral[:] = (v_zero - v_needed) / k.ki

    def update(self, x, r, *, u_op, v_max: float) -> FeedbackDecouplingOutput:
        """
        Advance one control period (:func:`decoupling_step`, conditional integration).

        Parameters
        ----------
        x : array_like, shape (n,)
            Estimated state deviation X_v - x_op.
        r : array_like, shape (p,)
            Output references as deviations from the operating point [m].
        u_op : array_like, shape (m,)
            Operating-point voltages [V].
        v_max : float
            Amplifier voltage limit [V].

        Returns
        -------
        FeedbackDecouplingOutput

        """
        u_op = np.asarray(u_op, dtype=float).reshape(self._f_bar.shape[0])
        out = FeedbackDecouplingOutput(np.empty(u_op.shape[0]),
                                       np.empty(u_op.shape[0], dtype=bool),
                                       np.empty(self._maps.shape[0]))
        cfg = _StepConfig(self.dt, u_op, float(v_max))
        decoupling_step(self.arrays, cfg, np.asarray(x, dtype=float).reshape(-1),
                        np.asarray(r, dtype=float).reshape(self._maps.shape[0]), out)
        return out


class _StepConfig(NamedTuple):
    """What :func:`decoupling_step` reads of a configuration."""

    dt: float
    u_op: np.ndarray
    v_max: float
