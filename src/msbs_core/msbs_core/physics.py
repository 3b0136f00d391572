"""
Nonlinear vertical dynamics of the suspended model (Eq. 5, 6, 13, 15, 16).

State ``x = [z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]`` [m, rad, m/s, rad/s, A, A],
input ``u = [u_vf, u_vb]`` [V]. Decisions (see ``docs/plant.md``):

* Exact kinematics of Eq. 13: z_e1 = z_o + (L/2) sin(theta), z_e5 = z_o - (L/2) sin(theta),
  L = L_per. The end forces act at the ends; their generalised forces follow from virtual
  work: m z_o'' = F_f + F_b - m g + F_L, J theta'' = (F_f - F_b)(L/2) cos(theta) + M
  (Eq. 5 is the small-angle form).
* Force of one electromagnet (Eq. 6): F = k_m I G, G the difference of the normalised vertical
  dipole field b(dx, dz) = 3 dz^2 / r^5 - 1 / r^3 at the magnet's front and rear pole.
  Horizontal pole offsets are exact (+-(L/2) cos(theta) about the centre of mass); the
  vertical distance of both poles from a coil is taken at the height of that pair's end, as
  in Eq. 6 where G is a function of z_e1 only. Upper coil distance d_u = gap_upper - z_end,
  lower coil d_l = gap_lower + z_end (text after Eq. 8). A pair's upper and lower coil carry
  the same current (series, Table 1): F_f = k_m I_vf (G_u + G_l). The rear pair is connected
  with reversed polarity so that positive I_vb lifts: its G is b(rear pole) - b(front pole).
* Coil electrics (Eq. 15/16): L dI/dt = u - R I, with an amplifier current clamp at +-i_max.
* Mechanical stops at the end heights: penalty spring-damper per end that never pulls.
* Aerodynamic loads: F_L = q S (CL0 + CL_alpha theta), M = q S c (Cm0 + Cm_alpha theta).

The hot path (:class:`FastModel`) is written with Python floats and the math module, which
is several times faster than numpy for a 6-state system.
"""

from functools import lru_cache
import math
from typing import NamedTuple

import numpy as np

from .params import MsbsParams

__all__ = [
    'FastModel',
    'Loads',
    'aero_loads',
    'dipole_field',
    'dipole_field_dz',
    'end_positions',
    'end_velocities',
    'fast_model',
    'loads',
    'pair_g',
    'pair_g_dz',
    'rk4_hold',
    'state_derivative',
    'state_from_xv',
    'xv_from_state',
]

#: Floor of a coil-to-pole vertical distance [m]; never reached inside the stops (safety only).
MIN_DISTANCE = 1e-3


def dipole_field(dx: float, dz: float) -> float:
    """
    Return the normalised vertical field of a vertical dipole, b = 3 dz^2/r^5 - 1/r^3 (Eq. 6).

    Parameters
    ----------
    dx, dz : float
        Horizontal and vertical offset of the field point from the dipole [m].

    Returns
    -------
    float
        b [1/m^3].

    """
    r2 = dx * dx + dz * dz
    r = math.sqrt(r2)
    r3 = r2 * r
    return 3.0 * dz * dz / (r3 * r2) - 1.0 / r3


def dipole_field_dz(dx: float, dz: float) -> float:
    """
    Return the derivative of :func:`dipole_field` with respect to dz.

    Returns
    -------
    float
        db/d(dz) = 9 dz/r^5 - 15 dz^3/r^7 [1/m^4].

    """
    r2 = dx * dx + dz * dz
    r = math.sqrt(r2)
    r5 = r2 * r2 * r
    return 9.0 * dz / r5 - 15.0 * dz ** 3 / (r5 * r2)


def pair_g(params: MsbsParams, pair: str, z_end: float, theta: float = 0.0) -> float:
    """
    Return the geometric factor G of a coil pair, F_pair = k_m I G (Eq. 6, 9, 10).

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    pair : {'front', 'rear'}
        ``'front'`` (electromagnets 1+3) or ``'rear'`` (5+7).
    z_end : float
        Height of that pair's end (z_e1 for front, z_e5 for rear) [m].
    theta : float
        Pitch [rad] (enters the horizontal pole offsets through cos(theta)).

    Returns
    -------
    float
        G_upper + G_lower [1/m^3], oriented so that positive pair current lifts.

    """
    c = params.coils
    h = 0.5 * params.model.magnet_length * math.cos(theta)
    if pair == 'front':
        x_coil, sign = c.x_front, 1.0
    elif pair == 'rear':
        x_coil, sign = c.x_rear, -1.0
    else:
        raise ValueError(f"pair must be 'front' or 'rear', got {pair!r}")
    dxa = h - x_coil
    dxb = -h - x_coil
    du = max(c.gap_upper - z_end, MIN_DISTANCE)
    dl = max(c.gap_lower + z_end, MIN_DISTANCE)
    g = (dipole_field(dxa, du) - dipole_field(dxb, du)
         + dipole_field(dxa, dl) - dipole_field(dxb, dl))
    return sign * g


