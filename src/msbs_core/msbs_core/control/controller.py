"""
Controller facade: one object that runs the active strategy, switches bumplessly, fails safe.

Per control step :meth:`Controller.update` takes the sensor reading of that step and returns
the coil voltages for the next control period with everything the status message reports.
Chains (``docs/control.md``):

* ``pid``: measured end heights -> one filtered PID per end (Eq. 38/39) -> current-deviation
  demand + equilibrium bias current -> PI current loop on the measured current -> voltage.
  With ``PidGains.output == 'voltage'`` (the paper's linear simulation) the PID output is the
  coil-voltage deviation from the operating point instead, without the current loop.
* ``geometric``: measured end heights -> z_c, theta (Eq. 32/33) -> PID per feature
  (Eq. 35/36) -> differential allocation -> the same current loop -> voltage.
* ``feedback_decoupling``: Kalman estimate of X_v -> Eq. 27 with the nominal K_vn -> voltage.

The estimator runs under every strategy (status, dropouts, bumpless transfer). A channel
flagged invalid or non-finite, or physically impossible (beyond twice the stop travel or twice
the current limit), is replaced by the estimator's prediction; with the caller's clock, a
measurement stamped more than ``max_measurement_age`` in the future is invalid as a whole. If
no valid pair of positions has arrived for longer than ``max_measurement_age`` (or the caller's
clock says the measurement itself is older than that), the controller is in its fail-safe: it
outputs the equilibrium bias voltage u_op = R I_bias of its model (zero current-deviation
demand, no feedback on stale data) and flags it; when fresh measurements return, the active
strategy restarts bumplessly from that voltage. A non-finite voltage is never output.
"""

import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from ..equilibrium import NoEquilibriumError
from ..jit import kernel
from ..linearization import analytic_linear_model
from ..params import MsbsParams
from ..physics import pitch_from_ends
from . import STRATEGIES
from .current_loop import CurrentLoop
from .estimator import (kalman_push_input, kalman_update, load_augmented, LOAD_STATES,
                        SteadyStateKalman)
from .feedback_decoupling import decoupling_step, FeedbackDecouplingController
from .gains import ControllerGains, default_gains, DecouplingGains, GainError
from .geometric import geometric_features, geometric_step, GeometricController
from .pid import OUT_VOLTAGE, Pid, pid_step

__all__ = [
    'ControlOutput',
    'Controller',
    'ControllerArrays',
    'ControllerConfig',
    'ControllerParts',
    'ControllerStepError',
    'CONTROLLER_STATE',
    'EstimatorSettings',
    'Measurement',
    'SetpointError',
    'StepOutput',
    'SwitchRecord',
    'CAPTURE_BAND',
    'CAPTURE_MAX_TIME',
    'CAPTURE_MIN_TIME',
    'CAPTURE_RATE',
    'LOAD_OBSERVER_TIME',
    'LOAD_STD',
    'REABSORB_TIME',
    'SWITCH_BRAKE',
    'SWITCH_MAX_DELAY',
    'SWITCH_QUIET_CURRENT',
    'SWITCH_QUIET_RATE',
    'SWITCH_RATE_LIMIT',
    'TRANSFER_INTEGRAL_LIMIT',
    'UnknownStrategyError',
    'controller_step',
    'load_observer_step',
    'measurement_age',
    'run_strategy',
    'step_output',
]

#: Transfer at a strategy switch (docs/control.md, "Switching"): the incoming law starts
#: from the measured state, its integrators holding the load estimated by the load observer;
#: of the difference between the outgoing command and that start, at most
#: TRANSFER_INTEGRAL_LIMIT per channel [A of current demand; R_model * it in volts for
#: feedback_decoupling and the current loop] is absorbed to make the switch exact (at a
#: steady state the difference is below it and the switch is bumpless), the rest is dropped.
#: Nothing of an outgoing law's instantaneous command (an extreme of the pid limit cycle) is
#: inherited.
TRANSFER_INTEGRAL_LIMIT = 0.1
#: Switch instant (docs/control.md, "Switching"): a requested switch applies at once from a
#: quiet state (pitch rate within SWITCH_QUIET_RATE [rad/s], front-minus-rear current
#: within SWITCH_QUIET_CURRENT [A]); otherwise it waits until the coil currents brake the
#: pitch motion (pitch rate times front-minus-rear current below -SWITCH_BRAKE [rad A/s])
#: while the pitch rate is within SWITCH_RATE_LIMIT [rad/s], at most SWITCH_MAX_DELAY [s]
#: (a little over half a period of the pid limit cycle). Measured out of the pid limit
#: cycle: the currents cannot reverse faster than V_max / L, so a switch while they push the
#: motion on, or at a turning point where they accelerate it back, lets the pitch run to
#: 0.57 deg; one while they brake it stops near the present extreme.
SWITCH_QUIET_RATE = 0.05
SWITCH_QUIET_CURRENT = 2.0
SWITCH_BRAKE = 3.0
SWITCH_RATE_LIMIT = 0.6
SWITCH_MAX_DELAY = 0.02
#: Staged switch into feedback_decoupling (docs/control.md, "Switching"): out of a state that
#: is not settled (an end farther than CAPTURE_BAND [m] from its setpoint or moving faster
#: than CAPTURE_RATE [m/s]) geometric captures the model first and hands over once it is
#: settled, at least CAPTURE_MIN_TIME [s] after the capture (three load-observer time
#: constants) and at most CAPTURE_MAX_TIME [s]. The decoupling law's integral pole is slow
#: (2 rad/s) and its triple pole at 60 rad/s cannot stop the limit cycle's motion before
#: the pitch passes 0.57 deg; started from a settled state it is exact.
CAPTURE_BAND = 5e-5
CAPTURE_RATE = 5e-3
CAPTURE_MIN_TIME = 0.15
CAPTURE_MAX_TIME = 0.5
#: Second transfer of a switch into geometric out of a state that is not settled
#: (docs/control.md, "Switching"): REABSORB_TIME [s] after the switch, five time constants of
#: the placed pair (1 / (0.9 * 120 rad/s) = 9.3 ms), the integrators are set again to the
#: load of the Kalman filter's load states minus what they will gather while the rest of the
#: transient decays. At the switch the linear prediction of that transient misses what the
#: saturated capture (currents slewing at V_max / L) gathers, which the 6 rad/s integral
#: pole would otherwise take 0.3 s to remove.
REABSORB_TIME = 0.05
#: Time constant of the load observer [s]: first-order low-pass of the estimated state, from
#: which the load (the current deviation that holds the model at its setpoints) follows.
LOAD_OBSERVER_TIME = 0.05
#: Process noise of the Kalman filter's load states (docs/control.md, "Load estimate"):
#: random-walk increment of each end's load acceleration per control period [m/s^2].
LOAD_STD = 0.02


