"""
Loop margins per mode (heave, pitch) of every strategy, on the discrete loop the nodes run.

The loop is built from the same pieces as the running graph, all at the control period T:

* plant: the linear model of Eq. 20-22 (:func:`msbs_core.linearization.analytic_linear_model`
  at the set-point's equilibrium) discretised with a zero-order hold (``control.c2d``), the
  voltage command held over the period as the plant node does;
* sensor: ``latency_steps`` periods of delay on all four channels (the sensor reports the
  sample taken ``latency_samples`` samples before the newest, docs/sensor.md);
* controller, the kernels' equations in state-space form: per-end PID (Eq. 38/39, backward-
  Euler derivative on the measurement, forward-Euler integrator) or the geometric feature
  PIDs (Eq. 30-37, linearised pitch of the ends, differential allocation), each followed by the
  inner PI current loop on the measured current; or, for ``feedback_decoupling``, the latency-
  compensated steady-state Kalman filter followed by Eq. 27 with the nominal K_vn of Eq. 29.
  The model-based parts use the controller's parameters (possibly a mismatched copy).

The loop is broken at the plant input of one mode: an input applied in the mode's direction
(heave: front and rear together, pitch: front minus rear; ``MODE_DIRECTIONS``) and the signal
that returns there, with the other mode's loop closed. Two break points exist:

* ``'demand'``: the current-deviation demand, the output of the pid / geometric law and the
  input of its mode plant (current loop, coil, body, sensor); the loop the laws are designed
  on (docs/control.md). Not defined for ``feedback_decoupling`` (no current loop).
* ``'voltage'``: the coil voltage, the amplifier input, where the +-v_max saturation acts
  (the loop a describing-function analysis of the saturation needs), for every strategy.

The return ratio L(z) is returned with the negative-feedback convention of python-control
(closed loop L / (1 + L)); margins come from ``control.stability_margins`` (``control.margin``
is its first four outputs). Pure numpy/scipy/python-control, the current loop of the describing
function a compiled kernel (:func:`current_loop_response`, :mod:`msbs_core.jit`); no ROS.

    python -m msbs_core.control.margins [--params FILE] [--break-point demand|voltage|all]
"""

import argparse
import math
import sys
from typing import List, NamedTuple, Optional, Sequence, Tuple

import control
import numpy as np

from ..jit import kernel
from ..linearization import analytic_linear_model
from ..params import load_params, MsbsParams
from ..physics import pitch_from_ends
from . import STRATEGIES
from .estimator import load_augmented, measurement_matrix, SteadyStateKalman
from .feedback_decoupling import FeedbackDecouplingController
from .gains import ControllerGains, default_gains, PidGains

__all__ = [
    'BREAK_POINTS',
    'BodeData',
    'LoopMargins',
    'MODES',
    'MODE_DIRECTIONS',
    'MarginError',
    'ModeLoop',
    'SaturatedOscillation',
    'bode_data',
    'current_loop_describing_function',
    'current_loop_response',
    'controller_model',
    'current_loop_model',
    'decoupling_model',
    'default_break_point',
    'format_margins_table',
    'loop_margins',
    'main',
    'margins_table',
    'mode_loop',
    'outer_law_model',
    'pid_model',
    'pid_saturated_oscillation',
    'plant_model',
    'sensor_delay',
]

#: Modes of the vertical suspension.
MODES = ('heave', 'pitch')
#: Direction of each mode in [front, rear] plant-input coordinates.
MODE_DIRECTIONS = {'heave': (1.0, 1.0), 'pitch': (1.0, -1.0)}
#: Where a loop can be broken (module docstring).
BREAK_POINTS = ('demand', 'voltage')


class MarginError(ValueError):
    """An unknown strategy, mode or break point, or a break point the strategy lacks."""


def _check(strategy: str, mode: str, break_point: str):
    if strategy not in STRATEGIES:
        raise MarginError(f'unknown strategy {strategy!r}; valid: {", ".join(STRATEGIES)}')
    if mode not in MODES:
        raise MarginError(f'unknown mode {mode!r}; valid: {", ".join(MODES)}')
    if break_point not in BREAK_POINTS:
        raise MarginError(f'unknown break point {break_point!r}; valid: '
                          f'{", ".join(BREAK_POINTS)}')
    if strategy == 'feedback_decoupling' and break_point == 'demand':
        raise MarginError('feedback_decoupling outputs the voltage directly: it has no '
                          "current demand to break the loop at (use 'voltage')")


def default_break_point(strategy: str) -> str:
    """Return the output of the strategy's law: 'demand' (pid, geometric) or 'voltage'."""
    return 'voltage' if strategy == 'feedback_decoupling' else 'demand'


def _static(gain, dt) -> control.StateSpace:
    gain = np.atleast_2d(np.asarray(gain, dtype=float))
    return control.ss(np.zeros((0, 0)), np.zeros((0, gain.shape[1])),
                      np.zeros((gain.shape[0], 0)), gain, dt)


