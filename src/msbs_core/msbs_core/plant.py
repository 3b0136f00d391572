"""
Discrete-time simulated plant: the nonlinear (or linearised) vertical suspension.

:class:`Plant` integrates one control period per :meth:`Plant.step` with the input held
(zero-order hold), using fixed-step RK4 sub-steps (``timing.substeps``). Voltages are
saturated at +-v_max; a non-finite input is rejected (the previous input is held and the
rejection counted). Mechanical stops, the amplifier current clamp and the aerodynamic loads
are part of both variants:

* ``'nonlinear'`` integrates :mod:`msbs_core.physics` (Eq. 5, 6, 13, 15, 16): one call of
  the compiled kernel :func:`~msbs_core.physics.nonlinear_integrate` per step.
* ``'linear'`` integrates the analytic LTI model of Eq. 20-22 about the nominal equilibrium
  (the paper's Section 4.1) in X_v coordinates, plus the stop forces and the change of the
  aerodynamic loads mapped to the end accelerations; pitch is reported with the small-angle
  kinematics of Eq. 14 that this model assumes. Its vector field is the kernel
  :func:`linear_deriv` on a :class:`LinearConfig`, one step one call of :func:`linear_integrate`.

Both variants integrate with the one RK4 of the core, :func:`~msbs_core.physics.rk4`.
"""

import math
from typing import NamedTuple, Optional

import numpy as np

from .equilibrium import NoEquilibriumError, solve_equilibrium
from .linearization import analytic_linear_model, LinearModel
from .params import MsbsParams
from .jit import bound, kernel, python_source, record_type
from .physics import (aero_force, fast_model, PlantConfig, nonlinear_integrate, nonlinear_loads,
                      plant_input, rk4, stop_force)

__all__ = ['LinearConfig', 'Plant', 'PlantDivergedError', 'PlantSample', 'VARIANTS',
           'linear_deriv', 'linear_integrate', 'make_plant_handle', 'nonlinear_step',
           'nonlinear_step_on', 'PlantHandle']

VARIANTS = ('nonlinear', 'linear')


class PlantDivergedError(RuntimeError):
    """The integrated state became non-finite (never expected; a bug guard)."""


class PlantSample(NamedTuple):
    """
    Everything the PlantTruth message carries, at one step.

    Attributes
    ----------
    time : float
        Simulated time t = k dt [s].
    step : int
        Step index k.
    variant : str
        ``'nonlinear'`` or ``'linear'``.
    z_cm, pitch, z_cm_rate, pitch_rate : float
        [m, rad, m/s, rad/s].
    z_front, z_rear, z_front_rate, z_rear_rate : float
        End heights z_e1, z_e5 (Eq. 13) and their rates [m, m/s].
    current_front, current_rear : float
        I_vf, I_vb [A].
    voltage_front, voltage_rear : float
        Voltages applied over the last step, after saturation [V].
    force_front, force_rear : float
        Electromagnetic pair forces [N], up positive.
    contact_force_front, contact_force_rear : float
        Stop forces [N], up positive.
    aero_lift, aero_pitching_moment : float
        [N], [N m].
    dynamic_pressure : float
        [Pa].
    contact_front, contact_rear : bool
        End inside a stop.
    voltage_saturated_front, voltage_saturated_rear : bool
        The last command reached the amplifier limit: clipped, or at +-v_max within
        :data:`~msbs_core.physics.VOLTAGE_LIMIT_TOLERANCE` (a controller that clips itself
        sends exactly +-v_max).
    current_limited_front, current_limited_rear : bool
        Current at the +-i_max clamp.
    commands_rejected : int
        Non-finite inputs rejected since start.

    Notes
    -----
    The fields from ``z_cm`` to ``current_limited_rear`` are PlantTruth's after ``variant``,
    in its order. :attr:`state` is the plant's state vector made of them.

    """

    time: float
    step: int
    variant: str
    z_cm: float
    pitch: float
    z_cm_rate: float
    pitch_rate: float
    z_front: float
    z_rear: float
    z_front_rate: float
    z_rear_rate: float
    current_front: float
    current_rear: float
    voltage_front: float
    voltage_rear: float
    force_front: float
    force_rear: float
    contact_force_front: float
    contact_force_rear: float
    aero_lift: float
    aero_pitching_moment: float
    dynamic_pressure: float
    contact_front: bool
    contact_rear: bool
    voltage_saturated_front: bool
    voltage_saturated_rear: bool
    current_limited_front: bool
    current_limited_rear: bool
    commands_rejected: int

    @property
    def state(self) -> np.ndarray:
        """Return ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]``, shape (6,)."""
        return np.array((self.z_cm, self.pitch, self.z_cm_rate, self.pitch_rate,
                         self.current_front, self.current_rear))