#: Strategy codes of the kernels: the index in :data:`msbs_core.control.STRATEGIES`.
PID, FEEDBACK_DECOUPLING, GEOMETRIC = (STRATEGIES.index(name) for name in
                                       ('pid', 'feedback_decoupling', 'geometric'))


class ControllerConfig(NamedTuple):
    """
    Configuration of the controller kernels (SI units; pairs are [front, rear]).

    The arrays are updated in place when the model is re-linearised (new setpoints).
    """

    #: Control period [s].
    dt: float
    #: Amplifier voltage limit [V].
    v_max: float
    #: Load observer low-pass gain per step, 1 - exp(-dt / LOAD_OBSERVER_TIME) [-].
    load_gain: float
    #: Fail-safe threshold on the age of the last valid positions [s].
    max_age: float
    #: Bound on |reading| per channel [m, m, A, A], shape (4,).
    plausible: np.ndarray
    #: Operating-point voltages [V], shape (2,).
    u_op: np.ndarray
    #: Bias currents [A], shape (2,).
    bias: np.ndarray
    #: Target end heights [m], shape (2,).
    setpoint: np.ndarray
    #: Setpoints as deviations from the operating point [m], shape (2,).
    r_dev: np.ndarray


#: The controller kernels' state record (``numpy.record`` of this dtype, updated in place).
CONTROLLER_STATE = np.dtype([
    ('t_valid', np.float64),        # time of the last valid pair of positions [s] (NaN: none)
    ('failsafe', np.bool_),         # the fail-safe output is active
    ('needs_init', np.bool_),       # the strategy restarts from the measured state next step
    ('pending', np.bool_),          # a switch or its transfer is under way: general path
    ('strategy', np.int64),         # active strategy code (index in STRATEGIES)
    ('invalid', np.int64),          # steps with an unused channel
    ('stale', np.int64),            # stale steps
    ('last_voltage', np.float64, (2,)),   # last voltage output [V]
    ('load_lp', np.float64, (6,)),  # load observer: low-passed estimated X_v deviation
])


class ControllerParts(NamedTuple):
    """The components' arrays: :attr:`SteadyStateKalman.arrays`, :attr:`Pid.arrays` ..."""

    estimator: tuple
    pid: tuple
    geometric: tuple
    current_loop: tuple
    decoupling: tuple


class ControllerArrays(NamedTuple):
    """What the kernels need of a :class:`Controller` (:attr:`Controller.arrays`)."""

    cfg: ControllerConfig
    state: np.record
    parts: ControllerParts


class Measurement(NamedTuple):
    """One measurement as :func:`controller_step` takes it."""

    #: Stamp [s].
    t: float
    #: The caller's clock [s], NaN for none.
    now: float
    #: Readings [z_front, z_rear, I_front, I_rear] [m, m, A, A], shape (4,).
    y: np.ndarray
    #: Their validity flags, bool (4,).
    valid: np.ndarray
    #: Control periods since the previous step (>= 1).
    gap: int


class StepOutput(NamedTuple):
    """Arrays the controller kernels write (one step)."""

    #: Voltage [V], (2,).
    voltage: np.ndarray
    #: Total current demand [A] (NaN under feedback_decoupling, voltage-output pid), (2,).
    demand: np.ndarray
    #: The voltage was clipped at +-v_max, bool (2,).
    saturated: np.ndarray
    #: Errors in the strategy's coordinates, (2,).
    errors: np.ndarray
    #: Channels used, bool (4,).
    used: np.ndarray


def step_output() -> StepOutput:
    """Return fresh (uninitialised) :class:`StepOutput` arrays."""
    return StepOutput(np.empty(2), np.empty(2), np.empty(2, dtype=bool), np.empty(2),
                      np.empty(4, dtype=bool))


@kernel(inline=True)
def load_observer_step(cfg, state, x_dev):
    """Advance the load observer's low-pass of the estimated state deviation, in place."""
    gain = cfg.load_gain
    lp = state.load_lp
    for c in range(6):
        lp[c] = lp[c] + gain * (x_dev[c] - lp[c])


