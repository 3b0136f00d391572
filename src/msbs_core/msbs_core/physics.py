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

The hot path is a set of module-level kernels (:mod:`msbs_core.jit`: compiled with numba, or
plain Python with ``MSBS_JIT=0``) on floats and the plant's configuration record ``cfg`` (a
:class:`PlantConfig`, built by :func:`plant_config`): :func:`dipole_field`, :func:`pair_field`,
:func:`end_kinematics`, :func:`pair_forces`, :func:`stop_force`, :func:`aero_force`,
:func:`nonlinear_loads`, :func:`nonlinear_deriv`, :func:`plant_input` (saturation and
rejection of a command), :func:`rk4` (the one fixed-step RK4, on any vector-field kernel) and
:func:`nonlinear_integrate` (one RK4 control period of :func:`nonlinear_deriv` in one compiled
call). :class:`FastModel` and the functions of this module
delegate to them, so each formula has one implementation.
"""

from functools import lru_cache
import math
from typing import NamedTuple

import numpy as np

from .jit import kernel
from .params import MsbsParams

__all__ = [
    'FastModel',
    'Loads',
    'PlantConfig',
    'VOLTAGE_LIMIT_TOLERANCE',
    'aero_force',
    'aero_loads',
    'dipole_field',
    'dipole_field_dz',
    'end_positions',
    'end_kinematics',
    'end_velocities',
    'fast_model',
    'loads',
    'nonlinear_deriv',
    'nonlinear_integrate',
    'nonlinear_loads',
    'pair_field',
    'pair_forces',
    'pair_g',
    'pair_g_dz',
    'plant_config',
    'pitch_from_ends',
    'pitch_from_ends_array',
    'plant_input',
    'rk4',
    'state_derivative',
    'state_from_xv',
    'stop_force',
    'xv_from_state',
]

#: Floor of a coil-to-pole vertical distance [m]; never reached inside the stops (safety only).
MIN_DISTANCE = 1e-3

#: Relative tolerance of "the command reached the amplifier limit" [-]: :func:`plant_input`
#: flags a command with |u| >= (1 - VOLTAGE_LIMIT_TOLERANCE) v_max as saturated. A controller
#: that clips its own output sends exactly +-v_max (or a value a float round trip away from it);
#: the amplifier then delivers its limit, which is what the flag reports (1e-6 of 20 V is 20 uV,
#: far below any voltage a control law resolves).
VOLTAGE_LIMIT_TOLERANCE = 1e-6


class PlantConfig(NamedTuple):
    """
    Configuration of the nonlinear plant as the kernels read it (SI units).

    Built from an :class:`~msbs_core.params.MsbsParams` by :func:`plant_config`; immutable,
    passed to every kernel of this module as ``cfg``.
    """

    #: m, model mass [kg]
    mass: float
    #: J, pitch moment of inertia [kg m^2]
    inertia: float
    #: L_per / 2, half the magnet length [m]
    half_length: float
    #: k_m, force constant of Eq. 6 [N m^3/A]
    k_m: float
    #: Gap of the upper coils above z = 0 [m]
    gap_upper: float
    #: Gap of the lower coils below z = 0 [m]
    gap_lower: float
    #: Horizontal position of the front coil pair [m]
    x_front: float
    #: Horizontal position of the rear coil pair [m]
    x_rear: float
    #: Resistance of the front pair [ohm] (Eq. 15)
    r_front: float
    #: Resistance of the rear pair [ohm] (Eq. 16)
    r_rear: float
    #: Inductance of the front pair [H] (Eq. 15)
    l_front: float
    #: Inductance of the rear pair [H] (Eq. 16)
    l_rear: float
    #: Amplifier voltage limit [V]
    v_max: float
    #: Amplifier current clamp [A]
    i_max: float
    #: Lower stop height [m]
    z_min: float
    #: Upper stop height [m]
    z_max: float
    #: Stop stiffness [N/m]
    stop_stiffness: float
    #: Stop damping [N s/m]
    stop_damping: float
    #: Penetration over which the stop damping ramps in [m]
    damping_depth: float
    #: Aerodynamic reference area S [m^2]
    area: float
    #: Aerodynamic reference length c [m]
    chord: float
    #: CL0
    cl0: float
    #: CL_alpha [1/rad]
    cl_alpha: float
    #: Cm0
    cm0: float
    #: Cm_alpha [1/rad]
    cm_alpha: float
    #: Gravity [m/s^2]
    gravity: float


def plant_config(params: MsbsParams) -> PlantConfig:
    """Return the :class:`PlantConfig` of a parameter set (every field a float)."""
    m, c, s, a = params.model, params.coils, params.stops, params.aero
    cfg = PlantConfig(
        mass=m.mass, inertia=m.pitch_inertia, half_length=0.5 * m.magnet_length, k_m=c.k_m,
        gap_upper=c.gap_upper, gap_lower=c.gap_lower, x_front=c.x_front, x_rear=c.x_rear,
        r_front=c.resistance_front, r_rear=c.resistance_rear, l_front=c.inductance_front,
        l_rear=c.inductance_rear, v_max=c.v_max, i_max=c.i_max, z_min=s.z_min, z_max=s.z_max,
        stop_stiffness=s.stiffness, stop_damping=s.damping, damping_depth=s.damping_depth,
        area=a.reference_area, chord=a.reference_length, cl0=a.cl0, cl_alpha=a.cl_alpha,
        cm0=a.cm0, cm_alpha=a.cm_alpha, gravity=params.gravity)
    return PlantConfig._make(float(v) for v in cfg)


@kernel
def dipole_field(dx, dz):
    """
    Return the normalised vertical field of a vertical dipole, b = 3 dz^2/r^5 - 1/r^3 (Eq. 6).

    Computed as (3 dz^2/r^2 - 1) / r^3. Its Python source (:func:`msbs_core.jit.python_source`)
    also works elementwise on numpy arrays (``np.sqrt``, the same correctly rounded square root
    as ``math.sqrt``).

    Parameters
    ----------
    dx, dz : float or numpy.ndarray
        Horizontal and vertical offset of the field point from the dipole [m].

    Returns
    -------
    float or numpy.ndarray
        b [1/m^3].

    """
    dz2 = dz * dz
    r2 = dx * dx + dz2
    r3 = r2 * np.sqrt(r2)
    return (3.0 * dz2 / r2 - 1.0) / r3


@kernel
def pair_field(hc, z_end, x_coil, gap_u, gap_l):
    """
    Return G of one coil pair: b(front pole) - b(rear pole) summed over its two coils (Eq. 6).

    Parameters
    ----------
    hc : float
        Horizontal half distance of the poles, (L/2) cos(theta) [m].
    z_end : float
        Height of the pair's end (z_e1 or z_e5, Eq. 13) [m]; both poles are taken at it.
    x_coil : float
        Horizontal position of the coil pair [m].
    gap_u, gap_l : float
        Gaps of the upper / lower coil: d_u = gap_u - z_end, d_l = gap_l + z_end (text after
        Eq. 8), each floored at :data:`MIN_DISTANCE`.

    Returns
    -------
    float
        G [1/m^3] with the front pair's polarity (the rear pair's force takes a minus sign).

    """
    dxa = hc - x_coil
    dxb = -hc - x_coil
    d_u = gap_u - z_end
    if d_u < MIN_DISTANCE:
        d_u = MIN_DISTANCE
    d_l = gap_l + z_end
    if d_l < MIN_DISTANCE:
        d_l = MIN_DISTANCE
    g = 0.0
    g += dipole_field(dxa, d_u) - dipole_field(dxb, d_u)
    g += dipole_field(dxa, d_l) - dipole_field(dxb, d_l)
    return g


@kernel
def end_kinematics(cfg, z, th, zd, thd):
    """
    Return ``(hc, z_e1, z_e5, dz_e1/dt, dz_e5/dt)`` of a state (exact Eq. 13).

    ``hc = (L/2) cos(theta)``; z_e1,5 = z_o +- (L/2) sin(theta), dz_e1,5/dt = dz_o/dt +- hc
    dtheta/dt.
    """
    h = cfg.half_length
    sn = math.sin(th)
    hc = h * math.cos(th)
    return hc, z + h * sn, z - h * sn, zd + hc * thd, zd - hc * thd


@kernel
def pitch_from_ends(z_front, z_rear, length):
    """
    Return the pitch of the end heights, theta = asin((z_e1 - z_e5) / L_per) [rad].

    The exact inverse of Eq. 13 (the ratio clipped to [-1, 1]). The one pitch-from-ends
    function of the project: the geometric law's attitude feature and reference (where the
    paper writes arctan, Eq. 31/33), the controller's operating point, the state estimate's
    pitch and the analysis call it (arrays through :func:`pitch_from_ends_array`).

    Parameters
    ----------
    z_front, z_rear : float
        End heights z_e1, z_e5 [m].
    length : float
        L_per, the distance between the suspension points [m].

    """
    ratio = (z_front - z_rear) / length
    if ratio > 1.0:
        ratio = 1.0
    elif ratio < -1.0:
        ratio = -1.0
    return math.asin(ratio)


@kernel
def _pitch_from_ends_loop(z_front, z_rear, length, out):
    for k in range(out.shape[0]):
        out[k] = pitch_from_ends(z_front[k], z_rear[k], length)


def pitch_from_ends_array(z_front, z_rear, length) -> np.ndarray:
    """
    Return :func:`pitch_from_ends` elementwise on arrays of end heights [rad].

    Parameters
    ----------
    z_front, z_rear : array_like
        End heights [m], broadcast together.
    length : float
        L_per [m].

    Returns
    -------
    numpy.ndarray
        The pitch, shape of the broadcast inputs.

    """
    z_front, z_rear = np.broadcast_arrays(np.asarray(z_front, dtype=float),
                                          np.asarray(z_rear, dtype=float))
    out = np.empty(z_front.size)
    _pitch_from_ends_loop(np.ascontiguousarray(z_front).ravel(),
                          np.ascontiguousarray(z_rear).ravel(), float(length), out)
    return out.reshape(z_front.shape)


@kernel
def pair_forces(cfg, hc, ze1, ze5, i_f, i_b):
    """
    Return the electromagnetic forces ``(F_f, F_b)`` [N] of the two coil pairs (Eq. 6).

    F_f = k_m I_vf G(z_e1), F_b = -k_m I_vb G(z_e5): the rear pair's polarity is reversed so
    that a positive I_vb lifts.
    """
    k_m = cfg.k_m
    f_f = k_m * i_f * pair_field(hc, ze1, cfg.x_front, cfg.gap_upper, cfg.gap_lower)
    f_b = -k_m * i_b * pair_field(hc, ze5, cfg.x_rear, cfg.gap_upper, cfg.gap_lower)
    return f_f, f_b


@kernel
def stop_force(cfg, z_end, zd_end):
    """
    Return ``(force, in_contact)`` of the mechanical stop at one end.

    Penalty spring-damper: force = k pen -+ c dz_end/dt [N], up positive, never pulling; the
    damping ramps in linearly over the first ``damping_depth`` of penetration.
    """
    depth = cfg.damping_depth
    c_c = cfg.stop_damping
    pen = cfg.z_min - z_end
    if pen > 0.0:
        c = c_c if pen >= depth else c_c * pen / depth
        f = cfg.stop_stiffness * pen - c * zd_end
        return (f if f > 0.0 else 0.0), True
    pen = z_end - cfg.z_max
    if pen > 0.0:
        c = c_c if pen >= depth else c_c * pen / depth
        f = cfg.stop_stiffness * pen + c * zd_end
        return (-f if f > 0.0 else 0.0), True
    return 0.0, False


@kernel
def aero_force(cfg, th, q):
    """
    Return ``(F_L [N], M [N m])`` at pitch ``th`` [rad] (alpha = theta), q [Pa].

    F_L = q S (CL0 + CL_alpha alpha) (Eq. 3), M = q S c (Cm0 + Cm_alpha alpha).
    """
    qs = q * cfg.area
    return qs * (cfg.cl0 + cfg.cl_alpha * th), qs * cfg.chord * (cfg.cm0 + cfg.cm_alpha * th)


@kernel
def nonlinear_loads(cfg, x, q):
    """
    Return the end kinematics and all loads at a state ``x`` (6-tuple) under ``q`` [Pa].

    Returns
    -------
    tuple
        ``(z_e1, z_e5, dz_e1/dt, dz_e5/dt, F_f, F_b, stop_f, stop_b, in_contact_f,
        in_contact_b, F_L, M)``: Eq. 13, 6, the stops and the aerodynamic loads (the last
        eight are the fields of :class:`Loads`).

    """
    z, th, zd, thd, i_f, i_b = x
    hc, ze1, ze5, zd1, zd5 = end_kinematics(cfg, z, th, zd, thd)
    f_f, f_b = pair_forces(cfg, hc, ze1, ze5, i_f, i_b)
    c_f, in_f = stop_force(cfg, ze1, zd1)
    c_b, in_b = stop_force(cfg, ze5, zd5)
    lift, moment = aero_force(cfg, th, q)
    return ze1, ze5, zd1, zd5, f_f, f_b, c_f, c_b, in_f, in_b, lift, moment


@kernel
def nonlinear_deriv(cfg, x, u_f, u_b, q):
    """
    Return the state derivative as a 6-tuple of floats (Eq. 5, 6, 13, 15, 16).

    ``x`` is the state ``(z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb)``, ``u_f``, ``u_b``
    the applied (already saturated) voltages [V], ``q`` the dynamic pressure [Pa], ``cfg``
    the :class:`PlantConfig`.
    """
    z, th, zd, thd, i_f, i_b = x
    # exact kinematics of Eq. 13
    hc, ze1, ze5, zd1, zd5 = end_kinematics(cfg, z, th, zd, thd)
    # Eq. 6 at both coils of each pair
    f_f, f_b = pair_forces(cfg, hc, ze1, ze5, i_f, i_b)
    # mechanical stops
    z_min = cfg.z_min
    z_max = cfg.z_max
    if ze1 < z_min or ze1 > z_max or ze5 < z_min or ze5 > z_max:
        f_f += stop_force(cfg, ze1, zd1)[0]
        f_b += stop_force(cfg, ze5, zd5)[0]
    lift, moment = aero_force(cfg, th, q)
    # Eq. 5 with the exact lever arm (virtual work)
    zdd = (f_f + f_b + lift) / cfg.mass - cfg.gravity
    thdd = ((f_f - f_b) * hc + moment) / cfg.inertia
    # coil electrics, Eq. 15/16
    di_f = (u_f - cfg.r_front * i_f) / cfg.l_front
    di_b = (u_b - cfg.r_rear * i_b) / cfg.l_rear
    # amplifier current clamp: the current cannot be driven beyond +-i_max
    i_max = cfg.i_max
    if (i_f >= i_max and di_f > 0.0) or (i_f <= -i_max and di_f < 0.0):
        di_f = 0.0
    if (i_b >= i_max and di_b > 0.0) or (i_b <= -i_max and di_b < 0.0):
        di_b = 0.0
    return zd, thd, zdd, thdd, di_f, di_b


@kernel
def plant_input(cfg, u_f, u_b, held_f, held_b):
    """
    Return the voltages the amplifier applies for a command (the plant's input handling).

    A finite command is saturated at +-v_max; a non-finite one is rejected and the held
    (previous) voltages are applied again. A command counts as saturated when it reached the
    limit: |u| >= (1 - :data:`VOLTAGE_LIMIT_TOLERANCE`) v_max, so a command a controller clipped
    to +-v_max itself is flagged as the amplifier sitting at its limit.

    Parameters
    ----------
    cfg : PlantConfig
        The plant's configuration.
    u_f, u_b : float
        Commanded voltages [V] (NaN for a command that is not a pair of numbers).
    held_f, held_b : float
        Voltages applied over the last step [V].

    Returns
    -------
    tuple
        ``(applied_f, applied_b, saturated_f, saturated_b, accepted)``: the voltages [V],
        whether each command reached the limit (was clipped, or sits at +-v_max within the
        tolerance), and whether the command was accepted (the two flags are False for a
        rejected command).

    """
    if math.isfinite(u_f) and math.isfinite(u_b):
        v_max = cfg.v_max
        a_f = u_f
        if a_f < -v_max:
            a_f = -v_max
        elif a_f > v_max:
            a_f = v_max
        a_b = u_b
        if a_b < -v_max:
            a_b = -v_max
        elif a_b > v_max:
            a_b = v_max
        at_limit = v_max * (1.0 - VOLTAGE_LIMIT_TOLERANCE)
        return a_f, a_b, abs(u_f) >= at_limit, abs(u_b) >= at_limit, True
    return held_f, held_b, False, False, False


@kernel(inline=True)
def _clip(v, lo, hi):
    """Return v clipped to [lo, hi] (NaN stays NaN)."""
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@kernel(inline=True)
def rk4(f, cfg, x, u, q, dt, substeps, bounds):
    """
    Integrate a 6-state vector field over ``substeps`` fixed RK4 steps of ``dt``, input held.

    The one RK4 of the core: the classical scheme k1..k4, x += dt/6 (k1 + 2 (k2 + k3) + k4),
    then every component clipped to ``bounds`` (the amplifier's current limit on the
    currents, +-inf on the other components, which leaves them unchanged).

    Parameters
    ----------
    f : kernel
        The vector field ``f(cfg, x, u_f, u_b, q) -> 6 floats`` (:func:`nonlinear_deriv`, or
        the linear variant's ``plant.linear_deriv``); compiled, it is passed as a function.
    cfg : NamedTuple
        The configuration record ``f`` reads.
    x : tuple of 6 floats
        Initial state (in ``f``'s coordinates).
    u : tuple of 2 floats
        Applied (saturated) voltages ``(u_f, u_b)`` [V], held (ZOH).
    q : float
        Dynamic pressure [Pa], held.
    dt : float
        RK4 step [s].
    substeps : int
        Number of RK4 steps.
    bounds : tuple of two 6-tuples of floats
        ``(lo, hi)``: after every step component j is clipped to ``[lo[j], hi[j]]``.

    Returns
    -------
    tuple of 6 floats
        Final state.

    """
    x0, x1, x2, x3, x4, x5 = x
    u_f, u_b = u
    lo, hi = bounds
    hdt = 0.5 * dt
    sdt = dt / 6.0
    for _ in range(substeps):
        a0, a1, a2, a3, a4, a5 = f(cfg, (x0, x1, x2, x3, x4, x5), u_f, u_b, q)
        b0, b1, b2, b3, b4, b5 = f(
            cfg, (x0 + hdt * a0, x1 + hdt * a1, x2 + hdt * a2, x3 + hdt * a3, x4 + hdt * a4,
                  x5 + hdt * a5), u_f, u_b, q)
        c0, c1, c2, c3, c4, c5 = f(
            cfg, (x0 + hdt * b0, x1 + hdt * b1, x2 + hdt * b2, x3 + hdt * b3, x4 + hdt * b4,
                  x5 + hdt * b5), u_f, u_b, q)
        d0, d1, d2, d3, d4, d5 = f(
            cfg, (x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3, x4 + dt * c4,
                  x5 + dt * c5), u_f, u_b, q)
        x0 = _clip(x0 + sdt * (a0 + 2.0 * (b0 + c0) + d0), lo[0], hi[0])
        x1 = _clip(x1 + sdt * (a1 + 2.0 * (b1 + c1) + d1), lo[1], hi[1])
        x2 = _clip(x2 + sdt * (a2 + 2.0 * (b2 + c2) + d2), lo[2], hi[2])
        x3 = _clip(x3 + sdt * (a3 + 2.0 * (b3 + c3) + d3), lo[3], hi[3])
        x4 = _clip(x4 + sdt * (a4 + 2.0 * (b4 + c4) + d4), lo[4], hi[4])
        x5 = _clip(x5 + sdt * (a5 + 2.0 * (b5 + c5) + d5), lo[5], hi[5])
    return x0, x1, x2, x3, x4, x5


@kernel
def nonlinear_integrate(cfg, x, u_f, u_b, q, dt, substeps):
    """
    Integrate :func:`nonlinear_deriv` over ``substeps`` RK4 steps of ``dt``, input held.

    One call of :func:`rk4`; after every step the currents (x4, x5) are clipped to +-i_max
    (the amplifier's current limit).

    Parameters
    ----------
    cfg : PlantConfig
        The plant's configuration.
    x : tuple of 6 floats
        Initial state ``(z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb)``.
    u_f, u_b : float
        Applied (saturated) voltages [V], held (ZOH).
    q : float
        Dynamic pressure [Pa], held.
    dt : float
        RK4 step [s].
    substeps : int
        Number of RK4 steps.

    Returns
    -------
    tuple of 6 floats
        Final state.

    """
    hi = cfg.i_max
    inf = math.inf
    bounds = ((-inf, -inf, -inf, -inf, -hi, -hi), (inf, inf, inf, inf, hi, hi))
    return rk4(nonlinear_deriv, cfg, x, (u_f, u_b), q, dt, substeps, bounds)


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
    fm = fast_model(params)
    if pair == 'front':
        x_coil, sign = fm.config.x_front, 1.0
    elif pair == 'rear':
        x_coil, sign = fm.config.x_rear, -1.0
    else:
        raise ValueError(f"pair must be 'front' or 'rear', got {pair!r}")
    hc = fm.config.half_length * math.cos(theta)
    return sign * fm._g(hc, float(z_end), x_coil)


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
    The plant's :class:`PlantConfig` with methods for Python callers.

    Build one with :func:`fast_model` (cached per parameter set). The methods delegate to the
    module's kernels (:func:`nonlinear_deriv`, :func:`nonlinear_integrate`, ...) with
    :attr:`config`.

    Parameters
    ----------
    params : MsbsParams
        Parameter set.

    Attributes
    ----------
    config : PlantConfig
        The kernels' configuration record (:func:`plant_config`).

    """

    def __init__(self, params: MsbsParams):
        """Build the configuration record of ``params``."""
        self.params = params
        self.config = plant_config(params)

    def end_loads(self, z, th, zd, thd, i_f, i_b, q):
        """
        Return all loads at a state as a :class:`Loads` (:func:`nonlinear_loads`).

        Parameters
        ----------
        z, th, zd, thd, i_f, i_b : float
            State components [m, rad, m/s, rad/s, A, A].
        q : float
            Dynamic pressure [Pa].

        """
        x = (float(z), float(th), float(zd), float(thd), float(i_f), float(i_b))
        return Loads(*nonlinear_loads(self.config, x, float(q))[4:])

    def _g(self, hc, z_end, x_coil):
        """Return b(front pole) - b(rear pole) summed over both coils of a pair (Eq. 6)."""
        return pair_field(hc, z_end, x_coil, self.config.gap_upper, self.config.gap_lower)

    def deriv(self, z, th, zd, thd, i_f, i_b, u_f, u_b, q):
        """
        Return the state derivative as a 6-tuple of floats (Eq. 5, 6, 13, 15, 16).

        ``u_f``, ``u_b`` are the applied (already saturated) voltages [V], ``q`` the
        dynamic pressure [Pa]; see :func:`nonlinear_deriv`.
        """
        return nonlinear_deriv(self.config, (z, th, zd, thd, i_f, i_b), u_f, u_b, q)

    def integrate(self, x, u_f, u_b, q, duration, substeps):
        """
        Integrate with fixed-step RK4 over ``duration`` with the input held (ZOH).

        One call of :func:`nonlinear_integrate`.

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
        return nonlinear_integrate(self.config, tuple(float(v) for v in x), float(u_f),
                                   float(u_b), float(q), duration / substeps, int(substeps))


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
        v_max = fm.config.v_max
        u_f = min(max(u_f, -v_max), v_max)
        u_b = min(max(u_b, -v_max), v_max)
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
    return aero_force(fast_model(params).config, float(theta), float(dynamic_pressure))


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
    th = pitch_from_ends_array(xv[..., 0], xv[..., 3], length)
    zd = 0.5 * (xv[..., 1] + xv[..., 4])
    thd = (xv[..., 1] - xv[..., 4]) / (length * np.cos(th))
    return np.stack([z, th, zd, thd, xv[..., 2], xv[..., 5]], axis=-1)