def plant_model(params: MsbsParams, *, setpoints: Tuple[float, float] = (0.0, 0.0)
                ) -> control.StateSpace:
    """
    Return the ZOH discretisation of the linear plant, voltages -> measured channels.

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters (control period ``params.timing.control_period``).
    setpoints : tuple of float
        End heights (front, rear) [m] of the operating point.

    Returns
    -------
    control.StateSpace
        Discrete, 6 states X_v (Eq. 17, deviations), inputs [u_vf, u_vb] [V], outputs
        [z_e1, z_e5, I_vf, I_vb] [m, m, A, A] (the sensor's channel order).

    """
    lin = analytic_linear_model(params, **_operating_point(params, setpoints))
    cont = control.ss(lin.A, lin.B, measurement_matrix(), np.zeros((4, 2)))
    return control.c2d(cont, params.timing.control_period, method='zoh')


def _operating_point(params: MsbsParams, setpoints):
    front, rear = (float(s) for s in setpoints)
    length = params.model.magnet_length
    return {'z_cm': 0.5 * (front + rear), 'pitch': float(pitch_from_ends(front, rear, length))}


def sensor_delay(latency_steps: int, dt: float, channels: int = 4) -> control.StateSpace:
    """
    Return a pure delay of ``latency_steps`` periods on ``channels`` channels.

    Parameters
    ----------
    latency_steps : int
        Delay d >= 0 [control periods]: output_k = input_{k-d}.
    dt : float
        Control period [s].
    channels : int
        Number of channels.

    """
    d = int(latency_steps)
    if d != latency_steps or d < 0:
        raise MarginError(f'latency_steps must be an integer >= 0, got {latency_steps!r}')
    if d == 0:
        return _static(np.eye(channels), dt)
    n = d * channels
    a = np.zeros((n, n))
    a[channels:, :-channels] = np.eye(n - channels)     # shift register, newest block first
    b = np.zeros((n, channels))
    b[:channels] = np.eye(channels)
    c = np.zeros((channels, n))
    c[:, -channels:] = np.eye(channels)
    return control.ss(a, b, c, np.zeros((channels, channels)), dt)


def pid_model(gains: PidGains, dt: float) -> control.StateSpace:
    """
    Return one discrete PID of :func:`msbs_core.control.pid.pid_step`, input y, output u.

    The error is e = r - y at a constant reference (deviations: r = 0), so the PID acts on
    -y; its derivative filter acts on y (Eq. 38/39 as implemented):
    D_k = (D_{k-1} - kd N (y_k - y_{k-1})) / (1 + N T), I_{k+1} = I_k + T ki e_k,
    u_k = kp e_k + I_k + D_k. States [I, D_{k-1}, y_{k-1}]; no limit is active.

    Parameters
    ----------
    gains : PidGains
        Gains of the channel.
    dt : float
        Control period T [s].

    """
    a_f = 1.0 / (1.0 + gains.n * dt)
    b_f = gains.kd * gains.n * a_f
    a = np.array([[1.0, 0.0, 0.0], [0.0, a_f, b_f], [0.0, 0.0, 0.0]])
    b = np.array([[-dt * gains.ki], [-b_f], [1.0]])
    c = np.array([[1.0, a_f, b_f]])
    d = np.array([[-gains.kp - b_f]])
    return control.ss(a, b, c, d, dt)


def _block_diag(systems: Sequence[control.StateSpace]) -> control.StateSpace:
    return control.append(*systems)


def outer_law_model(strategy: str, gains: ControllerGains, controller_params: MsbsParams, *,
                    setpoints: Tuple[float, float] = (0.0, 0.0)) -> control.StateSpace:
    """
    Return the pid or geometric law, measured end heights -> current-deviation demands.

    ``pid``: one PID per end (Eq. 38/39). ``geometric``: z_c = (z_1 + z_5) / 2 and
    theta = asin((z_1 - z_5) / L_per) (Eq. 33 as the exact inverse of Eq. 13, linearised at the
    set-point, :func:`~msbs_core.physics.pitch_from_ends`), a PID per
    feature (Eq. 35/36), allocation [u_cz + u_ctheta, u_cz - u_ctheta].

    Returns
    -------
    control.StateSpace
        Discrete, inputs [z_front, z_rear] [m] (deviations), outputs the current-deviation
        demands [front, rear] [A].

    """
    dt = controller_params.timing.control_period
    if strategy == 'pid':
        return _block_diag([pid_model(gains.pid, dt)] * 2)
    if strategy != 'geometric':
        raise MarginError(f'{strategy!r} has no current-demand law (pid, geometric)')
    length = controller_params.model.magnet_length
    slope = (float(setpoints[0]) - float(setpoints[1])) / length
    dtheta = 1.0 / (length * math.sqrt(1.0 - slope * slope))   # d asin(x / L) / dx
    features = _static([[0.5, 0.5], [dtheta, -dtheta]], dt)
    geo = gains.geometric
    pids = _block_diag([pid_model(geo.z_channel(), dt), pid_model(geo.theta_channel(), dt)])
    allocation = _static([[1.0, 1.0], [1.0, -1.0]], dt)
    return allocation * pids * features