@kernel(inline=True)
def run_strategy(strategy, cfg, parts, z, i, x_dev, out):
    """
    Advance the strategy ``strategy`` (a code) one step in place; write its outputs.

    Parameters
    ----------
    strategy : int
        :data:`PID`, :data:`FEEDBACK_DECOUPLING` or :data:`GEOMETRIC`.
    cfg : ControllerConfig
        Configuration.
    parts : ControllerParts
        The components' arrays.
    z, i : ndarray, shape (2,)
        End heights [m] and currents [A] used (measured, or estimated where invalid).
    x_dev : ndarray, shape (6,)
        Estimated X_v deviation.
    out : StepOutput
        Written: ``voltage``, ``demand``, ``saturated``, ``errors`` (``used`` untouched).

    """
    dt = cfg.dt
    voltage = out.voltage
    demand = out.demand
    saturated = out.saturated
    errors = out.errors
    pid = parts.pid
    geometric = parts.geometric
    current_loop = parts.current_loop
    if strategy == FEEDBACK_DECOUPLING:
        decoupling_step(parts.decoupling, cfg, x_dev, cfg.r_dev, out)
        demand[:] = np.nan
        return
    setpoint = cfg.setpoint
    demand_dev = np.empty(2)
    unclipped = np.empty(2)
    clipped = np.empty(2, dtype=np.bool_)
    voltage_output = False
    if strategy == PID:
        pid_step(pid, dt, setpoint - z, z, demand_dev, unclipped, clipped)   # Eq. 38/39 per end
        errors[:] = z - setpoint
        voltage_output = pid.cfg.output[0] == OUT_VOLTAGE
    else:
        features = np.empty(2)
        feature_demand = np.empty(2)
        geometric_step(geometric, dt, z, setpoint, demand_dev, feature_demand, errors,
                       features)                                       # Eq. 30-37
    if voltage_output:              # Eq. 38/39 with u the coil voltage: no current loop
        v_max = cfg.v_max
        for c in range(2):
            v = cfg.u_op[c] + demand_dev[c]
            voltage[c] = min(max(v, -v_max), v_max)
            saturated[c] = clipped[c] or voltage[c] != v     # the PID's limit is +-v_max
        demand[:] = np.nan
        return
    for c in range(2):
        demand[c] = cfg.bias[c] + demand_dev[c]
    pid_step(current_loop, dt, demand - i, np.zeros(2), voltage, unclipped, saturated)


@kernel(inline=True)
def measurement_age(cfg, state, meas, ok):
    """
    Judge a measurement: write the channels fit for use, return (t_valid, age) [s].

    A channel is fit when flagged valid and physically plausible (|reading| within the
    ``cfg.plausible`` bound; NaN is not); none is when, with the caller's clock ``now`` (NaN
    for none), the stamp ``t`` lies more than ``max_measurement_age`` in the future. ``t_valid``
    is the time of the last valid pair of positions including this one, ``age`` how old the
    positions are, or the measurement itself by the caller's clock if that is more; the step
    is stale when ``age`` exceeds ``max_measurement_age``. Nothing is stored: the caller
    writes ``t_valid`` to ``state.t_valid`` when it uses the step.
    """
    t = meas.t
    now = meas.now
    y = meas.y
    max_age = cfg.max_age
    future = np.isfinite(now) and t - now > max_age      # stamped in the future
    for c in range(4):
        ok[c] = meas.valid[c] and abs(y[c]) <= cfg.plausible[c] and not future
    t_valid = state.t_valid
    if np.isnan(t_valid):
        t_valid = t
    if ok[0] and ok[1] and np.isfinite(y[0]) and np.isfinite(y[1]):
        t_valid = t
    age = t - t_valid
    if np.isfinite(now):
        age = max(age, now - t)
    return t_valid, age


@kernel(inline=True)
def controller_step(cfg, state, parts, meas, out):
    """
    One control step on fresh data, in place; return 1 (nothing changed) when it is not one.

    The step is the whole of :meth:`Controller.update` for a measurement that is not stale
    while the active strategy needs no bumpless restart (and no switch is pending, which the
    caller checks): plausibility and validity of the readings, the Kalman update, the
    strategy with measured (or, where invalid, estimated) inputs, the finite-output guard and
    the input history. Otherwise it returns 1 before changing anything and the caller runs
    the general path.

    Parameters
    ----------
    cfg : ControllerConfig
        Configuration.
    state : numpy.record
        State (:data:`CONTROLLER_STATE`; ``state.strategy`` the active strategy's code).
    parts : ControllerParts
        The components' arrays.
    meas : Measurement
        The measurement.
    out : StepOutput
        Written: as in :func:`run_strategy`, and ``used``, the channels used.

    Returns
    -------
    int
        0 when the step was done, 1 when the caller must run the general path.

    """
    ok = np.empty(4, dtype=np.bool_)
    t_valid, age = measurement_age(cfg, state, meas, ok)
    if age > cfg.max_age or state.needs_init or state.pending:
        return 1
    state.t_valid = t_valid
    estimator = parts.estimator
    y = meas.y
    used = out.used
    kalman_update(estimator, y, ok, meas.gap, used)
    if not (used[0] and used[1] and used[2] and used[3]):
        state.invalid += 1
    x_op = estimator.x_op
    x = estimator.x
    load_observer_step(cfg, state, x)
    z_use = np.empty(2)
    i_use = np.empty(2)
    for c in range(2):
        z_use[c] = y[c] if used[c] else x_op[3 * c] + x[3 * c]
        i_use[c] = y[2 + c] if used[2 + c] else x_op[2 + 3 * c] + x[2 + 3 * c]
    run_strategy(state.strategy, cfg, parts, z_use, i_use, x, out)
    voltage = out.voltage
    if np.isfinite(voltage[0]) and np.isfinite(voltage[1]):
        state.failsafe = False
    else:                                   # never output a non-finite voltage
        for c in range(2):
            voltage[c] = min(max(cfg.u_op[c], -cfg.v_max), cfg.v_max)
        out.demand[:] = np.nan
        out.saturated[:] = False
        out.errors[:] = np.nan
        state.failsafe = True
        state.needs_init = True
    state.last_voltage[0] = voltage[0]
    state.last_voltage[1] = voltage[1]
    kalman_push_input(estimator.inputs, estimator.ring, cfg.u_op, voltage[0], voltage[1])
    return 0


class UnknownStrategyError(ValueError):
    """The strategy name is not one of :data:`msbs_core.control.STRATEGIES`."""


class SetpointError(ValueError):
    """A setpoint is non-finite or has no equilibrium in the controller's model."""


class ControllerStepError(ValueError):
    """A step index went backwards."""


class EstimatorSettings(NamedTuple):
    """Kalman filter settings (see :class:`~msbs_core.control.estimator.SteadyStateKalman`)."""

    position_std: float = 5.0e-6
    current_std: float = 0.01
    acceleration_std: float = 0.5
    current_process_std: float = 2.0e-3
    latency_steps: int = 1
    #: Random-walk increment of the load states per step [m/s^2] (:func:`load_augmented`);
    #: 0: no load states (the paper's 6-state model).
    load_std: float = LOAD_STD