def pair_g_dz(params: MsbsParams, pair: str, z_end: float, theta: float = 0.0) -> float:
    """
    Return dG/dz_end of a coil pair [1/m^4] (positive = destabilising).

    Parameters are those of :func:`pair_g`.
    """
    c = params.coils
    h = 0.5 * params.model.magnet_length * math.cos(theta)
    x_coil, sign = (c.x_front, 1.0) if pair == 'front' else (c.x_rear, -1.0)
    dxa = h - x_coil
    dxb = -h - x_coil
    du = c.gap_upper - z_end
    dl = c.gap_lower + z_end
    # d(du)/dz = -1, d(dl)/dz = +1
    g = (-(dipole_field_dz(dxa, du) - dipole_field_dz(dxb, du))
         + dipole_field_dz(dxa, dl) - dipole_field_dz(dxb, dl))
    return sign * g


class Loads(NamedTuple):
    """
    Forces and moments on the model at one state.

    Attributes
    ----------
    force_front, force_rear : float
        Electromagnetic force of the front (1+3) and rear (5+7) pair [N], up positive.
    contact_front, contact_rear : float
        Stop force at the front / rear end [N], up positive.
    in_contact_front, in_contact_rear : bool
        The end is inside a stop (penetration > 0).
    aero_lift : float
        F_L [N], up positive.
    aero_moment : float
        Aerodynamic pitching moment about the centre of mass [N m], nose up positive.

    """

    force_front: float
    force_rear: float
    contact_front: float
    contact_rear: float
    in_contact_front: bool
    in_contact_rear: bool
    aero_lift: float
    aero_moment: float