def current_loop_model(gains: ControllerGains, controller_params: MsbsParams
                       ) -> control.StateSpace:
    """
    Return the PI current loops, [demand_front, demand_rear, I_front, I_rear] -> voltages.

    u = kp (I* - I) + X, X_{k+1} = X_k + T ki (I* - I), kp = L omega_c, ki = R omega_c from
    the controller's coil model (:class:`~msbs_core.control.current_loop.CurrentLoop`).
    """
    dt = controller_params.timing.control_period
    coils = controller_params.coils
    kp, ki = gains.current_loop.pi_gains([coils.inductance_front, coils.inductance_rear],
                                         [coils.resistance_front, coils.resistance_rear])
    pis = _block_diag([control.ss([[1.0]], [[dt * k_i]], [[1.0]], [[k_p]], dt)
                       for k_p, k_i in zip(kp, ki)])
    return pis * _static(np.hstack([np.eye(2), -np.eye(2)]), dt)


def decoupling_model(gains: ControllerGains, controller_params: MsbsParams, *,
                     estimator=None, setpoints: Tuple[float, float] = (0.0, 0.0),
                     references: bool = False) -> control.StateSpace:
    """
    Return the feedback-decoupling controller, measured channels -> voltages.

    The latency-compensated steady-state Kalman filter (:func:`kalman_update`: time update
    of the delayed estimate with u_{k-d-1}, correction with y_k, prediction over
    u_{k-d} .. u_{k-1}) feeding Eq. 27 with K_vn of Eq. 29 (:func:`decoupling_output`), the
    integrators of e advanced after the output; the filter's input history is the
    controller's own output. States [x_{k-d-1|k-1} (8: X_v and the load states of
    :func:`load_augmented`), u_{k-d-1} .. u_{k-1}, integral (2)].

    Parameters
    ----------
    gains : ControllerGains
        The nominal K_vn gains (``feedback_decoupling``).
    controller_params : MsbsParams
        The controller's model (linear model, Kalman filter, decoupling law).
    estimator : EstimatorSettings, optional
        The controller's Kalman settings (default ``EstimatorSettings()``).
    setpoints : tuple of float
        Target heights (front, rear) [m] of the operating point.
    references : bool
        Add the output references (deviations of the set-points) [m] as inputs 5 and 6.

    Returns
    -------
    control.StateSpace
        Discrete, inputs [z_front, z_rear, I_front, I_rear] (deviations) (and the two
        references), outputs the voltage deviations [front, rear] [V].

    """
    from .controller import EstimatorSettings
    settings = EstimatorSettings() if estimator is None else estimator
    dt = controller_params.timing.control_period
    lin = analytic_linear_model(controller_params, **_operating_point(controller_params,
                                                                      setpoints))
    kalman = SteadyStateKalman(
        lin.A, lin.B, x_op=lin.x_op, u_op=lin.u_op, dt=dt,
        position_std=settings.position_std, current_std=settings.current_std,
        acceleration_std=settings.acceleration_std,
        current_process_std=settings.current_process_std,
        latency_steps=settings.latency_steps, load_std=settings.load_std)
    model = (load_augmented(lin.A, lin.B, lin.C) if kalman.has_load
             else (lin.A, lin.B, lin.C))
    law = FeedbackDecouplingController(*model, gains=gains.feedback_decoupling, dt=dt)
    ad, bd, gain, cm = kalman.ad, kalman.bd, kalman.gain, kalman.cm
    maps, k_bar, f_bar = np.stack(law.law.derivative_maps), law.law.K_bar, law.law.F_bar
    ki, kp, kd, kdd = law.gains.ki, law.gains.kp, law.gains.kd, law.gains.kdd
    d = kalman.latency_steps
    n_u = 2 * (d + 1)
    n_x = kalman.n_states
    n = n_x + n_u + 2

    def step(state, inputs):
        y, r = inputs[:4], (inputs[4:] if references else np.zeros(2))
        xd, ring = state[:n_x], state[n_x:n_x + n_u].reshape(d + 1, 2)
        integral = state[n_x + n_u:]
        prior = ad @ xd + bd @ ring[0]
        xd_new = prior + gain @ (y - cm @ prior)
        x = xd_new
        for i in range(1, d + 1):
            x = ad @ x + bd @ ring[i]
        error = maps[:, 0] @ x - r
        v = -(ki * integral + kp * error + kd * (maps[:, 1] @ x) + kdd * (maps[:, 2] @ x))
        du = -k_bar @ x + f_bar @ v
        new_ring = np.vstack([ring[1:], du[None, :]])
        return np.concatenate([xd_new, new_ring.ravel(), integral + dt * error]), du

    return _linear_map_ss(step, n, 6 if references else 4, dt)


def _linear_map_ss(step, n_states, n_inputs, dt) -> control.StateSpace:
    """Return the state space of a linear step function (x, y) -> (x_next, u)."""
    eye_x, eye_y = np.eye(n_states), np.eye(n_inputs)
    zeros_x, zeros_y = np.zeros(n_states), np.zeros(n_inputs)
    cols_x = [step(eye_x[k], zeros_y) for k in range(n_states)]
    cols_y = [step(zeros_x, eye_y[k]) for k in range(n_inputs)]
    a = np.column_stack([c[0] for c in cols_x])
    c = np.column_stack([c[1] for c in cols_x])
    b = np.column_stack([c[0] for c in cols_y])
    d = np.column_stack([c[1] for c in cols_y])
    return control.ss(a, b, c, d, dt)