class SwitchRecord(NamedTuple):
    """One strategy switch."""

    #: Time given to :meth:`Controller.switch` [s].
    t: float
    from_strategy: str
    to_strategy: str
    #: Step at which the incoming strategy produced its first command.
    step: int
    #: Incoming minus outgoing command on the same measurement [V], shape (2,).
    voltage_jump: np.ndarray


class ControlOutput(NamedTuple):
    """Everything one control step produces (the command and the status message fields)."""

    step: int
    t: float
    strategy: str
    #: Coil-pair voltages [front, rear] after limits [V], always finite.
    voltage: np.ndarray
    #: Total current demands to the current loop [A]; NaN under feedback_decoupling.
    current_demand: np.ndarray
    #: The strategy's voltage exceeded +-v_max and was clipped, [front, rear].
    voltage_saturated: np.ndarray
    failsafe_active: bool
    #: Every channel of this step's measurement was valid and used.
    measurement_valid: bool
    #: Channels used [z_front, z_rear, I_front, I_rear].
    channels_used: np.ndarray
    invalid_measurements: int
    stale_measurements: int
    error_names: Tuple[str, ...]
    #: Errors, measured minus reference, in the strategy's coordinates.
    errors: np.ndarray
    error_units: Tuple[str, ...]
    #: Estimated X_v (Eq. 17), shape (6,).
    state_estimate: np.ndarray
    z_cm_estimate: float
    pitch_estimate: float
    previous_strategy: str
    #: Time of the last switch [s] (0 if none).
    last_switch_time: float
    switch_count: int


_ERRORS = {
    'pid': (('e_front', 'e_rear'), ('m', 'm')),
    'geometric': (('e_zc', 'e_theta'), ('m', 'rad')),
    'feedback_decoupling': (('e_front', 'e_rear'), ('m', 'm')),
}