def _kinematic_rows(a22, a55):
    rows = np.zeros((4, 6))
    rows[0, 1] = 1.0
    rows[1, 2] = a22
    rows[2, 4] = 1.0
    rows[3, 5] = a55
    return rows


# The linear variant's deviation state and its pitch / loads outside the step run the physics
# kernels interpreted, on the same PlantConfig record (same source as the compiled path).
_aero_force_py = python_source(aero_force)
_stop_force_py = python_source(stop_force)


class LinearConfig(NamedTuple):
    """
    Configuration of the linear variant as its kernels read it (SI units).

    The LTI model of Eq. 20-22 about the nominal equilibrium in X_v coordinates
    ``(z_e1, dz_e1/dt, I_vf, z_e5, dz_e5/dt, I_vb)``, plus what maps the stop forces and the
    change of the aerodynamic loads onto the end accelerations. Built by :class:`_LinearFast`.
    """

    #: the nonlinear plant's configuration (stops, aerodynamics, i_max)
    plant: PlantConfig
    #: rows 1 and 4 of A (the end accelerations) [1/s^2, 1/s, m/(s^2 A)]
    a1: tuple
    a4: tuple
    #: A[2, 2], A[5, 5]: -R/L of each pair [1/s]
    a22: float
    a55: float
    #: B[2, 0], B[5, 1]: 1/L of each pair [A/(V s)]
    b_f: float
    b_b: float
    #: the operating point X_v,op
    x_op: tuple
    #: the operating voltages [V]
    u_f0: float
    u_b0: float
    #: 1/m [1/kg]
    inv_mass: float
    #: (L_per/2)^2 / J [1/kg]
    lever: float
    #: (L_per/2) / J [1/(kg m)]
    h_j: float
    #: L_per, the magnet length [m]
    length: float
    #: dynamic pressure [Pa] and pitch [rad] of the operating point
    q_op: float
    th_op: float
    #: aerodynamic lift [N] and moment [N m] at the operating point
    lift_op: float
    moment_op: float


@kernel
def linear_deriv(cfg, d, u_f, u_b, q):
    """Return d(deviation)/dt: Eq. 22 plus stop forces and aerodynamic load changes."""
    d0, d1, d2, d3, d4, d5 = d
    a1, a4 = cfg.a1, cfg.a4
    out1 = a1[0] * d0 + a1[1] * d1 + a1[2] * d2 + a1[3] * d3 + a1[4] * d4 + a1[5] * d5
    out4 = a4[0] * d0 + a4[1] * d1 + a4[2] * d2 + a4[3] * d3 + a4[4] * d4 + a4[5] * d5
    out2 = cfg.a22 * d2 + cfg.b_f * (u_f - cfg.u_f0)
    out5 = cfg.a55 * d5 + cfg.b_b * (u_b - cfg.u_b0)
    x_op = cfg.x_op
    ze1 = x_op[0] + d0
    ze5 = x_op[3] + d3
    pc = cfg.plant
    p, lq = cfg.inv_mass, cfg.lever
    if ze1 < pc.z_min or ze1 > pc.z_max or ze5 < pc.z_min or ze5 > pc.z_max:
        c_f = stop_force(pc, ze1, x_op[1] + d1)[0]
        c_b = stop_force(pc, ze5, x_op[4] + d4)[0]
        out1 += (p + lq) * c_f + (p - lq) * c_b
        out4 += (p - lq) * c_f + (p + lq) * c_b
    if q != 0.0 or cfg.q_op != 0.0:
        lift, moment = aero_force(pc, cfg.th_op + (d0 - d3) / cfg.length, q)
        d_lift = lift - cfg.lift_op
        d_moment = moment - cfg.moment_op
        out1 += p * d_lift + cfg.h_j * d_moment
        out4 += p * d_lift - cfg.h_j * d_moment
    i_max = pc.i_max
    i_f = x_op[2] + d2
    i_b = x_op[5] + d5
    if (i_f >= i_max and out2 > 0.0) or (i_f <= -i_max and out2 < 0.0):
        out2 = 0.0
    if (i_b >= i_max and out5 > 0.0) or (i_b <= -i_max and out5 < 0.0):
        out5 = 0.0
    return d1, out1, out2, d4, out4, out5