def controller_model(strategy: str, gains: ControllerGains, controller_params: MsbsParams,
                     *, estimator=None, setpoints: Tuple[float, float] = (0.0, 0.0)
                     ) -> control.StateSpace:
    """
    Return the whole controller of a strategy, measured channels -> voltages.

    Parameters
    ----------
    strategy : str
        One of :data:`msbs_core.control.STRATEGIES`.
    gains : ControllerGains
        All gains.
    controller_params : MsbsParams
        The controller's model.
    estimator : EstimatorSettings, optional
        Kalman settings (``feedback_decoupling`` only).
    setpoints : tuple of float
        Target heights (front, rear) [m].

    Returns
    -------
    control.StateSpace
        Discrete, inputs [z_front, z_rear, I_front, I_rear], outputs [u_vf, u_vb], all as
        deviations from the operating point [m, m, A, A] -> [V, V].

    """
    if strategy not in STRATEGIES:
        raise MarginError(f'unknown strategy {strategy!r}; valid: {", ".join(STRATEGIES)}')
    if strategy == 'feedback_decoupling':
        return decoupling_model(gains, controller_params, estimator=estimator,
                                setpoints=setpoints)
    dt = controller_params.timing.control_period
    outer = outer_law_model(strategy, gains, controller_params, setpoints=setpoints)
    return current_loop_model(gains, controller_params) * control.append(
        outer, _static(np.eye(2), dt))


class ModeLoop(NamedTuple):
    """One loop broken at the plant input of one mode."""

    strategy: str
    mode: str
    #: ``'demand'`` or ``'voltage'``.
    break_point: str
    #: Return ratio L(z), discrete SISO (closed loop L / (1 + L)).
    loop: control.StateSpace
    #: The closed loop of all modes (plant + sensor + controller), discrete, zero inputs.
    closed_loop: control.StateSpace


def _resolve(params, gains, controller_params, latency_steps, estimator):
    gains = default_gains() if gains is None else gains
    controller_params = params if controller_params is None else controller_params
    if latency_steps is None:
        from ..sensor import SensorParams
        latency_steps = SensorParams().latency_samples
    if estimator is None:
        from .controller import EstimatorSettings
        estimator = EstimatorSettings()
    return gains, controller_params, int(latency_steps), estimator


def mode_loop(params: MsbsParams, strategy: str, mode: str, *,
              gains: Optional[ControllerGains] = None,
              controller_params: Optional[MsbsParams] = None,
              break_point: Optional[str] = None, latency_steps: Optional[int] = None,
              estimator=None, setpoints: Tuple[float, float] = (0.0, 0.0)) -> ModeLoop:
    """
    Return the discrete loop of ``strategy`` broken at the plant input of ``mode``.

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters (control period, linear model).
    strategy : str
        ``'pid'``, ``'geometric'`` or ``'feedback_decoupling'``.
    mode : str
        ``'heave'`` or ``'pitch'``.
    gains : ControllerGains, optional
        Default :func:`~msbs_core.control.gains.default_gains`.
    controller_params : MsbsParams, optional
        The controller's model (default ``params``).
    break_point : str, optional
        ``'demand'`` or ``'voltage'``; default :func:`default_break_point`.
    latency_steps : int, optional
        Sensor latency [control periods]; default ``SensorParams().latency_samples``.
    estimator : EstimatorSettings, optional
        The controller's Kalman settings.
    setpoints : tuple of float
        Target heights (front, rear) [m].

    Returns
    -------
    ModeLoop

    Raises
    ------
    MarginError
        Unknown strategy, mode or break point, or ``'demand'`` for feedback_decoupling.

    """
    break_point = default_break_point(strategy) if break_point is None else break_point
    _check(strategy, mode, break_point)
    gains, controller_params, latency, estimator = _resolve(
        params, gains, controller_params, latency_steps, estimator)
    dt = params.timing.control_period
    if not math.isclose(controller_params.timing.control_period, dt, rel_tol=1e-12):
        raise MarginError('plant and controller must share the control period')
    measured = sensor_delay(latency, dt) * plant_model(params, setpoints=setpoints)
    if break_point == 'voltage':
        ctrl = controller_model(strategy, gains, controller_params, estimator=estimator,
                                setpoints=setpoints)
        forward = ctrl * measured                              # injected u -> returned u
    else:
        # the current loop closed through the plant and the sensor: demand -> measured
        current_feedback = np.zeros((4, 4))
        current_feedback[2:, 2:] = np.eye(2)                  # I_meas -> the loop's input
        inner = control.feedback(measured * current_loop_model(gains, controller_params),
                                 _static(current_feedback, dt), sign=1) * _static(
                                     np.vstack([np.eye(2), np.zeros((2, 2))]), dt)
        positions = _static(np.hstack([np.eye(2), np.zeros((2, 2))]), dt)
        forward = outer_law_model(strategy, gains, controller_params,
                                  setpoints=setpoints) * positions * inner
    closed = control.feedback(forward, _static(np.eye(2), dt), sign=1)
    directions = np.array([MODE_DIRECTIONS[m] for m in MODES]).T   # columns: modes
    to_modes = np.linalg.inv(directions)
    modal = _static(to_modes, dt) * forward * _static(directions, dt)
    i = MODES.index(mode)
    other = np.zeros((2, 2))
    other[1 - i, 1 - i] = 1.0
    broken = control.feedback(modal, _static(other, dt), sign=1)   # the other mode closed
    loop = -_siso(broken, i)
    return ModeLoop(strategy, mode, break_point, loop, closed)