class Controller:
    """
    The suspension controller with strategy switching and fail-safe.

    Parameters
    ----------
    params : MsbsParams
        The controller's model parameters (the plant's, or a deliberately mismatched copy
        from :meth:`MsbsParams.mismatched`). Every model-based part uses them: bias
        currents, current-loop gains, decoupling law, estimator.
    strategy : str
        Initial strategy, one of :data:`msbs_core.control.STRATEGIES`.
    gains : ControllerGains, optional
        Default :func:`~msbs_core.control.gains.default_gains`.
    setpoints : tuple of float
        Target heights (front, rear) [m].
    max_measurement_age : float
        Fail-safe threshold on the age of the last valid positions [s], > 0.
    estimator : EstimatorSettings, optional
        Kalman filter settings.

    """

    def __init__(self, params: MsbsParams, *, strategy: str = 'pid',
                 gains: Optional[ControllerGains] = None,
                 setpoints: Tuple[float, float] = (0.0, 0.0),
                 max_measurement_age: float = 0.005,
                 estimator: Optional[EstimatorSettings] = None):
        """Build every strategy from the model and start at its equilibrium."""
        self._check_strategy(strategy)
        self.params = params
        self.dt = float(params.timing.control_period)
        self.v_max = float(params.coils.v_max)
        self.i_max = float(params.coils.i_max)
        self.length = float(params.model.magnet_length)
        self.gains = default_gains() if gains is None else gains
        self.estimator_settings = EstimatorSettings() if estimator is None else estimator
        self.set_max_measurement_age(max_measurement_age)
        # a reading beyond twice the stop travel or twice the current limit is physically
        # impossible (a corrupt message): flagged invalid like a NaN, never fed to the filter
        travel = 2.0 * max(abs(params.stops.z_min), abs(params.stops.z_max))
        self._cfg = ControllerConfig(
            dt=self.dt, v_max=self.v_max, load_gain=-math.expm1(-self.dt / LOAD_OBSERVER_TIME),
            max_age=self.max_measurement_age,
            plausible=np.array([travel, travel, 2.0 * self.i_max, 2.0 * self.i_max]),
            u_op=np.zeros(2), bias=np.zeros(2), setpoint=np.zeros(2), r_dev=np.zeros(2))
        self._state = np.rec.array(np.zeros(1, dtype=CONTROLLER_STATE))[0]
        self._state.t_valid = np.nan
        self._strategy = strategy
        self._previous = ''
        self._switch_time = 0.0
        self._switches = []
        self._pending = None
        self._staged = None
        self._reabsorb = None
        self._last_step = None
        self._last_output = None
        self.current_loop = CurrentLoop(
            self.gains.current_loop, dt=self.dt,
            inductance=[params.coils.inductance_front, params.coils.inductance_rear],
            resistance=[params.coils.resistance_front, params.coils.resistance_rear],
            v_max=self.v_max)
        self._build_model(setpoints)
        self._state.last_voltage[:] = self.u_op
        self.current_loop.initialise(voltage=self.u_op, demand=self.bias, current=self.bias)

    # ------------------------------------------------------------------ model
    def _build_model(self, setpoints):
        front, rear = (float(v) for v in setpoints)
        if not (math.isfinite(front) and math.isfinite(rear)):
            raise SetpointError(f'setpoints must be finite, got {(front, rear)}')
        ratio = (front - rear) / self.length
        if abs(ratio) >= 1.0:
            raise SetpointError(f'setpoints {(front, rear)} imply an impossible pitch')
        z_cm = 0.5 * (front + rear)
        pitch = float(pitch_from_ends(front, rear, self.length))         # inverse of Eq. 13
        try:
            lin = analytic_linear_model(self.params, z_cm=z_cm, pitch=pitch)
        except NoEquilibriumError as error:
            raise SetpointError(f'no equilibrium at setpoints {(front, rear)}: {error}') \
                from None
        old_estimator = getattr(self, 'estimator', None)
        self.setpoints = np.array([front, rear])
        self.linear_model = lin
        self.x_op = np.asarray(lin.x_op, dtype=float)
        self.u_op = np.asarray(lin.u_op, dtype=float)
        self.bias = self.x_op[[2, 5]].copy()
        self.r_dev = self.setpoints - self.x_op[[0, 3]]
        self._cfg.u_op[:] = self.u_op
        self._cfg.bias[:] = self.bias
        self._cfg.setpoint[:] = self.setpoints
        self._cfg.r_dev[:] = self.r_dev
        lo = -self.i_max - self.bias
        hi = self.i_max - self.bias
        if hasattr(self, 'pid'):
            self.pid.set_limits(*self._pid_limits())
            self.geometric.set_limits(lo, hi)
            fd_integral = self.decoupling.integral
        else:
            self.pid = Pid([self.gains.pid] * 2, dt=self.dt, output_min=lo, output_max=hi)
            self.pid.set_limits(*self._pid_limits())
            self.geometric = GeometricController(
                self.gains.geometric, magnet_length=self.length, dt=self.dt,
                deviation_min=lo, deviation_max=hi)
            fd_integral = None
        s = self.estimator_settings
        model = (lin.A, lin.B, lin.C)
        if s.load_std > 0.0:
            model = load_augmented(*model)
        self.decoupling = FeedbackDecouplingController(      # Eq. 24-27 (with the load states)
            *model, gains=self.gains.feedback_decoupling, dt=self.dt)
        if fd_integral is not None:
            self.decoupling.initialise_integral(fd_integral)
        self.estimator = SteadyStateKalman(
            lin.A, lin.B, x_op=self.x_op, u_op=self.u_op, dt=self.dt,
            position_std=s.position_std, current_std=s.current_std,
            acceleration_std=s.acceleration_std, current_process_std=s.current_process_std,
            latency_steps=s.latency_steps, load_std=s.load_std)
        if old_estimator is not None:
            self.estimator.reset(x0=old_estimator.delayed_state, inputs=old_estimator.inputs,
                                 initialised=old_estimator.initialised)

    def _pid_limits(self):
        """Return the pid output limits: current or voltage deviation (``PidGains.output``)."""
        if self.gains.pid.output == 'voltage':
            return -self.v_max - self.u_op, self.v_max - self.u_op
        return -self.i_max - self.bias, self.i_max - self.bias

    def set_setpoints(self, front: float, rear: float):
        """
        Set the target heights [m]; the model is re-linearised at the new equilibrium.

        Raises
        ------
        SetpointError
            Non-finite setpoints or no equilibrium there.

        """
        self._build_model((front, rear))

    def set_max_measurement_age(self, age: float):
        """Set the fail-safe age threshold [s] (finite, > 0)."""
        age = float(age)
        if not (math.isfinite(age) and age > 0.0):
            raise ValueError(f'max_measurement_age must be finite and > 0, got {age!r}')
        self.max_measurement_age = age
        if hasattr(self, '_cfg'):
            self._cfg = self._cfg._replace(max_age=age)

    @property
    def arrays(self) -> ControllerArrays:
        """
        Return the first arguments of :func:`controller_step`: (cfg, state, parts).

        The configuration, the state record and the components' arrays, all updated in
        place. Valid until the next :meth:`set_setpoints` or
        :meth:`set_max_measurement_age` (which rebuild parts of them).
        """
        return ControllerArrays(self._cfg, self._state, ControllerParts(
            self.estimator.arrays, self.pid.arrays, self.geometric.arrays,
            self.current_loop.arrays, self.decoupling.arrays))

    @property
    def _strategy(self) -> str:
        return self._active

    @_strategy.setter
    def _strategy(self, name: str):
        self._active = name
        self._state.strategy = STRATEGIES.index(name)

    @property
    def strategy_code(self) -> int:
        """Return the active strategy's kernel code (index in STRATEGIES)."""
        return STRATEGIES.index(self._strategy)

    def resume_at(self, step: int):
        """
        Declare that every step before ``step`` was run by the kernels directly.

        The compiled offline loop (:mod:`msbs_core.fast_loop`) runs :func:`controller_step`
        on this controller's arrays and hands single steps back to :meth:`update`; this keeps
        the step bookkeeping of :meth:`update` (gap, repeated step) right for them.
        """
        step = int(step)
        self._last_step = step - 1 if step > 0 else None
        self._last_output = None

    # ------------------------------------------------------------------ strategy
    @staticmethod
    def _check_strategy(strategy):
        if strategy not in STRATEGIES:
            raise UnknownStrategyError(
                f'unknown strategy {strategy!r}; valid values: {", ".join(STRATEGIES)}')

    @property
    def strategy(self) -> str:
        """Return the active strategy name; a pending switch already counts."""
        if self._pending:
            return self._pending[0]
        return self._staged[0] if self._staged else self._strategy

    @property
    def switches(self) -> list:
        """Return the :class:`SwitchRecord` list of every switch applied so far."""
        return list(self._switches)

    def switch(self, strategy: str, t: float) -> bool:
        """
        Switch to ``strategy`` from the next :meth:`update` on, bumplessly.

        Parameters
        ----------
        strategy : str
            One of :data:`msbs_core.control.STRATEGIES`.
        t : float
            Time of the request [s] (recorded).

        Returns
        -------
        bool
            False when ``strategy`` is already active (nothing to do).

        Raises
        ------
        UnknownStrategyError
            For an unknown name (the running strategy is untouched).

        """
        self._check_strategy(strategy)
        if strategy == self.strategy:
            return False
        self._staged = None
        if strategy == self._strategy:
            self._pending = None
            self._sync_pending()
            return True
        self._pending = (strategy, float(t))
        self._sync_pending()
        return True

    def _sync_pending(self):
        """Hand every step to the general path while a switch or its transfer is under way."""
        self._state.pending = (self._pending is not None or self._staged is not None
                               or self._reabsorb is not None)

    def set_gains(self, strategy: str, **gains):
        """
        Change gains of one strategy (or ``'current_loop'``) live; validated first.

        ``feedback_decoupling`` also accepts ``pole=`` and ``integral_pole=`` (closed-loop
        poles of each decoupled channel, :meth:`DecouplingGains.from_poles`).

        Raises
        ------
        GainError
            Unknown strategy or gain, non-finite or negative value, or a nominal
            decoupling controller that does not stabilise 1/s^3.

        """
        if strategy == 'feedback_decoupling' and set(gains) & {'pole', 'integral_pole'}:
            if set(gains) != {'pole', 'integral_pole'}:
                raise GainError('feedback_decoupling: give pole and integral_pole, '
                                'or ki/kp/kd/kdd')
            new = DecouplingGains.from_poles(gains['pole'], gains['integral_pole'])
            updated = self.gains.with_strategy_gains(strategy, new.__dict__)
        else:
            updated = self.gains.with_strategy_gains(strategy, gains)
        output_changed = updated.pid.output != self.gains.pid.output
        self.gains = updated
        self.pid.set_gains([updated.pid] * 2)
        self.pid.set_limits(*self._pid_limits())
        if output_changed and self._strategy == 'pid':
            self._state.needs_init = True    # restart bumplessly in the new output unit
        self.geometric.set_gains(updated.geometric)
        self.decoupling.set_gains(updated.feedback_decoupling)
        self.current_loop.set_gains(updated.current_loop)

    # ------------------------------------------------------------------ step
    def update(self, step: int, t: float, z, i, valid, *, now: Optional[float] = None
               ) -> ControlOutput:
        """
        Compute the command answering the measurement of control step ``step``.

        Parameters
        ----------
        step : int
            Control step k of the measurement. The same step as the previous call returns
            the previous output without advancing any state.
        t : float
            Stamp of the measurement [s].
        z : array_like, shape (2,)
            Measured end heights [front, rear] [m] (NaN allowed when invalid).
        i : array_like, shape (2,)
            Measured coil currents [front, rear] [A].
        valid : array_like of bool, shape (4,)
            Validity of [z_front, z_rear, I_front, I_rear].
        now : float, optional
            The caller's clock [s]; the measurement is stale when now - t exceeds
            ``max_measurement_age``.

        Returns
        -------
        ControlOutput

        Raises
        ------
        ControllerStepError
            If ``step`` is smaller than the previous one.

        """
        step = int(step)
        if self._last_step is not None:
            if step == self._last_step:
                return self._last_output
            if step < self._last_step:
                raise ControllerStepError(f'step {step} after step {self._last_step}')
        t = float(t)
        y = np.concatenate([np.asarray(z, dtype=float).reshape(2),
                            np.asarray(i, dtype=float).reshape(2)])
        valid = np.asarray(valid, dtype=bool).reshape(4)
        clock = math.nan if now is None else float(now)
        gap = 1 if self._last_step is None else step - self._last_step
        out = step_output()
        state = self._state
        if self._pending is not None or controller_step(
                *self.arrays, Measurement(t, clock, y, valid, gap), out):
            out = self._general_step(step, t, clock, y, valid, gap)
        voltage, demand, saturated, errors, used = out
        x_hat = self.estimator.state
        names, units = _ERRORS[self._strategy]
        features = geometric_features(x_hat[0], x_hat[3], self.length)
        output = ControlOutput(
            step=step, t=t, strategy=self._strategy, voltage=voltage, current_demand=demand,
            voltage_saturated=saturated, failsafe_active=bool(state.failsafe),
            measurement_valid=bool(np.all(used)), channels_used=used,
            invalid_measurements=int(state.invalid), stale_measurements=int(state.stale),
            error_names=names, errors=errors, error_units=units, state_estimate=x_hat,
            z_cm_estimate=float(features[0]), pitch_estimate=float(features[1]),
            previous_strategy=self._previous, last_switch_time=self._switch_time,
            switch_count=len(self._switches))
        self._last_step = step
        self._last_output = output
        return output

    def _general_step(self, step, t, clock, y, valid, gap):
        """Run a step that :func:`controller_step` declines: stale, restart or switch."""
        state = self._state
        ok = np.empty(4, dtype=bool)
        t_valid, age = measurement_age(self._cfg, state, Measurement(t, clock, y, valid, gap),
                                       ok)
        est = self.estimator.update(y, ok, steps=gap)
        x_dev = self.estimator.arrays.x.copy()        # with the load states
        load_observer_step(self._cfg, state, x_dev)
        used = est.used
        if not np.all(used):
            state.invalid += 1
        state.t_valid = t_valid
        stale = age > self.max_measurement_age
        x_hat = est.state
        z_use = np.where(used[:2], y[:2], x_hat[[0, 3]])
        i_use = np.where(used[2:], y[2:], x_hat[[2, 5]])
        rate = x_hat[[1, 4]]
        if stale:
            state.stale += 1
            out = self._failsafe_output()
        else:
            if self._staged is not None and self._capture_done(t, z_use, rate):
                self._pending = self._staged[:2]
                self._staged = None
            if self._pending is not None and self._switch_ready(t, i_use, rate):
                out = self._apply_switch(step, t, z_use, i_use, rate, x_dev)
            else:
                if state.needs_init:
                    self._start(self._strategy, self._last_voltage, None, z_use, i_use,
                                rate, x_dev, restart_current_loop=True,
                                after_failsafe=True)
                    state.needs_init = False
                    self._reabsorb = None
                    self._sync_pending()
                elif self._reabsorb is not None and t >= self._reabsorb - 1e-12:
                    self._reabsorb = None
                    self._sync_pending()
                    if self._strategy == 'geometric':
                        self.geometric.set_integral(
                            self._estimated_load_current(x_dev)
                            - self._geometric_transient_integral(z_use, rate))
                out = self._run(self._strategy, z_use, i_use, x_dev)
            if not np.all(np.isfinite(out[0])):
                out = self._failsafe_output()
            else:
                state.failsafe = False
        state.last_voltage[:] = out[0]
        self.estimator.push_input(out[0])
        return StepOutput(*out, used.copy())

    @property
    def _last_voltage(self):
        return self._state.last_voltage.copy()

    def _failsafe_output(self):
        self._state.failsafe = True
        self._state.needs_init = True
        voltage = np.clip(self.u_op, -self.v_max, self.v_max)
        names, _ = _ERRORS[self._strategy]
        return (voltage.copy(), np.full(2, np.nan), np.zeros(2, dtype=bool),
                np.full(len(names), np.nan))

    def _settled(self, z, rate) -> bool:
        """Return whether both ends are within CAPTURE_BAND and CAPTURE_RATE."""
        return bool(np.max(np.abs(np.asarray(z) - self.setpoints)) <= CAPTURE_BAND
                    and np.max(np.abs(rate)) <= CAPTURE_RATE)

    def _capture_done(self, t, z, rate) -> bool:
        """Return whether the capture stage of a staged switch may hand over now."""
        elapsed = t - self._staged[2]
        return elapsed >= CAPTURE_MAX_TIME - 1e-12 or (
            elapsed >= CAPTURE_MIN_TIME - 1e-12 and self._settled(z, rate))

    def _apply_switch(self, step, t, z, i, rate, x_dev):
        new, t_request = self._pending
        old = self._strategy
        self._pending = None
        settled = self._settled(z, rate)
        if new == 'feedback_decoupling' and old != 'geometric' and not settled:
            self._staged = (new, t_request, t)          # capture with geometric first
            new = 'geometric'
        self._reabsorb = t + REABSORB_TIME if new == 'geometric' and not settled else None
        self._sync_pending()
        if self._state.needs_init:
            self._start(old, self._last_voltage, None, z, i, rate, x_dev,
                        restart_current_loop=True, after_failsafe=True)
            self._state.needs_init = False
        outgoing = self._run(old, z, i, x_dev)
        demand_dev = None if old == 'feedback_decoupling' else outgoing[1] - self.bias
        self._start(new, outgoing[0], demand_dev, z, i, rate, x_dev,
                    restart_current_loop=old == 'feedback_decoupling')
        self._strategy = new
        incoming = self._run(new, z, i, x_dev)
        self._previous = old
        self._switch_time = t_request
        self._switches.append(SwitchRecord(t_request, old, new, step,
                                           incoming[0] - outgoing[0]))
        return incoming

    def _switch_ready(self, t, i, rate) -> bool:
        """Return whether the pending switch may apply now (:data:`SWITCH_BRAKE`)."""
        if t - self._pending[1] >= SWITCH_MAX_DELAY - 1e-12:
            return True
        pitch_rate = (rate[0] - rate[1]) / self.length
        differential = i[0] - i[1]
        if abs(pitch_rate) <= SWITCH_QUIET_RATE and abs(differential) <= SWITCH_QUIET_CURRENT:
            return True
        return pitch_rate * differential <= -SWITCH_BRAKE and \
            abs(pitch_rate) <= SWITCH_RATE_LIMIT

    def load_estimate(self) -> np.ndarray:
        """
        Return the Kalman filter's load as [lift F [N], pitching moment M [N m]].

        The load states are the end accelerations a_f, a_r the model does not explain
        (:func:`~msbs_core.control.estimator.load_augmented`); with a_f, a_r = F/m +- (l/2)
        M / J_y (Eq. 14, small angle): F = m (a_f + a_r) / 2, M = J_y (a_f - a_r) / l, with
        the controller model's mass m, pitch inertia J_y and magnet length l. Positive F
        lifts, positive M raises the front end.
        """
        a_f, a_r = self.estimator.load
        m = self.params.model
        return np.array([0.5 * m.mass * (a_f + a_r),
                         m.pitch_inertia * (a_f - a_r) / m.magnet_length])

    def _estimated_load_current(self, x_dev) -> np.ndarray:
        """
        Return the current deviation that holds the Kalman filter's load at the setpoints [A].

        A_z r + A_I I + a_load = 0 (Eq. 22 rows 1 and 4 with the load states a_load), r the
        setpoints as deviations; without load states, :meth:`load_current`.
        """
        x_dev = np.asarray(x_dev, dtype=float)
        if x_dev.shape[0] <= 6:
            return self.load_current(x_dev)
        a = self.linear_model.A
        a_load = x_dev[list(LOAD_STATES)]
        return np.linalg.solve(a[np.ix_([1, 4], [2, 5])],
                               -a[np.ix_([1, 4], [0, 3])] @ self.r_dev - a_load)

    def load_current(self, x_dev=None) -> np.ndarray:
        """
        Return the load observer's current deviation that holds the model at its setpoints.

        With the linear model's end accelerations a = A_z z + A_I I + d (rows 2 and 5 of
        Eq. 22 plus an unknown load d) and the low-passed estimated state x_lp (time constant
        :data:`LOAD_OBSERVER_TIME`), the load is d = a_lp - A_z z_lp - A_I I_lp, where a_lp
        is the low-pass of the acceleration, the rate of change of the low-passed velocity;
        the current that balances it at the setpoints is I_load = A_I^-1 (A_z r - d), r the
        setpoints as deviations. Exact for a constant load on the linear model once the
        low-pass has settled; out of the pid limit cycle its ripple is a few 0.1 A.

        Parameters
        ----------
        x_dev : array_like, shape (6,), optional
            Estimated state deviation now (default: the estimator's).

        Returns
        -------
        numpy.ndarray, shape (2,)
            [front, rear] current deviation from the bias [A].

        """
        x = self.estimator.arrays.x if x_dev is None else np.asarray(x_dev, dtype=float)
        lp = self._state.load_lp
        gain = self._cfg.load_gain
        a = self.linear_model.A
        rows, pos, cur = [1, 4], [0, 3], [2, 5]
        acc = gain / (1.0 - gain) * (x[[1, 4]] - lp[[1, 4]]) / self.dt
        a_z = a[np.ix_(rows, pos)]
        a_i = a[np.ix_(rows, cur)]
        load = acc - a_z @ lp[pos] - a_i @ lp[cur]
        return np.linalg.solve(a_i, -a_z @ self.r_dev - load)

    def _start(self, strategy, voltage, demand_dev, z, i, rate, x_dev, *,
               restart_current_loop, after_failsafe=False):
        """
        Start ``strategy`` from the measured state (switch, restart after the fail-safe).

        The integrators take the load (:meth:`load_current`), the derivative filters their
        steady state for the estimated rates, the proportional terms act on the measured
        errors. Then the part of the difference to the outgoing command (``voltage``
        [V]; ``demand_dev`` [A], the outgoing current-deviation demand, None when there is
        none) within :data:`TRANSFER_INTEGRAL_LIMIT` is absorbed by the integrators, so a
        switch at a steady state is exact, and the rest is dropped. The current loop keeps
        running between pid and geometric; restarted, its integrator takes the coil's
        steady voltage R_model * I plus the same bounded share of the voltage difference.
        After the fail-safe the model may rest on a stop: the observed "load" is then the
        stop's force and the linear transient prediction meaningless, so the integrators
        start at zero (the model's equilibrium) and the load observer restarts from there.
        """
        z = np.asarray(z, dtype=float)
        i = np.asarray(i, dtype=float)
        voltage = np.asarray(voltage, dtype=float)
        if after_failsafe:
            self._state.load_lp[:] = 0.0
            self.estimator.clear_load()
            x_dev[6:] = 0.0         # the caller's copy of the estimate too
            load = np.zeros(2)
        else:
            load = self.load_current(x_dev)
        limit = TRANSFER_INTEGRAL_LIMIT
        resistance = self.current_loop._resistance
        if strategy == 'feedback_decoupling':
            # the steady state that holds the estimated load at the setpoints (with load
            # states; the load observer's otherwise)
            steady = np.zeros(self.estimator.n_states)
            steady[[0, 3]] = self.r_dev
            steady[[2, 5]] = load if after_failsafe else self._estimated_load_current(x_dev)
            steady[6:] = np.asarray(x_dev, dtype=float)[6:]
            law = self.decoupling
            law.start(steady_state=steady, r=self.r_dev)
            if not after_failsafe:
                law.absorb_transient(x=x_dev, r=self.r_dev)
            own = law.preview(x_dev, self.r_dev)
            excess = np.clip(voltage - self.u_op - own, -resistance * limit,
                             resistance * limit)
            law.absorb(voltage_deviation=excess)
            return
        if strategy == 'pid' and self.gains.pid.output == 'voltage':
            # Eq. 38/39 with u the coil voltage, no current loop (the paper's linear-model
            # figures, not a law to switch into out of a transient): the integrator takes the
            # whole difference, so the voltage continues exactly from ``voltage``
            self.pid.start(integral=np.zeros(2), measurement=z, rate=rate)
            own = self.pid.preview(self.setpoints - z, z)
            self.pid.start(integral=voltage - self.u_op - own, measurement=z, rate=rate)
            return
        if strategy == 'pid':
            self.pid.start(integral=load, measurement=z, rate=rate)
            own = self.pid.preview(self.setpoints - z, z)
        else:
            if not after_failsafe:
                load = load - self._geometric_transient_integral(z, rate)
            self.geometric.start(current_deviation=load, z=z, rate=rate)
            own = self.geometric.preview(z, self.setpoints)
        if demand_dev is None:
            demand_dev = own
        excess = np.clip(np.asarray(demand_dev, dtype=float) - own, -limit, limit)
        if strategy == 'pid':
            self.pid.start(integral=load + excess, measurement=z, rate=rate)
        else:
            self.geometric.start(current_deviation=load + excess, z=z, rate=rate)
        if restart_current_loop:
            demand = self.bias + own + excess
            kp = self.current_loop.pi_gains[0]
            held = voltage - kp * (demand - i)
            steady = resistance * i
            self.current_loop.set_integral(np.clip(held, steady - resistance * limit,
                                                   steady + resistance * limit))

    def _geometric_transient_integral(self, z, rate):
        """
        Return what the geometric integrators will gather while the start transient decays.

        Per feature, the loop's fast part on the linear mode y'' = a y + b u is
        e'' + b kd e' + (b kp - a) e = 0 (e = r - y), whose error integrates to
        (b kd e_0 + e'_0) / (b kp - a). Starting each integrator that much (times ki) below
        the load leaves it at the load once the transient is over, so the slow integral
        pole is not excited by the state the switch starts from. [front, rear] [A].
        """
        a = self.linear_model.A
        half = 0.5 * self.length
        modes = ((a[1, 0] + a[1, 3], a[1, 2] + a[1, 5], 1.0),       # heave, z_c [m]
                 (a[1, 0] - a[1, 3], a[1, 2] - a[1, 5], half))      # pitch, theta [rad]
        features = geometric_features(z[0], z[1], self.length)
        reference = geometric_features(self.setpoints[0], self.setpoints[1], self.length)
        rates = np.array([0.5 * (rate[0] + rate[1]), (rate[0] - rate[1]) / self.length])
        gains = self.geometric.gains
        channels = ((gains.kp_z, gains.ki_z, gains.kd_z), (gains.kp_theta, gains.ki_theta,
                                                           gains.kd_theta))
        gathered = np.zeros(2)
        for c, ((stiffness, gain, scale), (kp, ki, kd)) in enumerate(zip(modes, channels)):
            stiff = gain * kp / scale - stiffness
            if stiff <= 0.0:
                continue
            e0 = reference[c] - features[c]
            gathered[c] = ki * (gain * kd / scale * e0 - rates[c]) / stiff
        return self.geometric.allocate(gathered)

    def _run(self, strategy, z, i, x_dev):
        """Advance ``strategy`` one step (:func:`run_strategy`): (voltage, demand, sat, err)."""
        out = step_output()
        cfg, _, parts = self.arrays
        run_strategy(STRATEGIES.index(strategy), cfg, parts, np.asarray(z, dtype=float),
                     np.asarray(i, dtype=float), np.asarray(x_dev, dtype=float), out)
        return out.voltage, out.demand, out.saturated, out.errors