class FastModel:
    """
    Float-only vector field and RK4 integrator of the nonlinear plant.

    Build one with :func:`fast_model` (cached per parameter set).

    Parameters
    ----------
    params : MsbsParams
        Parameter set.

    """

    def __init__(self, params: MsbsParams):
        """Copy the parameters into plain floats."""
        m, c, s, a = params.model, params.coils, params.stops, params.aero
        self.params = params
        self.mass = m.mass
        self.inertia = m.pitch_inertia
        self.half = 0.5 * m.magnet_length
        self.k_m = c.k_m
        self.gap_u = c.gap_upper
        self.gap_l = c.gap_lower
        self.x_f = c.x_front
        self.x_r = c.x_rear
        self.r_f = c.resistance_front
        self.r_b = c.resistance_rear
        self.l_f = c.inductance_front
        self.l_b = c.inductance_rear
        self.v_max = c.v_max
        self.i_max = c.i_max
        self.z_min = s.z_min
        self.z_max = s.z_max
        self.k_c = s.stiffness
        self.c_c = s.damping
        self.depth = s.damping_depth
        self.area = a.reference_area
        self.chord = a.reference_length
        self.cl0 = a.cl0
        self.cla = a.cl_alpha
        self.cm0 = a.cm0
        self.cma = a.cm_alpha
        self.g = params.gravity

    def end_loads(self, z, th, zd, thd, i_f, i_b, q):
        """
        Return all loads at a state as a :class:`Loads` (floats in, floats out).

        Parameters
        ----------
        z, th, zd, thd, i_f, i_b : float
            State components [m, rad, m/s, rad/s, A, A].
        q : float
            Dynamic pressure [Pa].

        """
        sn = math.sin(th)
        cs = math.cos(th)
        h = self.half
        hc = h * cs
        ze1 = z + h * sn
        ze5 = z - h * sn
        zd1 = zd + hc * thd
        zd5 = zd - hc * thd
        f_f = self.k_m * i_f * self._g(hc, ze1, self.x_f)
        f_b = -self.k_m * i_b * self._g(hc, ze5, self.x_r)
        c_f, in_f = self._contact(ze1, zd1)
        c_b, in_b = self._contact(ze5, zd5)
        qs = q * self.area
        lift = qs * (self.cl0 + self.cla * th)
        moment = qs * self.chord * (self.cm0 + self.cma * th)
        return Loads(f_f, f_b, c_f, c_b, in_f, in_b, lift, moment)

    def _g(self, hc, z_end, x_coil):
        """Return b(front pole) - b(rear pole) summed over both coils of a pair (Eq. 6)."""
        dxa = hc - x_coil
        dxb = -hc - x_coil
        dxa2 = dxa * dxa
        dxb2 = dxb * dxb
        g = 0.0
        for d in (self.gap_u - z_end, self.gap_l + z_end):
            if d < MIN_DISTANCE:
                d = MIN_DISTANCE
            d2 = d * d
            ra2 = dxa2 + d2
            ra3 = ra2 * math.sqrt(ra2)
            rb2 = dxb2 + d2
            rb3 = rb2 * math.sqrt(rb2)
            g += (3.0 * d2 / ra2 - 1.0) / ra3 - (3.0 * d2 / rb2 - 1.0) / rb3
        return g

    def _contact(self, z_end, zd_end):
        """Return (stop force [N] up positive, in contact) of one end (penalty, never pulls)."""
        pen = self.z_min - z_end
        if pen > 0.0:
            c = self.c_c if pen >= self.depth else self.c_c * pen / self.depth
            f = self.k_c * pen - c * zd_end
            return (f if f > 0.0 else 0.0), True
        pen = z_end - self.z_max
        if pen > 0.0:
            c = self.c_c if pen >= self.depth else self.c_c * pen / self.depth
            f = self.k_c * pen + c * zd_end
            return (-f if f > 0.0 else 0.0), True
        return 0.0, False

    def deriv(self, z, th, zd, thd, i_f, i_b, u_f, u_b, q):
        """
        Return the state derivative as a 6-tuple of floats (Eq. 5, 6, 13, 15, 16).

        ``u_f``, ``u_b`` are the applied (already saturated) voltages [V], ``q`` the
        dynamic pressure [Pa].
        """
        sn = math.sin(th)
        cs = math.cos(th)
        h = self.half
        hc = h * cs
        ze1 = z + h * sn
        ze5 = z - h * sn
        # Eq. 6 at both coils of each pair; the rear pair's polarity is reversed so that a
        # positive I_vb lifts
        f_f = self.k_m * i_f * self._g(hc, ze1, self.x_f)
        f_b = -self.k_m * i_b * self._g(hc, ze5, self.x_r)
        # mechanical stops (inlined for speed; same law as _contact)
        if ze1 < self.z_min or ze1 > self.z_max or ze5 < self.z_min or ze5 > self.z_max:
            f_f += self._contact(ze1, zd + hc * thd)[0]
            f_b += self._contact(ze5, zd - hc * thd)[0]
        qs = q * self.area
        zdd = (f_f + f_b + qs * (self.cl0 + self.cla * th)) / self.mass - self.g
        thdd = ((f_f - f_b) * hc + qs * self.chord * (self.cm0 + self.cma * th)) / self.inertia
        di_f = (u_f - self.r_f * i_f) / self.l_f
        di_b = (u_b - self.r_b * i_b) / self.l_b
        # amplifier current clamp: the current cannot be driven beyond +-i_max
        if (i_f >= self.i_max and di_f > 0.0) or (i_f <= -self.i_max and di_f < 0.0):
            di_f = 0.0
        if (i_b >= self.i_max and di_b > 0.0) or (i_b <= -self.i_max and di_b < 0.0):
            di_b = 0.0
        return zd, thd, zdd, thdd, di_f, di_b

    def integrate(self, x, u_f, u_b, q, duration, substeps):
        """
        Integrate with fixed-step RK4 over ``duration`` with the input held (ZOH).

        Parameters
        ----------
        x : sequence of 6 floats
            Initial state.
        u_f, u_b : float
            Applied voltages [V], held.
        q : float
            Dynamic pressure [Pa], held.
        duration : float
            Integration time [s].
        substeps : int
            Number of RK4 steps.

        Returns
        -------
        tuple of 6 floats
            Final state.

        """
        return tuple(rk4_hold(
            self.deriv, x, u_f, u_b, q, duration / substeps, substeps, currents=(4, 5),
            current_bounds=(-self.i_max, self.i_max, -self.i_max, self.i_max)))