def _siso(sys: control.StateSpace, i: int) -> control.StateSpace:
    return control.ss(sys.A, sys.B[:, [i]], sys.C[[i], :], sys.D[[i]][:, [i]], sys.dt)


class LoopMargins(NamedTuple):
    """Margins of one mode loop (:func:`loop_margins`)."""

    strategy: str
    mode: str
    break_point: str
    #: Gain margin [-] as ``control.margin`` returns it: the phase crossing nearest 0 dB
    #: (below 1 for a loop that a gain reduction destabilises); inf when none.
    gain_margin: float
    #: Phase margin [deg] at the gain crossover nearest -180 deg (``control.margin``).
    phase_margin: float
    #: Frequency of ``gain_margin`` (phase crossover) [rad/s].
    phase_crossover: float
    #: Frequency of ``phase_margin`` (gain crossover, abs(L) = 1) [rad/s].
    gain_crossover: float
    #: Smallest gain increase that destabilises [-] (inf when none).
    upper_gain_margin: float
    #: Largest gain reduction factor that destabilises [-] (0 when none).
    lower_gain_margin: float
    #: Stability margin: smallest distance of L from -1 [-].
    stability_margin: float
    #: Largest closed-loop eigenvalue modulus per step (all modes closed) [-].
    spectral_radius: float
    #: Frequency of that eigenvalue [Hz] (angle / (2 pi T)).
    dominant_frequency: float
    #: Its growth rate ln(abs(z)) / T [1/s] (> 0: unstable).
    growth_rate: float

    @property
    def gain_margin_db(self) -> float:
        """Return the gain margin in dB."""
        return _db(self.gain_margin)

    @property
    def stable(self) -> bool:
        """Return whether the closed loop is asymptotically stable."""
        return self.spectral_radius < 1.0


def _db(value: float) -> float:
    if value == 0.0:
        return -math.inf
    return 20.0 * math.log10(value) if math.isfinite(value) else math.inf


def _mode_pole(closed: control.StateSpace, mode: str, dt: float):
    """Return the dominant closed-loop eigenvalue of ``mode`` (largest modulus)."""
    ev, vec = np.linalg.eig(closed.A)
    rows = closed.C[:2]                      # the loop outputs [front, rear] at the break
    weights = rows @ vec
    d = np.array(MODE_DIRECTIONS[mode])
    share = np.abs(d @ weights) / np.maximum(np.sum(np.abs(weights), axis=0), 1e-300)
    candidates = np.flatnonzero(share > 0.5) if np.any(share > 0.5) else np.arange(ev.size)
    k = candidates[np.argmax(np.abs(ev[candidates]))]
    z = ev[k]
    return abs(z), abs(np.angle(z)) / (2.0 * math.pi * dt), math.log(abs(z)) / dt


def loop_margins(params: MsbsParams, strategy: str, mode: str, **kwargs) -> LoopMargins:
    """
    Return the margins of ``strategy`` in ``mode`` (keyword arguments of :func:`mode_loop`).

    Gain and phase margins and their frequencies are ``control.margin`` of the return ratio
    (its conventions: the gain margin nearest 0 dB, the phase margin smallest in magnitude);
    the upper / lower gain margins and the stability margin from
    ``control.stability_margins(..., returnall=True)``; the spectral radius, frequency and
    growth rate of the closed loop's dominant eigenvalue of that mode.
    """
    ml = mode_loop(params, strategy, mode, **kwargs)
    loop = _frd(ml.loop)
    gm, pm, _, wcg, wcp, _ = control.stability_margins(loop)       # = control.margin
    gms, _, sms, _, _, _ = control.stability_margins(loop, returnall=True)
    gms = np.asarray(gms, dtype=float)
    upper = float(np.min(gms[gms > 1.0])) if np.any(gms > 1.0) else math.inf
    lower = float(np.max(gms[gms < 1.0])) if np.any(gms < 1.0) else 0.0
    sm = float(np.min(sms)) if np.size(sms) else math.inf
    rho, freq, growth = _mode_pole(ml.closed_loop, mode, ml.loop.dt)
    return LoopMargins(strategy, mode, ml.break_point, float(gm), float(pm), float(wcg),
                       float(wcp), upper, lower, sm, float(rho), float(freq), float(growth))


#: Frequencies of the response the margins are read from: from FRD_LOW [rad/s] to 0.999
#: times the Nyquist frequency, FRD_POINTS log-spaced (crossings refined between them).
FRD_LOW = 0.01
FRD_POINTS = 6000


