"""
Controller facade: one object that runs the active strategy, switches bumplessly, fails safe.

Per control step :meth:`Controller.update` takes the sensor reading of that step and returns
the coil voltages for the next control period with everything the status message reports.
Chains (``docs/control.md``):

* ``pid``: measured end heights -> one filtered PID per end (Eq. 38/39) -> current-deviation
  demand + equilibrium bias current -> PI current loop on the measured current -> voltage.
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
from ..linearization import analytic_linear_model
from ..params import MsbsParams
from . import STRATEGIES
from .current_loop import CurrentLoop
from .estimator import SteadyStateKalman
from .feedback_decoupling import FeedbackDecouplingController
from .gains import ControllerGains, default_gains, DecouplingGains, GainError
from .geometric import geometric_features, GeometricController
from .pid import Pid

__all__ = [
    'ControlOutput',
    'Controller',
    'ControllerStepError',
    'EstimatorSettings',
    'SetpointError',
    'SwitchRecord',
    'TRANSFER_FADE_TIME',
    'TRANSFER_INTEGRAL_LIMIT',
    'UnknownStrategyError',
]

#: Bumpless transfer into pid or geometric (docs/control.md, "Switching out of a limit cycle"):
#: the incoming integrators take over at most TRANSFER_INTEGRAL_LIMIT per channel [A of
#: current-deviation demand]; the rest of the difference between the outgoing command and the
#: incoming strategy's own output is added to the demand and fades with TRANSFER_FADE_TIME [s].
#: The switch is exact at its step either way; out of the pid limit cycle, where the
#: instantaneous command is an extreme of the oscillation, the excess no longer sits in the slow
#: geometric pitch integrator for seconds.
TRANSFER_INTEGRAL_LIMIT = 0.1
TRANSFER_FADE_TIME = 0.05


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
        self._plausible = np.array([travel, travel, 2.0 * self.i_max, 2.0 * self.i_max])
        self._strategy = strategy
        self._previous = ''
        self._switch_time = 0.0
        self._switches = []
        self._pending = None
        self._last_step = None
        self._last_output = None
        self._invalid = 0
        self._stale = 0
        self._t_valid = None
        self._failsafe = False
        self._needs_init = False
        self._last_voltage = None
        self._last_demand_dev = np.zeros(2)
        self._fade = None
        self._fade_gain = math.exp(-self.dt / TRANSFER_FADE_TIME)
        self.current_loop = CurrentLoop(
            self.gains.current_loop, dt=self.dt,
            inductance=[params.coils.inductance_front, params.coils.inductance_rear],
            resistance=[params.coils.resistance_front, params.coils.resistance_rear],
            v_max=self.v_max)
        self._build_model(setpoints)
        self._last_voltage = self.u_op.copy()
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
        pitch = math.asin(ratio)                                         # inverse of Eq. 13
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
        lo = -self.i_max - self.bias
        hi = self.i_max - self.bias
        if hasattr(self, 'pid'):
            self.pid.set_limits(lo, hi)
            self.geometric.set_limits(lo, hi)
            fd_integral = self.decoupling.integral
        else:
            self.pid = Pid([self.gains.pid] * 2, dt=self.dt, output_min=lo, output_max=hi)
            self.geometric = GeometricController(
                self.gains.geometric, magnet_length=self.length, dt=self.dt,
                deviation_min=lo, deviation_max=hi)
            fd_integral = None
        self.decoupling = FeedbackDecouplingController(
            lin.A, lin.B, lin.C, gains=self.gains.feedback_decoupling, dt=self.dt)
        if fd_integral is not None:
            self.decoupling.initialise_integral(fd_integral)
        s = self.estimator_settings
        self.estimator = SteadyStateKalman(
            lin.A, lin.B, x_op=self.x_op, u_op=self.u_op, dt=self.dt,
            position_std=s.position_std, current_std=s.current_std,
            acceleration_std=s.acceleration_std, current_process_std=s.current_process_std,
            latency_steps=s.latency_steps)
        if old_estimator is not None:
            self.estimator.reset(x0=old_estimator.delayed_state, inputs=old_estimator.inputs,
                                 initialised=old_estimator.initialised)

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

    # ------------------------------------------------------------------ strategy
    @staticmethod
    def _check_strategy(strategy):
        if strategy not in STRATEGIES:
            raise UnknownStrategyError(
                f'unknown strategy {strategy!r}; valid values: {", ".join(STRATEGIES)}')

    @property
    def strategy(self) -> str:
        """Return the active strategy name; a pending switch already counts."""
        return self._pending[0] if self._pending else self._strategy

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
        if strategy == self._strategy:
            self._pending = None
            return True
        self._pending = (strategy, float(t))
        return True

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
        self.gains = updated
        self.pid.set_gains([updated.pid] * 2)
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
        valid = np.asarray(valid, dtype=bool).reshape(4) & (np.abs(y) <= self._plausible)
        if now is not None and math.isfinite(float(now)) \
                and t - float(now) > self.max_measurement_age:
            valid = np.zeros(4, dtype=bool)    # stamped in the future: not a measurement
        gap = 1 if self._last_step is None else step - self._last_step
        est = self.estimator.update(y, valid, steps=gap)
        used = est.used
        all_valid = bool(np.all(used))
        if not all_valid:
            self._invalid += 1
        if self._t_valid is None:
            self._t_valid = t
        if used[0] and used[1]:
            self._t_valid = t
        age = t - self._t_valid
        if now is not None and math.isfinite(float(now)):
            age = max(age, float(now) - t)
        stale = age > self.max_measurement_age
        x_hat = est.state
        z_use = np.where(used[:2], y[:2], x_hat[[0, 3]])
        i_use = np.where(used[2:], y[2:], x_hat[[2, 5]])
        rate = x_hat[[1, 4]]
        if stale:
            self._stale += 1
            out = self._failsafe_output()
        else:
            if self._pending is not None:
                out = self._apply_switch(step, z_use, i_use, rate, est.deviation)
            else:
                if self._needs_init:
                    self._initialise(self._strategy, self._last_voltage, None, z_use, i_use,
                                     rate, est.deviation)
                    self._needs_init = False
                out = self._run(self._strategy, z_use, i_use, est.deviation)
            voltage = out[0]
            if not np.all(np.isfinite(voltage)):
                out = self._failsafe_output()
            else:
                self._failsafe = False
        voltage, demand, saturated, errors = out
        self._last_voltage = voltage.copy()
        self.estimator.push_input(voltage)
        names, units = _ERRORS[self._strategy]
        features = geometric_features(x_hat[0], x_hat[3], self.length)
        output = ControlOutput(
            step=step, t=t, strategy=self._strategy, voltage=voltage, current_demand=demand,
            voltage_saturated=saturated, failsafe_active=self._failsafe,
            measurement_valid=all_valid, channels_used=used.copy(),
            invalid_measurements=self._invalid, stale_measurements=self._stale,
            error_names=names, errors=errors, error_units=units, state_estimate=x_hat,
            z_cm_estimate=float(features[0]), pitch_estimate=float(features[1]),
            previous_strategy=self._previous, last_switch_time=self._switch_time,
            switch_count=len(self._switches))
        self._last_step = step
        self._last_output = output
        return output

    def _failsafe_output(self):
        self._failsafe = True
        self._needs_init = True
        voltage = np.clip(self.u_op, -self.v_max, self.v_max)
        names, _ = _ERRORS[self._strategy]
        return (voltage.copy(), np.full(2, np.nan), np.zeros(2, dtype=bool),
                np.full(len(names), np.nan))

    def _apply_switch(self, step, z, i, rate, x_dev):
        new, t_request = self._pending
        old = self._strategy
        self._pending = None
        if self._needs_init:
            self._initialise(old, self._last_voltage, None, z, i, rate, x_dev)
            self._needs_init = False
        outgoing = self._run(old, z, i, x_dev)
        demand_dev = None if old == 'feedback_decoupling' else outgoing[1] - self.bias
        self._initialise(new, outgoing[0], demand_dev, z, i, rate, x_dev)
        self._strategy = new
        incoming = self._run(new, z, i, x_dev)
        self._previous = old
        self._switch_time = t_request
        self._switches.append(SwitchRecord(t_request, old, new, step,
                                           incoming[0] - outgoing[0]))
        return incoming

    def _initialise(self, strategy, voltage, demand_dev, z, i, rate, x_dev):
        """Initialise ``strategy`` so that it continues from ``voltage`` (bumpless)."""
        voltage = np.asarray(voltage, dtype=float)
        if strategy == 'feedback_decoupling':
            self._fade = None
            self.decoupling.initialise(voltage_deviation=voltage - self.u_op, x=x_dev,
                                       r=self.r_dev)
            return
        if demand_dev is None:
            demand_dev = np.asarray(i, dtype=float) - self.bias
        self.current_loop.initialise(voltage=voltage, demand=self.bias + demand_dev,
                                     current=i)
        if strategy == 'pid':
            self.pid.initialise(output=demand_dev, error=self.setpoints - z, measurement=z,
                                rate=rate, integral_limit=TRANSFER_INTEGRAL_LIMIT)
            own = self.pid.preview(self.setpoints - z, z)
        else:
            self.geometric.initialise(current_deviation=demand_dev, z=z,
                                      reference=self.setpoints, rate=rate,
                                      integral_limit=TRANSFER_INTEGRAL_LIMIT)
            own = self.geometric.preview(z, self.setpoints)
        self._fade = np.asarray(demand_dev, dtype=float) - own

    def _run(self, strategy, z, i, x_dev):
        """Advance ``strategy`` one step: (voltage, demand, saturated, errors)."""
        if strategy == 'feedback_decoupling':
            du = self.decoupling.preview(x_dev, self.r_dev)
            unclipped = self.u_op + du
            saturated = np.abs(unclipped) > self.v_max
            out = self.decoupling.update(x_dev, self.r_dev, integrate=not np.any(saturated))
            voltage = np.clip(self.u_op + out.voltage_deviation, -self.v_max, self.v_max)
            return voltage, np.full(2, np.nan), saturated, out.error
        if strategy == 'pid':
            out = self.pid.update(self.setpoints - z, z)                 # Eq. 38/39 per end
            demand_dev = out.output
            errors = z - self.setpoints
        else:
            out = self.geometric.update(z, self.setpoints)               # Eq. 30-37
            demand_dev = out.current_deviation
            errors = out.error
        if self._fade is not None:
            demand_dev = demand_dev + self._fade
            self._fade = self._fade * self._fade_gain
            if np.all(np.abs(self._fade) < 1e-9):
                self._fade = None
        demand = self.bias + demand_dev
        loop = self.current_loop.update(demand, i)
        return loop.voltage, demand, loop.saturated, errors