@kernel
def linear_integrate(cfg, d, u_f, u_b, q, dt, substeps):
    """
    Integrate :func:`linear_deriv` over ``substeps`` RK4 steps of ``dt``, input held.

    One call of :func:`~msbs_core.physics.rk4`; after every step the current deviations
    (d2, d5) are clipped so that the currents stay within +-i_max.
    """
    i_max = cfg.plant.i_max
    i_f0 = cfg.x_op[2]
    i_b0 = cfg.x_op[5]
    inf = math.inf
    bounds = ((-inf, -inf, -i_max - i_f0, -inf, -inf, -i_max - i_b0),
              (inf, inf, i_max - i_f0, inf, inf, i_max - i_b0))
    return rk4(linear_deriv, cfg, d, (u_f, u_b), q, dt, substeps, bounds)


@kernel
def nonlinear_step(cfg, x, u, q, dt, substeps):
    """
    One control period of the nonlinear variant as :meth:`Plant.step` runs it, in one call.

    Parameters
    ----------
    cfg : PlantConfig
        The plant's configuration.
    x : tuple of 6 float
        State at step k.
    u : tuple of 4 float
        Commanded voltages, then the voltages held over the last step [V]
        (:func:`~msbs_core.physics.plant_input`).
    q : tuple of 2 float
        Dynamic pressure over the period and at step k+1 [Pa].
    dt : float
        RK4 sub-step [s].
    substeps : int
        Sub-steps per period.

    Returns
    -------
    tuple
        ``(plant_input(...), x_next, nonlinear_loads(x_next, q[1]))``; the loads are zeros
        when ``x_next`` is not finite.

    """
    applied = plant_input(cfg, u[0], u[1], u[2], u[3])
    u_f, u_b = (applied[0], applied[1]) if applied[4] else (u[2], u[3])
    x_next = nonlinear_integrate(cfg, x, u_f, u_b, q[0], dt, substeps)
    for value in x_next:
        if not math.isfinite(value):
            return applied, x_next, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, False,
                                     0.0, 0.0)
    return applied, x_next, nonlinear_loads(cfg, x_next, q[1])


class PlantArgs(NamedTuple):
    """What :func:`nonlinear_step_on` reads from its :data:`PlantHandle`."""

    #: The plant's configuration.
    cfg: PlantConfig


#: The record of :class:`PlantArgs` (:func:`msbs_core.jit.record_type`): a call that passes it
#: passes one pointer, where the configuration itself is 26 floats checked and converted on
#: every call; made by :func:`make_plant_handle`.
PlantHandle = record_type(PlantArgs, 'PlantHandle')


@kernel
def make_plant_handle(cfg):
    """Return the :data:`PlantHandle` of a :class:`~msbs_core.physics.PlantConfig`."""
    return PlantHandle(cfg)


@kernel
def nonlinear_step_on(handle, x, u, q, dt, substeps):
    """:func:`nonlinear_step` with the configuration of a :data:`PlantHandle`."""
    return nonlinear_step(handle.cfg, x, u, q, dt, substeps)


class _LinearFast:
    """The linear variant's :class:`LinearConfig` and its deviation kinematics."""

    def __init__(self, params: MsbsParams, lin: LinearModel):
        """Copy the LTI model into floats."""
        fm = fast_model(params)
        self.fm = fm
        self._p = fm.config
        if np.any(lin.A[[0, 2, 3, 5]] != _kinematic_rows(lin.A[2, 2], lin.A[5, 5])):
            raise ValueError('linear variant expects the structure of Eq. 22 in A')
        self.x_op = [float(v) for v in lin.x_op]
        m = params.model
        self.length = m.magnet_length
        self.th_op = lin.equilibrium.pitch
        q_op = lin.equilibrium.dynamic_pressure
        lift_op, moment_op = self.aero(self.th_op, q_op)
        self.config = LinearConfig(
            plant=fm.config, a1=tuple(float(v) for v in lin.A[1]),
            a4=tuple(float(v) for v in lin.A[4]), a22=float(lin.A[2, 2]),
            a55=float(lin.A[5, 5]), b_f=float(lin.B[2, 0]), b_b=float(lin.B[5, 1]),
            x_op=tuple(self.x_op), u_f0=float(lin.u_op[0]), u_b0=float(lin.u_op[1]),
            inv_mass=1.0 / m.mass, lever=(0.5 * m.magnet_length) ** 2 / m.pitch_inertia,
            h_j=0.5 * m.magnet_length / m.pitch_inertia, length=float(m.magnet_length),
            q_op=float(q_op), th_op=float(self.th_op), lift_op=float(lift_op),
            moment_op=float(moment_op))

    def aero(self, th, q):
        """Return (lift [N], moment [N m]) at pitch th [rad], dynamic pressure q [Pa]."""
        return _aero_force_py(self._p, th, q)

    def contact(self, z_end, zd_end):
        """Return (stop force [N] up positive, in contact) of one end (physics.stop_force)."""
        return _stop_force_py(self._p, z_end, zd_end)

    def theta(self, d):
        """Return the pitch of a deviation state with Eq. 14 (small angle) [rad]."""
        return self.th_op + (d[0] - d[3]) / self.length

    def integrate(self, d, u_f, u_b, q, duration, substeps):
        """Integrate the deviation with fixed-step RK4, input held (:func:`linear_integrate`)."""
        return linear_integrate(self.config, tuple(float(v) for v in d), float(u_f),
                                float(u_b), float(q), duration / substeps, int(substeps))