def _frd(loop: control.StateSpace) -> control.FRD:
    """
    Return the loop's exact response on a dense grid, interpolated between the points.

    ``control.margin`` on a discrete state space converts it to a transfer function (order
    of the whole loop, about 20 here), judges that ill-conditioned and falls back to a
    coarse default grid whose low-frequency crossings are spurious; the dense response of
    the state space itself gives the crossings to the interpolation accuracy.
    """
    omega = np.logspace(math.log10(FRD_LOW), math.log10(0.999 * math.pi / loop.dt),
                        FRD_POINTS)
    return control.FRD(loop, omega, smooth=True)


def margins_table(params: MsbsParams, *, strategies: Sequence[str] = STRATEGIES,
                  break_points: Optional[Sequence[str]] = None, **kwargs
                  ) -> List[LoopMargins]:
    """
    Return :func:`loop_margins` of every strategy and mode.

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters.
    strategies : sequence of str
        Strategies to analyse.
    break_points : sequence of str, optional
        Default: each strategy's :func:`default_break_point`; break points a strategy lacks
        are skipped.
    **kwargs
        Passed to :func:`mode_loop` (gains, controller_params, latency_steps, ...).

    """
    rows = []
    for strategy in strategies:
        points = [default_break_point(strategy)] if break_points is None else [
            b for b in break_points
            if not (strategy == 'feedback_decoupling' and b == 'demand')]
        for point in points:
            for mode in MODES:
                rows.append(loop_margins(params, strategy, mode, break_point=point,
                                         **kwargs))
    return rows


class BodeData(NamedTuple):
    """Frequency response of a loop."""

    #: Frequencies [rad/s], shape (n,), up to the Nyquist frequency.
    omega: np.ndarray
    #: abs(L) [-], shape (n,).
    magnitude: np.ndarray
    #: Phase of L [deg], unwrapped, shape (n,).
    phase_deg: np.ndarray


def bode_data(loop: control.StateSpace, omega=None, *, points: int = 800) -> BodeData:
    """
    Return the frequency response of a discrete loop (``control.frequency_response``).

    Parameters
    ----------
    loop : control.StateSpace
        Discrete SISO loop (``ModeLoop.loop``).
    omega : array_like, optional
        Frequencies [rad/s]; default ``points`` log-spaced from 1 rad/s to 0.999 times the
        Nyquist frequency.
    points : int
        Number of default frequencies.

    """
    if omega is None:
        nyquist = math.pi / loop.dt
        omega = np.logspace(0.0, math.log10(0.999 * nyquist), points)
    response = control.frequency_response(loop, np.asarray(omega, dtype=float))
    value = np.asarray(response.complex).reshape(-1)
    phase = np.degrees(np.unwrap(np.angle(value)))
    return BodeData(np.asarray(response.omega, dtype=float), np.abs(value), phase)


def format_margins_table(rows: Sequence[LoopMargins]) -> str:
    """
    Return a Markdown table of margins rows (the CLI's and the analysis report's).

    Columns: GM [dB] and its phase crossover [Hz], PM [deg] and its gain crossover [Hz]
    (``control.margin``), the upper GM [dB], and the closed loop's largest eigenvalue
    modulus per step with its frequency [Hz] and growth rate [1/s].
    """
    lines = ['| strategy | mode | broken at | GM [dB] | phase crossover [Hz] | PM [deg] | '
             'gain crossover [Hz] | upper GM [dB] | closed loop max abs(z) per step | '
             'its frequency [Hz] | growth [1/s] |',
             '|---|---|---|---|---|---|---|---|---|---|---|']

    def hz(w):
        return f'{w / (2 * math.pi):.1f}' if math.isfinite(w) else '-'

    def db(value):
        level = _db(value)
        return f'{level:.2f}' if math.isfinite(level) else ('inf' if level > 0 else '-inf')

    for r in rows:
        lines.append(
            f'| {r.strategy} | {r.mode} | {r.break_point} | {db(r.gain_margin)} | '
            f'{hz(r.phase_crossover)} | {r.phase_margin:.2f} | {hz(r.gain_crossover)} | '
            f'{db(r.upper_gain_margin)} | {r.spectral_radius:.5f} | '
            f'{r.dominant_frequency:.1f} | {r.growth_rate:.2f} |')
    return '\n'.join(lines)


