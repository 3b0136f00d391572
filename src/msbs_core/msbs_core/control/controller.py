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
from ..jit import bound, kernel, record_type
from ..linearization import analytic_linear_model
from ..params import MsbsParams
from ..physics import pitch_from_ends
from . import STRATEGIES
from .current_loop import CurrentLoop
from .estimator import (estimator_record, kalman_clear_load, kalman_push_input, kalman_update,
                        load_augmented, LOAD_STATES, SteadyStateKalman)
from .feedback_decoupling import (decoupling_absorb, decoupling_absorb_transient,
                                  decoupling_output, decoupling_record, decoupling_start,
                                  decoupling_step, FeedbackDecouplingController)
from .gains import ControllerGains, default_gains, DecouplingGains, GainError
from .geometric import (feature_rates, features_from_ends, geometric_preview, geometric_record,
                        geometric_start, geometric_step, GeometricController)
from .pid import OUT_VOLTAGE, Pid, pid_preview, pid_record, pid_start, pid_step

__all__ = [
    'ControlOutput',
    'ControlReport',
    'ERRORS',
    'Controller',
    'ControllerArrays',
    'ControllerBuffers',
    'ControllerHandle',
    'ControllerConfig',
    'ControllerConfigRecord',
    'ControllerParts',
    'ControllerPartsRecord',
    'ControllerStepError',
    'CONTROLLER_STATE',
    'EstimatorSettings',
    'Inputs',
    'Measurement',
    'NO_STRATEGY',
    'SetpointError',
    'StepOutput',
    'StepOutputRecord',
    'SwitchRecord',
    'Transfer',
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
    'apply_switch',
    'controller_answer',
    'controller_step',
    'geometric_transient_integral',
    'held_load_current',
    'load_observer_step',
    'make_controller_handle',
    'measurement_age',
    'observed_load_current',
    'request_switch',
    'run_strategy',
    'solve2',
    'start_strategy',
    'step_output',
    'step_strategy',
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
    #: Coil-pair resistances of the model [ohm], shape (2,).
    resistance: np.ndarray
    #: End accelerations per end-height deviation, rows 1 and 4, columns 0 and 3 of the
    #: linear model's A (Eq. 22) [1/s^2], shape (2, 2).
    a_z: np.ndarray
    #: End accelerations per current deviation, rows 1 and 4, columns 2 and 5 of A
    #: [m/(s^2 A)], shape (2, 2).
    a_i: np.ndarray


#: Code of "no strategy" in the state record (no switch requested, none before).
NO_STRATEGY = -1

#: The controller kernels' state record (``numpy.record`` of this dtype, updated in place).
CONTROLLER_STATE = np.dtype([
    ('t_valid', np.float64),        # time of the last valid pair of positions [s] (NaN: none)
    ('failsafe', np.bool_),         # the fail-safe output is active
    ('needs_init', np.bool_),       # the strategy restarts from the measured state next step
    ('strategy', np.int64),         # active strategy code (index in STRATEGIES)
    ('requested', np.int64),        # strategy of a requested switch (NO_STRATEGY: none)
    ('request_time', np.float64),   # time given with that request [s]
    ('staged', np.bool_),           # geometric captures before a staged switch hands over
    ('staged_target', np.int64),    # the staged switch's target strategy
    ('staged_request_time', np.float64),  # its request time [s]
    ('capture_start', np.float64),  # time the capture began [s]
    ('reabsorb_at', np.float64),    # time of the second transfer into geometric (NaN: none)
    ('switch_count', np.int64),     # switches applied
    ('previous', np.int64),         # the last switch's outgoing strategy (NO_STRATEGY: none)
    ('switch_time', np.float64),    # the last switch's request time [s] (0 if none)
    ('jump', np.float64, (2,)),     # the last switch's incoming minus outgoing command [V]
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


@kernel
def step_strategy(strategy, cfg, parts, z, i, x_dev, out):
    """:func:`run_strategy` as a call, not inlined (the two extra law steps of a switch)."""
    run_strategy(strategy, cfg, parts, z, i, x_dev, out)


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


class Inputs(NamedTuple):
    """What the laws act on in one step: measured values, estimated where not usable."""

    #: End heights [m], (2,).
    z: np.ndarray
    #: Coil currents [A], (2,).
    i: np.ndarray
    #: Estimated end velocities [m/s], (2,).
    rate: np.ndarray
    #: Estimated deviation from the operating point (the estimator's array, with the load
    #: states if any), (n,).
    x: np.ndarray


class Transfer(NamedTuple):
    """How :func:`start_strategy` starts a law: at a switch or after the fail-safe."""

    #: The outgoing command [V], (2,).
    voltage: np.ndarray
    #: The outgoing current-deviation demand [A], (2,); read when ``has_demand``.
    demand_dev: np.ndarray
    #: The outgoing law had a current demand (it was not feedback_decoupling).
    has_demand: bool
    #: Restart the current loop's integrator (out of feedback_decoupling, after the
    #: fail-safe).
    restart_current_loop: bool
    #: The restart after the fail-safe: zero load, the load estimates restarted.
    after_failsafe: bool


@kernel
def _clip(value, lo, hi):
    """Return ``value`` within [lo, hi] (NaN stays NaN, as ``numpy.clip``)."""
    if value < lo:
        value = lo
    if value > hi:
        value = hi
    return value


@kernel
def solve2(a, b, out):
    """
    Write the solution of a @ x = b for a (2, 2) matrix ``a`` into ``out``.

    LU with partial pivoting, the multiplier by the pivot's reciprocal, as LAPACK's
    ``dgesv`` does for two unknowns (the results of ``numpy.linalg.solve`` to the bit).
    """
    r0, r1 = (1, 0) if abs(a[1, 0]) > abs(a[0, 0]) else (0, 1)
    pivot = a[r0, 0]
    multiplier = a[r1, 0] * (1.0 / pivot)
    u11 = a[r1, 1] - multiplier * a[r0, 1]
    y1 = b[r1] - multiplier * b[r0]
    out[1] = y1 / u11
    out[0] = (b[r0] - a[r0, 1] * out[1]) / pivot


@kernel
def observed_load_current(cfg, state, x, out):
    """
    Write the load observer's current deviation that holds the model at its setpoints [A].

    With the linear model's end accelerations a = A_z z + A_I I + d (rows 2 and 5 of Eq. 22
    plus an unknown load d) and the low-passed estimated state x_lp (time constant
    :data:`LOAD_OBSERVER_TIME`), d = a_lp - A_z z_lp - A_I I_lp, a_lp the rate of change of
    the low-passed velocity; the current that balances it is I = A_I^-1 (-A_z r - d), r the
    setpoints as deviations (:meth:`Controller.load_current`).
    """
    lp = state.load_lp
    gain = cfg.load_gain
    acc = np.empty(2)
    lp_z = np.empty(2)
    lp_i = np.empty(2)
    for c in range(2):
        acc[c] = gain / (1.0 - gain) * (x[1 + 3 * c] - lp[1 + 3 * c]) / cfg.dt
        lp_z[c] = lp[3 * c]
        lp_i[c] = lp[2 + 3 * c]
    load = acc - cfg.a_z @ lp_z - cfg.a_i @ lp_i
    solve2(cfg.a_i, -cfg.a_z @ cfg.r_dev - load, out)


@kernel
def held_load_current(cfg, state, x, out):
    """
    Write the current deviation that holds the Kalman filter's load at the setpoints [A].

    A_z r + A_I I + a_load = 0 (Eq. 22 rows 1 and 4 with the load states a_load); without
    load states (a 6-state ``x``), :func:`observed_load_current`.
    """
    if x.shape[0] <= 6:
        observed_load_current(cfg, state, x, out)
        return
    a_load = np.empty(2)
    a_load[0] = x[LOAD_STATES[0]]
    a_load[1] = x[LOAD_STATES[1]]
    solve2(cfg.a_i, -cfg.a_z @ cfg.r_dev - a_load, out)


@kernel
def geometric_transient_integral(cfg, geo, z, rate, out):
    """
    Write what the geometric integrators gather while a start transient decays [A].

    Per feature the loop's fast part on the linear mode y'' = a y + b u is
    e'' + b kd e' + (b kp - a) e = 0 (e = r - y), whose error integrates to
    (b kd e_0 + e'_0) / (b kp - a). Starting each integrator that much (times ki) below the
    load leaves it at the load once the transient is over. [front, rear], allocated.
    """
    a_z = cfg.a_z
    a_i = cfg.a_i
    length = geo.length
    stiffness = (a_z[0, 0] + a_z[0, 1], a_z[0, 0] - a_z[0, 1])     # heave z_c, pitch theta
    gain = (a_i[0, 0] + a_i[0, 1], a_i[0, 0] - a_i[0, 1])
    scale = (1.0, 0.5 * length)                                   # [m], [rad]
    features = features_from_ends(z[0], z[1], length)
    reference = features_from_ends(cfg.setpoint[0], cfg.setpoint[1], length)
    rates = np.empty(2)
    feature_rates(rate, length, rates)
    pid = geo.pid.cfg
    gathered = np.zeros(2)
    for c in range(2):
        stiff = gain[c] * pid.kp[c] / scale[c] - stiffness[c]
        if stiff <= 0.0:
            continue
        e0 = reference[c] - features[c]
        gathered[c] = pid.ki[c] * (gain[c] * pid.kd[c] / scale[c] * e0 - rates[c]) / stiff
    out[0] = gathered[0] + gathered[1]                            # allocation
    out[1] = gathered[0] - gathered[1]


@kernel
def start_strategy(cfg, state, parts, strategy, transfer, inputs):
    """
    Start ``strategy`` from the measured state, in place (a switch, the restart).

    The integrators take the load (:func:`observed_load_current`), the derivative filters
    their steady state for the estimated rates, the proportional terms act on the measured
    errors. Of the difference to the outgoing command (``transfer``) the part within
    :data:`TRANSFER_INTEGRAL_LIMIT` is absorbed by the integrators, so a switch at a steady
    state is exact, and the rest is dropped. The current loop keeps running between pid and
    geometric; restarted, its integrator takes the coil's steady voltage R_model * I plus the
    same bounded share of the voltage difference. After the fail-safe the model may rest on a
    stop: the observed "load" is the stop's force, so the integrators start at zero (the
    model's equilibrium) and the load estimates restart from there (docs/control.md).
    """
    dt = cfg.dt
    z = inputs.z
    i = inputs.i
    rate = inputs.rate
    x = inputs.x
    voltage = transfer.voltage
    after_failsafe = transfer.after_failsafe
    load = np.zeros(2)
    if after_failsafe:
        state.load_lp[:] = 0.0
        kalman_clear_load(parts.estimator)          # x is the estimator's: cleared too
    else:
        observed_load_current(cfg, state, x, load)
    limit = TRANSFER_INTEGRAL_LIMIT
    own = np.empty(2)
    excess = np.empty(2)
    if strategy == FEEDBACK_DECOUPLING:
        # the steady state that holds the estimated load at the setpoints
        law = parts.decoupling
        held = np.zeros(2)
        if after_failsafe:
            held[:] = load
        else:
            held_load_current(cfg, state, x, held)
        steady = np.zeros(x.shape[0])
        for c in range(2):
            steady[3 * c] = cfg.r_dev[c]
            steady[2 + 3 * c] = held[c]
        for c in range(6, x.shape[0]):
            steady[c] = x[c]
        decoupling_start(law, steady, cfg.r_dev)
        if not after_failsafe:
            decoupling_absorb_transient(law, x, cfg.r_dev)
        v = np.empty(2)
        errors = np.empty(2)
        decoupling_output(law, law.integral, x, cfg.r_dev, own, v, errors)     # Eq. 27
        for c in range(2):
            bound = cfg.resistance[c] * limit
            excess[c] = _clip(voltage[c] - cfg.u_op[c] - own[c], -bound, bound)
        decoupling_absorb(law, excess)
        return
    pid = parts.pid
    if strategy == PID and pid.cfg.output[0] == OUT_VOLTAGE:
        # Eq. 38/39 with u the coil voltage, no current loop (the paper's linear-model
        # figures): the integrator takes the whole difference, the voltage continues exactly
        pid_start(pid, dt, np.zeros(2), z, rate)
        pid_preview(pid, dt, cfg.setpoint - z, z, own)
        pid_start(pid, dt, voltage - cfg.u_op - own, z, rate)
        return
    geo = parts.geometric
    if strategy == PID:
        pid_start(pid, dt, load, z, rate)
        pid_preview(pid, dt, cfg.setpoint - z, z, own)
    else:
        if not after_failsafe:
            transient = np.empty(2)
            geometric_transient_integral(cfg, geo, z, rate, transient)
            load = load - transient
        geometric_start(geo, dt, load, z, rate)
        geometric_preview(geo, dt, z, cfg.setpoint, own)
    for c in range(2):
        demand_dev = transfer.demand_dev[c] if transfer.has_demand else own[c]
        excess[c] = _clip(demand_dev - own[c], -limit, limit)
    if strategy == PID:
        pid_start(pid, dt, load + excess, z, rate)
    else:
        geometric_start(geo, dt, load + excess, z, rate)
    if transfer.restart_current_loop:
        current_loop = parts.current_loop
        held = np.empty(2)
        for c in range(2):
            demand = cfg.bias[c] + own[c] + excess[c]
            steady = cfg.resistance[c] * i[c]
            bound = cfg.resistance[c] * limit
            held[c] = _clip(voltage[c] - current_loop.cfg.kp[c] * (demand - i[c]),
                            steady - bound, steady + bound)
        pid_start(current_loop, dt, held, np.zeros(2), np.zeros(2))


@kernel
def settled(cfg, inputs):
    """Return whether both ends are within CAPTURE_BAND of their setpoints and CAPTURE_RATE."""
    z = inputs.z
    rate = inputs.rate
    return (abs(z[0] - cfg.setpoint[0]) <= CAPTURE_BAND
            and abs(z[1] - cfg.setpoint[1]) <= CAPTURE_BAND
            and abs(rate[0]) <= CAPTURE_RATE and abs(rate[1]) <= CAPTURE_RATE)


@kernel
def switch_ready(state, t, length, inputs):
    """
    Return whether a requested switch may apply at time ``t`` (docs/control.md, "Switching").

    At once from a quiet state (:data:`SWITCH_QUIET_RATE`, :data:`SWITCH_QUIET_CURRENT`),
    else while the coil currents brake the pitch motion (:data:`SWITCH_BRAKE` within
    :data:`SWITCH_RATE_LIMIT`), at the latest :data:`SWITCH_MAX_DELAY` after the request.
    """
    if t - state.request_time >= SWITCH_MAX_DELAY - 1e-12:
        return True
    pitch_rate = (inputs.rate[0] - inputs.rate[1]) / length
    differential = inputs.i[0] - inputs.i[1]
    if abs(pitch_rate) <= SWITCH_QUIET_RATE and abs(differential) <= SWITCH_QUIET_CURRENT:
        return True
    return pitch_rate * differential <= -SWITCH_BRAKE and abs(pitch_rate) <= SWITCH_RATE_LIMIT


@kernel
def capture_done(cfg, state, t, inputs):
    """Return whether the capture of a staged switch may hand over at time ``t``."""
    elapsed = t - state.capture_start
    return elapsed >= CAPTURE_MAX_TIME - 1e-12 or (
        elapsed >= CAPTURE_MIN_TIME - 1e-12 and settled(cfg, inputs))


@kernel
def request_switch(state, strategy, t):
    """
    Request a switch to ``strategy`` (a code) at time ``t`` [s], in place.

    What :meth:`Controller.switch` does, and the offline loop at a scheduled step.

    Returns False when ``strategy`` is already the one requested, staged or active. A
    request for the active strategy withdraws a requested or staged switch.
    """
    current = state.strategy
    if state.requested != NO_STRATEGY:
        current = state.requested
    elif state.staged:
        current = state.staged_target
    if strategy == current:
        return False
    state.staged = False
    if strategy == state.strategy:
        state.requested = NO_STRATEGY
        return True
    state.requested = strategy
    state.request_time = t
    return True


@kernel
def apply_switch(cfg, state, parts, t, inputs, out):
    """
    Apply the requested switch at time ``t`` [s], in place (docs/control.md, "Switching").

    The outgoing law steps once on the measurement, the incoming one starts from the
    measured state (:func:`start_strategy`) and gives the command (written to ``out``).

    Into feedback_decoupling out of a state that is not settled geometric captures first
    (staged switch); into geometric out of a state that is not settled the integrators are
    set again :data:`REABSORB_TIME` later. The state record keeps the switch
    (``switch_count``, ``previous``, ``switch_time``, ``jump``).
    """
    new = state.requested
    t_request = state.request_time
    old = state.strategy
    state.requested = NO_STRATEGY
    calm = settled(cfg, inputs)
    if new == FEEDBACK_DECOUPLING and old != GEOMETRIC and not calm:
        state.staged = True                          # capture with geometric first
        state.staged_target = new
        state.staged_request_time = t_request
        state.capture_start = t
        new = GEOMETRIC
    state.reabsorb_at = t + REABSORB_TIME if new == GEOMETRIC and not calm else np.nan
    z = inputs.z
    i = inputs.i
    x = inputs.x
    if state.needs_init:
        start_strategy(cfg, state, parts, old,
                       Transfer(state.last_voltage.copy(), np.zeros(2), False, True, True),
                       inputs)
        state.needs_init = False
    outgoing = StepOutput(np.empty(2), np.empty(2), np.empty(2, dtype=np.bool_), np.empty(2),
                          out.used)
    step_strategy(old, cfg, parts, z, i, x, outgoing)
    start_strategy(cfg, state, parts, new,
                   Transfer(outgoing.voltage, outgoing.demand - cfg.bias,
                            old != FEEDBACK_DECOUPLING, old == FEEDBACK_DECOUPLING, False),
                   inputs)
    state.strategy = new
    step_strategy(new, cfg, parts, z, i, x, out)
    state.previous = old
    state.switch_time = t_request
    state.switch_count += 1
    for c in range(2):
        state.jump[c] = out.voltage[c] - outgoing.voltage[c]


@kernel
def failsafe_output(cfg, state, out):
    """Write the fail-safe output u_op (within +-v_max) and enter the fail-safe."""
    for c in range(2):
        out.voltage[c] = min(max(cfg.u_op[c], -cfg.v_max), cfg.v_max)
    out.demand[:] = np.nan
    out.saturated[:] = False
    out.errors[:] = np.nan
    state.failsafe = True
    state.needs_init = True


@kernel(inline=True)
def controller_step(cfg, state, parts, meas, out):
    """
    One control step, in place: the whole of :meth:`Controller.update`.

    Plausibility and validity of the readings, the Kalman update and the load observer; a
    stale measurement gives the fail-safe output; otherwise a staged switch hands over once
    the capture is done, a requested switch applies at a braking or quiet instant
    (:func:`apply_switch`), the strategy restarts bumplessly after the fail-safe or a pid
    output change (``state.needs_init``), the second transfer into geometric runs when due,
    and the active strategy steps with measured (or, where invalid, estimated) inputs. A
    non-finite voltage is replaced by the fail-safe output. The applied voltage enters the
    estimator's input history.

    Parameters
    ----------
    cfg : ControllerConfig
        Configuration.
    state : numpy.record
        State (:data:`CONTROLLER_STATE`); a switch is requested by :func:`request_switch`.
    parts : ControllerParts
        The components' arrays.
    meas : Measurement
        The measurement.
    out : StepOutput
        Written: as in :func:`run_strategy`, and ``used``, the channels used.

    """
    ok = np.empty(4, dtype=np.bool_)
    t_valid, age = measurement_age(cfg, state, meas, ok)
    estimator = parts.estimator
    y = meas.y
    used = out.used
    kalman_update(estimator, y, ok, meas.gap, used)
    x_op = estimator.x_op
    x = estimator.x
    load_observer_step(cfg, state, x)
    if not (used[0] and used[1] and used[2] and used[3]):
        state.invalid += 1
    state.t_valid = t_valid
    z_use = np.empty(2)
    i_use = np.empty(2)
    rate = np.empty(2)
    for c in range(2):
        z_use[c] = y[c] if used[c] else x_op[3 * c] + x[3 * c]
        i_use[c] = y[2 + c] if used[2 + c] else x_op[2 + 3 * c] + x[2 + 3 * c]
        rate[c] = x_op[1 + 3 * c] + x[1 + 3 * c]
    inputs = Inputs(z_use, i_use, rate, x)
    if age > cfg.max_age:
        state.stale += 1
        failsafe_output(cfg, state, out)
    else:
        t = meas.t
        if state.staged and capture_done(cfg, state, t, inputs):
            state.requested = state.staged_target
            state.request_time = state.staged_request_time
            state.staged = False
        if state.requested != NO_STRATEGY and switch_ready(state, t, parts.geometric.length,
                                                           inputs):
            apply_switch(cfg, state, parts, t, inputs, out)
        else:
            if state.needs_init:
                start_strategy(cfg, state, parts, state.strategy,
                               Transfer(state.last_voltage.copy(), np.zeros(2), False, True,
                                        True), inputs)
                state.needs_init = False
                state.reabsorb_at = np.nan
            elif not np.isnan(state.reabsorb_at) and t >= state.reabsorb_at - 1e-12:
                state.reabsorb_at = np.nan           # the second transfer into geometric
                if state.strategy == GEOMETRIC:
                    load = np.empty(2)
                    held_load_current(cfg, state, x, load)
                    transient = np.empty(2)
                    geometric_transient_integral(cfg, parts.geometric, z_use, rate, transient)
                    integral = parts.geometric.pid.state.integral
                    integral[0] = 0.5 * ((load[0] - transient[0]) + (load[1] - transient[1]))
                    integral[1] = 0.5 * ((load[0] - transient[0]) - (load[1] - transient[1]))
            run_strategy(state.strategy, cfg, parts, z_use, i_use, x, out)
        voltage = out.voltage
        if np.isfinite(voltage[0]) and np.isfinite(voltage[1]):
            state.failsafe = False
        else:                               # never output a non-finite voltage
            failsafe_output(cfg, state, out)
    voltage = out.voltage
    state.last_voltage[0] = voltage[0]
    state.last_voltage[1] = voltage[1]
    kalman_push_input(estimator.inputs, estimator.ring, cfg.u_op, voltage[0], voltage[1])


class ControllerBuffers(NamedTuple):
    """
    What :func:`controller_answer` works on: the kernels' arrays and the step's buffers.

    The fields of :class:`ControllerHandle` (the record :meth:`Controller.update` passes as
    one argument). In the handle, the configuration, the parts (each component's arrays)
    and the outputs are records too (:func:`make_controller_handle`).
    """

    cfg: ControllerConfig
    #: State record (:data:`CONTROLLER_STATE`).
    state: np.record
    parts: ControllerParts
    #: The step's readings [z_front, z_rear, I_front, I_rear] [m, m, A, A], (4,); written by
    #: the caller.
    y: np.ndarray
    #: Their validity flags, bool (4,); written by the caller.
    valid: np.ndarray
    #: Written: the step's outputs.
    out: StepOutput
    #: Written: the estimated X_v after the step (Eq. 17) and its z_c [m] and theta [rad]
    #: (Eq. 32/33), (8,).
    estimate: np.ndarray


#: The record of :class:`ControllerBuffers` that :func:`controller_answer` takes
#: (:func:`msbs_core.jit.record_type`); made by :func:`make_controller_handle`.
ControllerHandle = record_type(ControllerBuffers, 'ControllerHandle')


#: The records (:func:`msbs_core.jit.record_type`) of a :class:`ControllerConfig`, of the
#: :class:`ControllerParts` and of a :class:`StepOutput`, which the handle holds.
ControllerConfigRecord = record_type(ControllerConfig, 'ControllerConfigRecord')
ControllerPartsRecord = record_type(ControllerParts, 'ControllerPartsRecord')
StepOutputRecord = record_type(StepOutput, 'StepOutputRecord')


@kernel
def make_controller_handle(cfg, state, parts, y, valid, out, estimate):
    """
    Return the :data:`ControllerHandle` of these arrays (the arrays themselves, shared).

    The configuration, the parts (and each component's arrays in them) and the outputs go
    in as records, not as tuples: a tuple of arrays passed from kernel to kernel, or read
    from a record, takes and releases a reference to each of its arrays, a record one (the
    step's cost with either: ``benchmarks/kernel_cost.py``, docs/performance.md). The
    kernels read a record's fields by name as a tuple's, so they are the same code.
    """
    records = ControllerPartsRecord(
        estimator_record(parts.estimator), pid_record(parts.pid),
        geometric_record(parts.geometric), pid_record(parts.current_loop),
        decoupling_record(parts.decoupling))
    return ControllerHandle(ControllerConfigRecord(*cfg), state, records, y, valid,
                            StepOutputRecord(*out), estimate)


@kernel
def controller_answer(handle, t, now, gap, y, valid):
    """
    One step of :func:`controller_step` on a :data:`ControllerHandle`, in place.

    The measurement is ``y`` [m, m, A, A] with validity ``valid`` (two 4-tuples, copied to
    ``handle.y`` / ``handle.valid``), stamped ``t`` [s], with the caller's clock ``now`` [s]
    (NaN for none), ``gap`` control periods after the previous step. Written: ``handle.out``
    and ``handle.estimate``. Returns the step's scalars, the kernel's tuple that
    :func:`_make_report` names (what :meth:`Controller.answer` reports).
    """
    meas_y = handle.y
    meas_valid = handle.valid
    for c in range(4):
        meas_y[c] = y[c]
        meas_valid[c] = valid[c]
    parts = handle.parts
    state = handle.state
    out = handle.out
    controller_step(handle.cfg, state, parts, Measurement(t, now, meas_y, meas_valid, gap),
                    out)
    estimator = parts.estimator
    estimate = handle.estimate
    for c in range(6):
        estimate[c] = estimator.x_op[c] + estimator.x[c]
    estimate[6], estimate[7] = features_from_ends(estimate[0], estimate[3],
                                                  parts.geometric.length)
    used = out.used
    return (state.strategy, state.previous, state.switch_time, state.switch_count,
            out.errors[0], out.errors[1], out.demand[0], out.demand[1], out.voltage[0],
            out.voltage[1], out.saturated[0], out.saturated[1], state.failsafe,
            used[0] and used[1] and used[2] and used[3], state.invalid, state.stale,
            estimate[0], estimate[1], estimate[2], estimate[3], estimate[4], estimate[5],
            estimate[6], estimate[7])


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


class ControlReport(NamedTuple):
    """
    The outputs of one control step (:meth:`Controller.answer`), named as what they fill.

    What :func:`controller_answer` returns, named; :class:`ControlOutput` holds the same values,
    with arrays and names. A field named as a ``ControllerStatus`` field is that field's value
    (the node packs the status from it by name, :mod:`msbs_ros_common.wire`).
    """

    #: Active strategy after the step (index in :data:`STRATEGIES`; :attr:`strategy`).
    strategy_code: int
    #: The last switch's outgoing strategy (:data:`NO_STRATEGY` before the first).
    previous_code: int
    #: Time of the last switch request [s] (0 if none).
    last_switch_time: float
    switch_count: int
    #: The two errors in the strategy's coordinates (:attr:`ControlOutput.error_names`).
    errors: Tuple[float, float]
    #: Total current demands [A]; NaN under feedback_decoupling and voltage-output pid.
    current_demand_front: float
    current_demand_rear: float
    #: Coil-pair voltages after limits [V], always finite.
    voltage_front: float
    voltage_rear: float
    voltage_saturated_front: bool
    voltage_saturated_rear: bool
    failsafe_active: bool
    #: Every channel of this step's measurement was valid and used.
    measurement_valid: bool
    invalid_measurements: int
    stale_measurements: int
    #: Estimated X_v (Eq. 17): z_e1 [m], its rate [m/s], I_vf [A], z_e5, its rate, I_vb.
    state_estimate: Tuple[float, float, float, float, float, float]
    #: z_c [m] and theta [rad] of the estimate (Eq. 32/33).
    z_cm_estimate: float
    pitch_estimate: float

    @property
    def strategy(self) -> str:
        """Return the name of the active strategy."""
        return STRATEGIES[self.strategy_code]

    @property
    def previous_strategy(self) -> str:
        """Return the name of the last switch's outgoing strategy ('' before the first)."""
        return _previous_name(self.previous_code)


def _previous_name(code: int) -> str:
    """Return the name of a last switch's outgoing strategy code ('' for NO_STRATEGY)."""
    return '' if code == NO_STRATEGY else STRATEGIES[code]


_new = tuple.__new__


def _make_report(answer) -> ControlReport:
    """Return the ControlReport of :func:`controller_answer`'s tuple (its order, named)."""
    return _new(ControlReport, (answer[0], answer[1], answer[2], answer[3], answer[4:6],
                                *answer[6:16], answer[16:22], answer[22], answer[23]))


#: Error names and units of each strategy (ControlOutput.error_names, error_units).
ERRORS = {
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
            u_op=np.zeros(2), bias=np.zeros(2), setpoint=np.zeros(2), r_dev=np.zeros(2),
            resistance=np.array([params.coils.resistance_front, params.coils.resistance_rear],
                                dtype=float),
            a_z=np.zeros((2, 2)), a_i=np.zeros((2, 2)))
        # the state record the kernels take is a view of a one-row structured array, whose
        # fields Python reads several times faster than the record's attributes
        self._fields = np.zeros(1, dtype=CONTROLLER_STATE)
        self._state = self._fields.view(np.recarray)[0]
        for name in ('t_valid', 'reabsorb_at'):
            self._fields[name] = np.nan
        for name in ('requested', 'staged_target', 'previous'):
            self._fields[name] = NO_STRATEGY
        self._fields['strategy'] = STRATEGIES.index(strategy)
        self._switches = []
        self._last_step = None
        self._last_t = None
        self._last_report = None
        self._last_output = None
        # the buffers of the step (ControllerBuffers), and their handle, made when first used
        self._y = np.empty(4)
        self._valid = np.empty(4, dtype=bool)
        self._out = step_output()
        self._estimate = np.empty(8)
        self._state_estimate = self._estimate[:6]
        self._handle = None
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
        self._cfg.a_z[:] = lin.A[np.ix_([1, 4], [0, 3])]
        self._cfg.a_i[:] = lin.A[np.ix_([1, 4], [2, 5])]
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
        self._handle = None                 # new arrays: a new handle at the next step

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
            self._handle = None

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

    def _field(self, name: str):
        """Return the field ``name`` of the state record (:data:`CONTROLLER_STATE`)."""
        return self._fields[name][0]

    @property
    def _strategy(self) -> str:
        """Return the name of the strategy that runs now."""
        return STRATEGIES[self._field('strategy')]

    # ------------------------------------------------------------------ strategy
    @staticmethod
    def _check_strategy(strategy):
        if strategy not in STRATEGIES:
            raise UnknownStrategyError(
                f'unknown strategy {strategy!r}; valid values: {", ".join(STRATEGIES)}')

    @property
    def strategy(self) -> str:
        """Return the active strategy name; a pending switch already counts."""
        requested = self._field('requested')
        if requested != NO_STRATEGY:
            return STRATEGIES[requested]
        return STRATEGIES[self._field('staged_target')] if self._field('staged') \
            else self._strategy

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
        return bool(request_switch(self._state, STRATEGIES.index(strategy), float(t)))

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
        self._handle = None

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
        step = self._check_step(step)
        if step != self._last_step:
            y = np.concatenate((np.asarray(z, dtype=float).reshape(2),
                                np.asarray(i, dtype=float).reshape(2)))
            valid = np.asarray(valid, dtype=bool).reshape(4)
            self._advance(step, float(t), now, tuple(y.tolist()), tuple(valid.tolist()))
        if self._last_output is None:
            self._last_output = self._output()
        return self._last_output

    def answer(self, step: int, t: float, y, valid, *, now: Optional[float] = None
               ) -> ControlReport:
        """
        :meth:`update` for a caller that wants the step's scalars only (the node).

        The same step, state and values as :meth:`update`, with less done around the
        kernel: no array is copied and no name looked up.

        Parameters
        ----------
        step : int
            Control step k of the measurement (as in :meth:`update`).
        t : float
            Stamp of the measurement [s].
        y : tuple of 4 float
            Measured [z_front, z_rear, I_front, I_rear] [m, m, A, A].
        valid : tuple of 4 bool
            Their validity.
        now : float, optional
            The caller's clock [s] (as in :meth:`update`).

        Returns
        -------
        ControlReport

        Raises
        ------
        ControllerStepError
            As :meth:`update`.

        """
        step = self._check_step(step)
        if step == self._last_step:
            return self._last_report
        return self._advance(step, float(t), now, y, valid)

    def _check_step(self, step) -> int:
        """Return ``step`` as an int; raise ControllerStepError when it went backwards."""
        step = int(step)
        if self._last_step is not None and step < self._last_step:
            raise ControllerStepError(f'step {step} after step {self._last_step}')
        return step

    def _advance(self, step: int, t: float, now, y, valid) -> ControlReport:
        """Run the step (:func:`controller_answer`), record a switch, return the report."""
        handle = self._handle
        if handle is None:
            handle = self._handle = make_controller_handle(
                self._cfg, self._state, self.arrays.parts, self._y, self._valid, self._out,
                self._estimate)
            self._answer = bound(controller_answer, handle, 0.0, 0.0, 1, (0.0,) * 4,
                                 (True,) * 4)
        gap = 1 if self._last_step is None else step - self._last_step
        report = _make_report(self._answer(
            handle, t, math.nan if now is None else float(now), gap, y, valid))
        if report.switch_count != len(self._switches):
            self._switches.append(SwitchRecord(
                report.last_switch_time, report.previous_strategy, report.strategy, step,
                self._fields['jump'][0].copy()))
        self._last_step = step
        self._last_t = t
        self._last_report = report
        self._last_output = None            # made by update() when asked
        return report

    def _output(self) -> ControlOutput:
        """Return the :class:`ControlOutput` of the last step (copies of the buffers)."""
        report = self._last_report
        voltage, demand, saturated, errors, used = (array.copy() for array in self._out)
        strategy = report.strategy
        names, units = ERRORS[strategy]
        return ControlOutput(
            self._last_step, self._last_t, strategy, voltage, demand, saturated,
            report.failsafe_active, report.measurement_valid, used,
            report.invalid_measurements, report.stale_measurements, names, errors, units,
            self._state_estimate.copy(), report.z_cm_estimate, report.pitch_estimate,
            report.previous_strategy, report.last_switch_time, report.switch_count)

    @property
    def previous_strategy(self) -> str:
        """Return the outgoing strategy of the last switch ('' before the first)."""
        return _previous_name(self._field('previous'))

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