def rk4_hold(f, x, u_f, u_b, q, dt, substeps, *, currents, current_bounds):
    """
    Integrate a 6-state vector field with fixed-step RK4, inputs held (zero-order hold).

    Parameters
    ----------
    f : callable
        ``f(x0, ..., x5, u_f, u_b, q) -> 6 floats``, the vector field.
    x : sequence of 6 floats
        Initial state.
    u_f, u_b : float
        Applied voltages [V].
    q : float
        Dynamic pressure [Pa].
    dt : float
        RK4 step [s].
    substeps : int
        Number of RK4 steps taken.
    currents : tuple of 2 int
        Indices of the front and rear coil-pair currents in ``x``.
    current_bounds : tuple of 4 floats
        (lo_f, hi_f, lo_b, hi_b): the currents are clipped to these after every step (the
        amplifier's current limit, in the coordinates of ``x``: absolute or deviations).

    Returns
    -------
    list of 6 floats

    """
    x0, x1, x2, x3, x4, x5 = (float(v) for v in x)
    lo_f, hi_f, lo_b, hi_b = current_bounds
    i_front, i_rear = currents
    hdt = 0.5 * dt
    sdt = dt / 6.0
    for _ in range(substeps):
        k1 = f(x0, x1, x2, x3, x4, x5, u_f, u_b, q)
        k2 = f(x0 + hdt * k1[0], x1 + hdt * k1[1], x2 + hdt * k1[2], x3 + hdt * k1[3],
               x4 + hdt * k1[4], x5 + hdt * k1[5], u_f, u_b, q)
        k3 = f(x0 + hdt * k2[0], x1 + hdt * k2[1], x2 + hdt * k2[2], x3 + hdt * k2[3],
               x4 + hdt * k2[4], x5 + hdt * k2[5], u_f, u_b, q)
        k4 = f(x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3],
               x4 + dt * k3[4], x5 + dt * k3[5], u_f, u_b, q)
        x0 += sdt * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        x1 += sdt * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        x2 += sdt * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        x3 += sdt * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        x4 += sdt * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        x5 += sdt * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
        state = [x0, x1, x2, x3, x4, x5]
        state[i_front] = min(max(state[i_front], lo_f), hi_f)
        state[i_rear] = min(max(state[i_rear], lo_b), hi_b)
        x0, x1, x2, x3, x4, x5 = state
    return [x0, x1, x2, x3, x4, x5]


@lru_cache(maxsize=32)
def fast_model(params: MsbsParams) -> FastModel:
    """Return the (cached) :class:`FastModel` of a parameter set."""
    return FastModel(params)


def _dynamic_pressure(params: MsbsParams, dynamic_pressure):
    if dynamic_pressure is None:
        return params.aero.dynamic_pressure
    q = float(dynamic_pressure)
    if not math.isfinite(q) or q < 0.0:
        raise ValueError(f'dynamic_pressure must be finite and >= 0, got {dynamic_pressure!r}')
    return q