def current_loop_describing_function(params: MsbsParams, gains: ControllerGains, amplitude,
                                     omega, *, controller_params: Optional[MsbsParams] = None,
                                     latency_steps: Optional[int] = None, periods: int = 12,
                                     kept: int = 4) -> complex:
    """
    Return the describing function of the saturating current loops in the pitch mode.

    The element between the per-end PID's unclipped output and the coil currents, run as
    the controller and plant do: demand deviation +-A sin(omega t) (front +, rear -) on the
    bias current, clipped to the PID's limits [-i_max - I_bias, i_max - I_bias]; PI current
    loop on the current measured ``latency_steps`` periods late, conditional integration,
    voltage clipped at +-v_max; coil L dI/dt = u - R I held over each period (exact), current
    clamped at +-i_max. Returned: the first harmonic of the differential current
    (I_f - I_r) / 2 over the last ``kept`` of ``periods`` periods, divided by A sin's
    (complex amplitude, so the phase is the lag behind the input).

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters (coil, limits, control period).
    gains : ControllerGains
        The current-loop bandwidth.
    amplitude : float
        A [A], > 0.
    omega : float
        Frequency [rad/s], > 0.
    controller_params : MsbsParams, optional
        The controller's coil model (default ``params``).
    latency_steps : int, optional
        Current-sensor latency [control periods]; default the sensor's.
    periods : int
        Periods simulated.
    kept : int
        Last periods the first harmonic is taken over (the start-up transient excluded).

    Returns
    -------
    complex
        N(A, omega) [-].

    """
    gains, cp, latency, _ = _resolve(params, gains, controller_params, latency_steps, None)
    dt = params.timing.control_period
    lin = analytic_linear_model(cp)
    coils = params.coils
    kp, ki = gains.current_loop.pi_gains([cp.coils.inductance_front, cp.coils.inductance_rear],
                                         [cp.coils.resistance_front, cp.coils.resistance_rear])
    resist = np.array([coils.resistance_front, coils.resistance_rear])
    induct = np.array([coils.inductance_front, coils.inductance_rear])
    ad = np.exp(-resist / induct * dt)
    bd = (1.0 - ad) / resist
    bias = np.asarray(lin.x_op)[[2, 5]]
    v_max, i_max = coils.v_max, coils.i_max
    n = int(round(periods * 2.0 * math.pi / omega / dt))
    t = np.arange(n) * dt
    drive = float(amplitude) * np.sin(omega * t)
    current = np.zeros((n, 2))
    for ch, sign in enumerate((1.0, -1.0)):
        current[:, ch] = current_loop_response(
            drive * sign, float(bias[ch]), latency,
            (float(-i_max - bias[ch]), float(i_max - bias[ch]), float(v_max), float(i_max)),
            (float(kp[ch]), float(ki[ch]), float(np.asarray(lin.u_op)[ch])),
            (float(ad[ch]), float(bd[ch])), float(dt))
    diff = 0.5 * (current[:, 0] - current[:, 1])
    keep = t >= t[-1] - kept * 2.0 * math.pi / omega
    first = 2.0 * np.mean(diff[keep] * np.exp(-1j * omega * t[keep]))
    return complex(first / (-1j * float(amplitude)))


@kernel
def current_loop_response(demand, bias, latency, limits, pi, coil, dt):
    """
    Return the coil current [A], shape (n,), of one saturating current loop under ``demand``.

    The loop of :func:`current_loop_describing_function` for one coil pair, step by step as
    the controller and plant run it: demand deviation clipped to [lo, hi] on the bias
    current; PI on the current measured ``latency`` periods late (the bias before the
    start), conditional integration; voltage clipped at +-v_max; coil held over each period
    (exact), current clamped at +-i_max. ``min``/``max`` are written out as Python's
    (the first argument unless the second is strictly beyond it), so that the compiled and
    the interpreted kernel give the same bits.

    Parameters
    ----------
    demand : ndarray, shape (n,)
        Demand deviation per step [A] (before the clip).
    bias : float
        Bias current, the operating point [A].
    latency : int
        Current-sensor latency [control periods], >= 0.
    limits : tuple of float
        (lo, hi) of the demand deviation [A], v_max [V], i_max [A].
    pi : tuple of float
        kp [V/A], ki [V/(A s)], the integral's initial value (the operating voltage) [V].
    coil : tuple of float
        (a_d, b_d) of the coil over one period: I+ = a_d I + b_d u [-, A/V].
    dt : float
        Control period [s].

    """
    lo, hi, v_max, i_max = limits
    kp, ki, integral = pi
    ad, bd = coil
    n = demand.shape[0]
    current = np.empty(n)
    i = bias
    for k in range(n):
        current[k] = i
        measured = current[k - latency] if k >= latency else bias
        demanded = demand[k]
        if lo > demanded:
            demanded = lo
        if demanded > hi:
            demanded = hi
        error = bias + demanded - measured
        u = kp * error + integral
        out = u
        if -v_max > out:
            out = -v_max
        if out > v_max:
            out = v_max
        step = dt * ki * error
        if out != u and ((u > v_max and step > 0.0) or (u < -v_max and step < 0.0)):
            step = 0.0
        integral += step
        i = ad * i + bd * out
        if -i_max > i:
            i = -i_max
        if i > i_max:
            i = i_max
    return current


class SaturatedOscillation(NamedTuple):
    """Describing-function prediction of the pid pitch-mode limit cycle."""

    #: Predicted frequency [Hz]: the phase balance at the given current amplitude.
    frequency: float
    #: Differential current amplitude it was evaluated at [A].
    current_amplitude: float
    #: The PID output amplitude A of the describing function there [A].
    demand_amplitude: float
    #: Phase of the describing function there [deg] (the saturated current loop's lag).
    lag_deg: float
    #: Gain of the loop with the describing function there [-] (1 for an exact balance).
    loop_gain: float
    #: The phase balance at small amplitude (linear current loop) [Hz].
    small_signal_frequency: float