class Plant:
    """
    Simulated vertical MSBS plant stepped one control period at a time.

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    variant : {'nonlinear', 'linear'}
    z_cm0 : float
        Initial centre-of-mass height [m].
    pitch0 : float
        Initial pitch [rad].
    dynamic_pressure : float, optional
        Initial dynamic pressure [Pa]; default ``params.aero.dynamic_pressure``. The step of
        ``params.aero.step_time`` / ``dynamic_pressure_after`` applies on top.
    substeps : int, optional
        RK4 sub-steps per control period; default ``params.timing.substeps``.

    Notes
    -----
    At reset the rates are zero and the currents are the equilibrium currents of the initial
    pose (or of the nominal pose when the initial pose has no equilibrium, e.g. on a stop);
    the held input is the matching steady voltage R I, so an uncommanded plant starts at
    rest in (unstable) equilibrium.

    """

    def __init__(self, params: MsbsParams, *, variant: str = 'nonlinear', z_cm0: float = 0.0,
                 pitch0: float = 0.0, dynamic_pressure: Optional[float] = None,
                 substeps: Optional[int] = None):
        """Build the plant and reset it to the initial conditions."""
        if variant not in VARIANTS:
            raise ValueError(f'variant must be one of {VARIANTS}, got {variant!r}')
        self.params = params
        self.variant = variant
        self.dt = params.timing.control_period
        self.substeps = int(params.timing.substeps if substeps is None else substeps)
        if self.substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps!r}')
        q0 = params.aero.dynamic_pressure if dynamic_pressure is None else dynamic_pressure
        self._check_q(q0)
        self._q0 = float(q0)
        self._fm = fast_model(params)
        self._p = self._fm.config
        self._handle = make_plant_handle(self._p)
        self._step_on = bound(nonlinear_step_on, self._handle, (0.0,) * 6, (0.0,) * 4,
                              (0.0, 0.0), 0.0, 1)
        self._lin = None
        self._lin_fast = None
        if variant == 'linear':
            self._lin = analytic_linear_model(params)
            self._lin_fast = _LinearFast(params, self._lin)
        self._initial = (float(z_cm0), float(pitch0))
        self._rejected = 0
        self.reset()

    @staticmethod
    def _check_q(q):
        if not (isinstance(q, (int, float)) and math.isfinite(q) and q >= 0.0):
            raise ValueError(f'dynamic pressure must be finite and >= 0, got {q!r}')

    # ------------------------------------------------------------------ state
    @property
    def linear_model(self) -> Optional[LinearModel]:
        """Return the LTI model integrated by the linear variant (None for nonlinear)."""
        return self._lin

    @property
    def state(self) -> np.ndarray:
        """Return ``[z_o, theta, dz_o/dt, dtheta/dt, I_vf, I_vb]`` (a copy)."""
        return np.array(self._state_tuple())

    @property
    def time(self) -> float:
        """Return the simulated time t = k dt [s]."""
        return self._k * self.dt

    @property
    def step_index(self) -> int:
        """Return the step index k."""
        return self._k

    @property
    def dynamic_pressure(self) -> float:
        """Return the dynamic pressure at the current step (applied over the next step) [Pa]."""
        return self._q

    @property
    def applied_voltage(self) -> tuple:
        """Return the voltages (u_vf, u_vb) applied over the last step [V]."""
        return self._u

    @property
    def kernel_config(self) -> PlantConfig:
        """Return the configuration record of the physics kernels (``FastModel.config``)."""
        return self._p

    def dynamic_pressure_schedule(self, n: int) -> np.ndarray:
        """
        Return the dynamic pressure over each of the next ``n`` control periods [Pa].

        Entry j is the dynamic pressure applied from step k + j to k + j + 1 (k the current
        step), as :meth:`step` would apply it: the current value, then the configured step
        (``aero.step_time`` / ``dynamic_pressure_after``) if it is still to come. Changes by
        :meth:`set_dynamic_pressure` are not foreseen.
        """
        out = np.empty(int(n))
        q = self._q
        stepped = self._q_stepped
        for j in range(out.shape[0]):
            out[j] = q
            if not stepped and self._schedule_due(self._k + j + 1):
                q = float(self.params.aero.dynamic_pressure_after)
                stepped = True
        return out

    @property
    def commands_rejected(self) -> int:
        """Return the number of non-finite inputs rejected since construction."""
        return self._rejected

    def set_dynamic_pressure(self, q: float) -> None:
        """Set the dynamic pressure [Pa] from the next step on (live aerodynamic load)."""
        self._check_q(q)
        self._q = float(q)

    def reset(self, *, z_cm0: Optional[float] = None,
              pitch0: Optional[float] = None) -> PlantSample:
        """
        Reset to the initial conditions (optionally new ones) at step 0.

        Parameters
        ----------
        z_cm0, pitch0 : float, optional
            New initial heave [m] / pitch [rad]; default the previous ones.

        Returns
        -------
        PlantSample
            The sample of step 0.

        """
        z0 = self._initial[0] if z_cm0 is None else float(z_cm0)
        th0 = self._initial[1] if pitch0 is None else float(pitch0)
        if not (math.isfinite(z0) and math.isfinite(th0) and abs(th0) < 0.5 * math.pi):
            raise ValueError(f'invalid initial conditions z_cm0={z0!r}, pitch0={th0!r}')
        self._initial = (z0, th0)
        try:
            eq = solve_equilibrium(self.params, z_cm=z0, pitch=th0, dynamic_pressure=self._q0)
        except NoEquilibriumError:
            eq = solve_equilibrium(self.params, dynamic_pressure=self._q0)
        x0 = [z0, th0, 0.0, 0.0, float(eq.currents[0]), float(eq.currents[1])]
        self._k = 0
        self._q = self._q0
        self._q_stepped = False
        self._u = (float(eq.voltages[0]), float(eq.voltages[1]))
        self._sat = (False, False)
        if self.variant == 'linear':
            lf = self._lin_fast
            # deviation X_v with the small-angle kinematics of Eq. 14 (the linear model's)
            h = 0.5 * self.params.model.magnet_length
            dz = z0 - 0.5 * (lf.x_op[0] + lf.x_op[3])
            dth = th0 - lf.th_op
            self._x = [dz + h * dth, -lf.x_op[1], x0[4] - lf.x_op[2],
                       dz - h * dth, -lf.x_op[4], x0[5] - lf.x_op[5]]
        else:
            self._x = x0
        self._apply_schedule()
        return self.sample()

    def _state_tuple(self):
        if self.variant == 'nonlinear':
            return tuple(self._x)
        lf = self._lin_fast
        xv = [lf.x_op[i] + self._x[i] for i in range(6)]
        length = self.params.model.magnet_length
        z = 0.5 * (xv[0] + xv[3])
        th = lf.theta(self._x)
        return (z, th, 0.5 * (xv[1] + xv[4]), (xv[1] - xv[4]) / length, xv[2], xv[5])

    # ------------------------------------------------------------------ stepping
    def step(self, u) -> PlantSample:
        """
        Integrate one control period with ``u`` held (ZOH) and return the new sample.

        Parameters
        ----------
        u : array_like, shape (2,)
            Commanded voltages ``[u_vf, u_vb]`` [V]; saturated at +-v_max. A non-finite
            command is rejected: the previous applied voltages are held and
            :attr:`commands_rejected` is incremented.

        Returns
        -------
        PlantSample
            The sample of step k+1.

        Raises
        ------
        PlantDivergedError
            If the state became non-finite (a bug guard, never expected).

        """
        try:
            u_f, u_b = u
            u_f = float(u_f)
            u_b = float(u_b)
        except (TypeError, ValueError):
            u_f = u_b = math.nan
        if self.variant != 'nonlinear':
            return self._linear_step(u_f, u_b)
        # input, integration and the new sample's loads in one kernel call; the dynamic
        # pressure of step k+1 is the schedule's
        q_next = self._q
        stepped = not self._q_stepped and self._schedule_due(self._k + 1)
        if stepped:
            q_next = float(self.params.aero.dynamic_pressure_after)
        applied, x, loads = self._step_on(self._handle, tuple(self._x),
                                          (u_f, u_b, *self._u), (self._q, q_next),
                                          self.dt / self.substeps, self.substeps)
        u_f, u_b, sat_f, sat_b, accepted = applied
        if accepted:
            self._u = (u_f, u_b)
            self._sat = (sat_f, sat_b)
        else:
            self._rejected += 1
        self._advance(x)
        if stepped:
            self._q = q_next
            self._q_stepped = True
        return self._sample(*x, *loads)

    def _linear_step(self, u_f: float, u_b: float) -> PlantSample:
        """:meth:`step` of the linear variant."""
        u_f, u_b, sat_f, sat_b, accepted = plant_input(self._p, u_f, u_b, *self._u)
        if accepted:
            self._u = (u_f, u_b)
            self._sat = (sat_f, sat_b)
        else:
            self._rejected += 1
        self._advance(self._lin_fast.integrate(self._x, self._u[0], self._u[1], self._q,
                                               self.dt, self.substeps))
        self._apply_schedule()
        return self.sample()

    def _advance(self, x):
        """Take the state ``x`` of the next step (checked finite)."""
        if not all(map(math.isfinite, x)):
            raise PlantDivergedError(f'non-finite plant state {x} at step {self._k + 1}')
        self._x = list(x)
        self._k += 1

    def _apply_schedule(self):
        """Apply the configured step in dynamic pressure once t >= aero.step_time."""
        if not self._q_stepped and self._schedule_due(self._k):
            self._q = float(self.params.aero.dynamic_pressure_after)
            self._q_stepped = True

    def _schedule_due(self, k):
        """Return whether the configured step in dynamic pressure is due at step k."""
        step_time = self.params.aero.step_time
        return step_time is not None and k * self.dt >= step_time - 1e-12

    def sample(self) -> PlantSample:
        """Return the sample of the current step (state, loads, flags)."""
        if self.variant == 'nonlinear':
            return self._nonlinear_sample(nonlinear_loads(self._p, tuple(self._x), self._q))
        return self._sample(*self._state_tuple(), *self._linear_loads())

    def _nonlinear_sample(self, loads) -> PlantSample:
        """Return the sample of the current step from its ``nonlinear_loads``."""
        return self._sample(*self._x, *loads)

    def _linear_loads(self):
        """Return the linear variant's end kinematics and loads (nonlinear_loads' order)."""
        th = self._lin_fast.theta(self._x)
        lf = self._lin_fast
        lin = self._lin
        d = self._x
        ze1, zd1 = lf.x_op[0] + d[0], lf.x_op[1] + d[1]
        ze5, zd5 = lf.x_op[3] + d[3], lf.x_op[4] + d[4]
        f_op = lin.equilibrium.forces
        f_f = float(f_op[0]) + lin.k_fi * d[2] + lin.k_fz * d[0]   # Eq. 9
        f_b = float(f_op[1]) + lin.k_bi * d[5] + lin.k_bz * d[3]   # Eq. 10
        c_f, in_f = lf.contact(ze1, zd1)
        c_b, in_b = lf.contact(ze5, zd5)
        lift, moment = lf.aero(th, self._q)
        return ze1, ze5, zd1, zd5, f_f, f_b, c_f, c_b, in_f, in_b, lift, moment

    def _sample(self, z, th, zd, thd, i_f, i_b, ze1, ze5, zd1, zd5, f_f, f_b, c_f, c_b, in_f,
                in_b, lift, moment) -> PlantSample:
        """Return the PlantSample of the current step from its state and loads."""
        lim = self._p.i_max * (1.0 - 1e-12)
        sat_f, sat_b = self._sat
        # positional, in the field order of PlantSample (cheaper than keywords)
        return PlantSample(
            self._k * self.dt, self._k, self.variant,
            z, th, zd, thd,
            ze1, ze5, zd1, zd5,
            i_f, i_b,
            self._u[0], self._u[1],
            f_f, f_b,
            c_f, c_b,
            lift, moment, self._q,
            bool(in_f), bool(in_b),
            sat_f, sat_b,
            abs(i_f) >= lim, abs(i_b) >= lim,
            self._rejected)