def _as_state(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (6,):
        raise ValueError(f'state must have shape (6,), got {x.shape}')
    return x


def state_derivative(x, u, params: MsbsParams, *, dynamic_pressure=None,
                     saturate: bool = True) -> np.ndarray:
    """
    Return the nonlinear vector field dx/dt (Eq. 5, 6, 13, 15, 16).

    Usable by ``scipy.integrate.solve_ivp`` (``lambda t, x: state_derivative(x, u, p)``) and
    by python-control's ``nlsys``.

    Parameters
    ----------
    x : array_like, shape (6,)
        ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]`` [m, rad, m/s, rad/s, A, A].
    u : array_like, shape (2,)
        Coil-pair voltages ``[u_vf, u_vb]`` [V].
    params : MsbsParams
        Parameter set.
    dynamic_pressure : float, optional
        Aerodynamic dynamic pressure q [Pa]; default ``params.aero.dynamic_pressure``.
    saturate : bool
        Clip u to +-v_max first (as the plant's amplifier does).

    Returns
    -------
    numpy.ndarray, shape (6,)

    """
    x = _as_state(x)
    u = np.asarray(u, dtype=float)
    if u.shape != (2,):
        raise ValueError(f'u must have shape (2,), got {u.shape}')
    fm = fast_model(params)
    q = _dynamic_pressure(params, dynamic_pressure)
    u_f, u_b = float(u[0]), float(u[1])
    if saturate:
        u_f = min(max(u_f, -fm.v_max), fm.v_max)
        u_b = min(max(u_b, -fm.v_max), fm.v_max)
    return np.array(fm.deriv(*(float(v) for v in x), u_f, u_b, q))


def loads(x, params: MsbsParams, *, dynamic_pressure=None) -> Loads:
    """
    Return the electromagnetic, contact and aerodynamic loads at a state.

    Parameters
    ----------
    x : array_like, shape (6,)
        Plant state ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]``.
    params : MsbsParams
        Parameter set.
    dynamic_pressure : float, optional
        [Pa]; default ``params.aero.dynamic_pressure``.

    Returns
    -------
    Loads

    """
    x = _as_state(x)
    q = _dynamic_pressure(params, dynamic_pressure)
    return fast_model(params).end_loads(*(float(v) for v in x), q)


def aero_loads(theta: float, dynamic_pressure: float, params: MsbsParams):
    """
    Return (lift F_L [N], pitching moment M [N m]) at pitch ``theta`` [rad] (alpha = theta).

    F_L = q S (CL0 + CL_alpha alpha) (Eq. 3), M = q S c (Cm0 + Cm_alpha alpha).
    """
    a = params.aero
    qs = float(dynamic_pressure) * a.reference_area
    return (qs * (a.cl0 + a.cl_alpha * theta),
            qs * a.reference_length * (a.cm0 + a.cm_alpha * theta))


def end_positions(x, params: MsbsParams) -> np.ndarray:
    """
    Return the end heights ``[z_e1, z_e5]`` [m] of a state (exact Eq. 13).

    Parameters
    ----------
    x : array_like, shape (6,) or (n, 6)
        Plant state ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]``.
    params : MsbsParams
        Parameter set.

    Returns
    -------
    numpy.ndarray, shape (2,) or (n, 2)

    """
    x = np.asarray(x, dtype=float)
    h = 0.5 * params.model.magnet_length
    s = h * np.sin(x[..., 1])
    return np.stack([x[..., 0] + s, x[..., 0] - s], axis=-1)


def end_velocities(x, params: MsbsParams) -> np.ndarray:
    """Return the end vertical velocities ``[dz_e1/dt, dz_e5/dt]`` [m/s] (Eq. 13, 18)."""
    x = np.asarray(x, dtype=float)
    h = 0.5 * params.model.magnet_length
    v = h * np.cos(x[..., 1]) * x[..., 3]
    return np.stack([x[..., 2] + v, x[..., 2] - v], axis=-1)


def xv_from_state(x, params: MsbsParams) -> np.ndarray:
    """
    Map the plant state to the controller state X_v of Eq. 17.

    Parameters
    ----------
    x : array_like, shape (6,) or (n, 6)
        ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]``.
    params : MsbsParams
        Parameter set.

    Returns
    -------
    numpy.ndarray, shape (6,) or (n, 6)
        ``[z_e1, dz_e1/dt, I_vf, z_e5, dz_e5/dt, I_vb]`` (exact Eq. 13).

    """
    x = np.asarray(x, dtype=float)
    if x.shape[-1] != 6:
        raise ValueError(f'state must have 6 components, got shape {x.shape}')
    ze = end_positions(x, params)
    zd = end_velocities(x, params)
    return np.stack([ze[..., 0], zd[..., 0], x[..., 4], ze[..., 1], zd[..., 1], x[..., 5]],
                    axis=-1)


def state_from_xv(xv, params: MsbsParams) -> np.ndarray:
    """
    Invert :func:`xv_from_state` (exact Eq. 13: theta = asin((z_e1 - z_e5) / L_per)).

    Parameters
    ----------
    xv : array_like, shape (6,) or (n, 6)
        Controller state X_v of Eq. 17.
    params : MsbsParams
        Parameter set.

    Returns
    -------
    numpy.ndarray, shape (6,) or (n, 6)

    """
    xv = np.asarray(xv, dtype=float)
    if xv.shape[-1] != 6:
        raise ValueError(f'X_v must have 6 components, got shape {xv.shape}')
    length = params.model.magnet_length
    z = 0.5 * (xv[..., 0] + xv[..., 3])
    th = np.arcsin(np.clip((xv[..., 0] - xv[..., 3]) / length, -1.0, 1.0))
    zd = 0.5 * (xv[..., 1] + xv[..., 4])
    thd = (xv[..., 1] - xv[..., 4]) / (length * np.cos(th))
    return np.stack([z, th, zd, thd, xv[..., 2], xv[..., 5]], axis=-1)