def pid_saturated_oscillation(params: MsbsParams, current_amplitude: float, *,
                              gains: Optional[ControllerGains] = None,
                              controller_params: Optional[MsbsParams] = None,
                              latency_steps: Optional[int] = None,
                              band: Tuple[float, float] = (10.0, 100.0)
                              ) -> SaturatedOscillation:
    """
    Return the describing-function frequency of the pid pitch-mode oscillation.

    Loop broken at the per-end PID's output in the pitch mode: the linear part is the PID
    (Eq. 38/39 as discretised) on the pitch mode d = (z_1 - z_5) / 2 of the body,
    d'' = a_d d + b_d I_diff (Eq. 20/21), seen ``latency_steps`` periods late; the
    nonlinear part is :func:`current_loop_describing_function`. A sustained oscillation
    needs G(j omega) N(A, omega) = 1 (the returned demand equals the injected one). Its
    phase condition gives, for every amplitude A, a frequency; the saturated current loop's
    lag grows with A and lowers it from the linear phase crossover (72 Hz at the defaults)
    towards the measured limit cycle. The gain condition depends on the nonlinear force law
    and the heave offset the oscillation rectifies, which the linear body lacks, so the
    amplitude is taken from the measurement: the frequency returned is the phase balance
    where the describing function's differential current amplitude equals
    ``current_amplitude``.

    Parameters
    ----------
    params : MsbsParams
        The plant's parameters.
    current_amplitude : float
        Measured amplitude of (I_f - I_r) / 2 at the oscillation frequency [A].
    gains, controller_params, latency_steps
        As in :func:`mode_loop`.
    band : tuple of float
        Frequencies searched [Hz].

    Returns
    -------
    SaturatedOscillation

    """
    gains, cp, latency, _ = _resolve(params, gains, controller_params, latency_steps, None)
    dt = params.timing.control_period
    lin = analytic_linear_model(params)
    b_d, a_d = lin.A[1, 2] - lin.A[1, 5], lin.A[1, 0] - lin.A[1, 3]
    pid = gains.pid

    def linear(w):
        z = np.exp(1j * w * dt)
        law = pid.kp + pid.ki * dt / (z - 1.0) + pid.kd * pid.n * (z - 1.0) / (
            (1.0 + pid.n * dt) * z - 1.0)
        return -law * b_d / ((1j * w) ** 2 - a_d) * z ** (-latency)

    def balance(amp):
        """Return (frequency [Hz], N) of the phase balance at amplitude amp, or None."""
        freqs = np.linspace(band[0], band[1], 46)
        values = [linear(2 * math.pi * f) * current_loop_describing_function(
            params, gains, amp, 2 * math.pi * f, controller_params=cp,
            latency_steps=latency) for f in freqs]
        imag = np.imag(values)
        for k in range(len(freqs) - 1):
            if np.real(values[k]) > 0.0 and np.sign(imag[k]) != np.sign(imag[k + 1]):
                f = freqs[k] + (freqs[k + 1] - freqs[k]) * imag[k] / (imag[k] - imag[k + 1])
                w = 2 * math.pi * f
                n_df = current_loop_describing_function(
                    params, gains, amp, w, controller_params=cp, latency_steps=latency)
                return f, n_df, abs(linear(w) * n_df)
        return None

    small_amplitude = 1e-3 * params.coils.i_max
    small = balance(small_amplitude)
    if small is not None and abs(small[1]) * small_amplitude >= current_amplitude:
        f, n_df, gain = small                    # below the limits: the linear balance
        return SaturatedOscillation(float(f), float(current_amplitude), small_amplitude,
                                    float(np.degrees(np.angle(n_df))), float(gain),
                                    float(f))
    lo, hi = max(0.5 * float(current_amplitude), small_amplitude), 4.0 * params.coils.i_max
    f_hi = balance(hi)
    if f_hi is None or abs(f_hi[1]) * hi < current_amplitude:
        raise MarginError(f'no phase balance reaches a current amplitude of '
                          f'{current_amplitude!r} A')
    for _ in range(30):                          # bisection on the current amplitude
        mid = math.sqrt(lo * hi)
        found = balance(mid)
        if found is not None and abs(found[1]) * mid >= current_amplitude:
            hi, f_hi = mid, found
        else:
            lo = mid
        if hi / lo < 1.01:
            break
    f, n_df, gain = f_hi
    return SaturatedOscillation(float(f), float(current_amplitude), float(hi),
                                float(np.degrees(np.angle(n_df))), float(gain),
                                float(small[0]) if small else math.nan)


def main(argv=None) -> int:
    """Print the margins table (``python -m msbs_core.control.margins``)."""
    parser = argparse.ArgumentParser(prog='python -m msbs_core.control.margins',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--params', help='msbs_core parameter YAML (default: the package\'s)')
    parser.add_argument('--break-point', choices=BREAK_POINTS + ('law', 'all'), default='all',
                        help="'law': each strategy's law output; 'all': both break points")
    args = parser.parse_args(argv)
    params = load_params(args.params)
    points = {'law': None, 'all': BREAK_POINTS}.get(args.break_point, (args.break_point,))
    print(format_margins_table(margins_table(params, break_points=points)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
