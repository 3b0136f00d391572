"""
Discrete filtered PID with anti-windup and output limits (the form of Eq. 38/39).

Continuous law per channel (Eq. 38): U = kp E + (ki / s) E - kd N s / (s + N) Y, i.e. the
paper's kp + ki/s + kd N / (1 + N/s) with the derivative acting on the measurement Y instead
of the error E = R - Y (no derivative kick on setpoint changes; identical for a constant
setpoint). Discretised at the control period T:

* derivative filter, backward Euler (stable for every N T):
  D_k = (D_{k-1} - kd N (y_k - y_{k-1})) / (1 + N T);
* integrator, forward Euler, stored as its contribution to the output (a change of ki never
  kicks the output): I_{k+1} = I_k + T ki e_k + anti-windup term;
* output u_k = clip(kp (b r_k - y_k) + I_k + D_k, u_min, u_max), r_k = e_k + y_k: the
  setpoint weight b (ISA two-degree-of-freedom PID, Astrom and Hagglund) scales the
  reference in the proportional term only; b = 1 (the default) is kp e_k. The integrator
  always acts on the full error, so the steady state is the same for every b, and so is
  the response to loads and initial offsets; b only shapes the reference response.

Anti-windup strategies (names of ros2_control control_toolbox ``AntiWindupStrategy``):
``back_calculation`` adds T (u_k - v_k) / T_t to the integrator (v_k the unclipped output,
T_t the tracking time constant); ``conditional_integration`` freezes the integrator while
the output is clipped and the error drives it further into the limit; ``none``.
"""

from typing import NamedTuple, Sequence

import numpy as np

from ..jit import kernel, record_type
from .gains import ANTI_WINDUP_STRATEGIES, PID_OUTPUTS, PidGains

__all__ = ['OUT_VOLTAGE', 'Pid', 'PidArrays', 'PidConfig', 'PidConfigRecord', 'PidOutput',
           'PidRecord', 'PidState', 'PidStateRecord', 'pid_derivative', 'pid_preview',
           'pid_record', 'pid_start', 'pid_step']

#: Output code of :attr:`PidConfig.output` for a coil-voltage output.
OUT_VOLTAGE = PID_OUTPUTS.index('voltage')
#: Anti-windup codes of :attr:`PidConfig.anti_windup` (index in ANTI_WINDUP_STRATEGIES).
AW_BACK_CALCULATION = ANTI_WINDUP_STRATEGIES.index('back_calculation')
AW_CONDITIONAL = ANTI_WINDUP_STRATEGIES.index('conditional_integration')


class PidConfig(NamedTuple):
    """Configuration of a multi-channel PID, one entry per channel (arrays, updated in place)."""

    #: Proportional gain kp, (n,).
    kp: np.ndarray
    #: Integral gain ki [1/s], (n,).
    ki: np.ndarray
    #: Derivative gain kd [s], (n,).
    kd: np.ndarray
    #: Derivative filter coefficient N [1/s], (n,).
    n: np.ndarray
    #: Back-calculation tracking time T_t [s], (n,).
    tracking_time: np.ndarray
    #: Anti-windup code (index in ANTI_WINDUP_STRATEGIES), int64 (n,).
    anti_windup: np.ndarray
    #: Output code (index in PID_OUTPUTS; read by the ``pid`` strategy only), int64 (n,).
    output: np.ndarray
    #: Setpoint weight b of the proportional term, (n,).
    setpoint_weight: np.ndarray
    #: Lower output limit, (n,).
    output_min: np.ndarray
    #: Upper output limit, (n,).
    output_max: np.ndarray


class PidState(NamedTuple):
    """State of a multi-channel PID (arrays, updated in place)."""

    #: Integrator contribution I to the output, (n,).
    integral: np.ndarray
    #: Filtered derivative D, (n,).
    derivative: np.ndarray
    #: Previous measurement, (n,).
    y_prev: np.ndarray
    #: A previous measurement exists, bool (1,).
    has_prev: np.ndarray


class PidArrays(NamedTuple):
    """A PID as :func:`pid_step` takes it."""

    cfg: PidConfig
    state: PidState


#: The records (:func:`msbs_core.jit.record_type`) of a PID's configuration and state, and of
#: both: what the controller's handle holds (:func:`pid_record`).
PidConfigRecord = record_type(PidConfig, 'PidConfigRecord')
PidStateRecord = record_type(PidState, 'PidStateRecord')
PidRecord = record_type(PidArrays, 'PidRecord')


@kernel
def pid_record(pid):
    """Return the :data:`PidRecord` of the :class:`PidArrays` ``pid`` (the same arrays)."""
    return PidRecord(PidConfigRecord(*pid.cfg), PidStateRecord(*pid.state))


class PidOutput(NamedTuple):
    """Output of one :meth:`Pid.update`."""

    #: Clipped output per channel, shape (n,).
    output: np.ndarray
    #: Unclipped output per channel, shape (n,).
    unclipped: np.ndarray
    #: The output was clipped, per channel, shape (n,).
    saturated: np.ndarray


@kernel(inline=True)
def pid_derivative(cfg, state, dt, k, y):
    """
    Return the filtered derivative term D_k of channel ``k`` for measurement ``y``.

    Backward Euler of Eq. 38's kd N s / (s + N) on the measurement; before the first
    measurement the stored D is returned unchanged.
    """
    if not state.has_prev[0]:
        return state.derivative[k]
    nt = cfg.n[k] * dt
    return (state.derivative[k] - cfg.kd[k] * cfg.n[k] * (y - state.y_prev[k])) / (1.0 + nt)


@kernel(inline=True)
def pid_proportional(cfg, k, error, y):
    """Return the proportional term kp (b r - y) of channel ``k`` (r = error + y)."""
    b = cfg.setpoint_weight[k]
    if b == 1.0:
        return cfg.kp[k] * error
    return cfg.kp[k] * (b * (error + y) - y)


@kernel(inline=True)
def pid_step(pid, dt, error, y, output, unclipped, saturated):
    """
    Advance a multi-channel PID one control period, in place (Eq. 38/39).

    Parameters
    ----------
    pid : PidArrays
        Configuration and state (updated).
    dt : float
        Control period [s].
    error, y : ndarray, shape (n,)
        Control error r - y and measurement y.
    output, unclipped : ndarray, shape (n,)
        Written: clipped and unclipped output.
    saturated : ndarray of bool, shape (n,)
        Written: the output was clipped.

    """
    cfg = pid.cfg
    state = pid.state
    n = error.shape[0]
    for k in range(n):
        d = pid_derivative(cfg, state, dt, k, y[k])
        state.derivative[k] = d
        state.y_prev[k] = y[k]
        u = pid_proportional(cfg, k, error[k], y[k]) + state.integral[k] + d
        lo = cfg.output_min[k]
        hi = cfg.output_max[k]
        o = u
        if o < lo:
            o = lo
        if o > hi:
            o = hi
        output[k] = o
        unclipped[k] = u
        saturated[k] = o != u
        step = dt * cfg.ki[k] * error[k]
        aw = cfg.anti_windup[k]
        if aw == AW_BACK_CALCULATION:
            step += dt * (o - u) / cfg.tracking_time[k]
        elif aw == AW_CONDITIONAL and o != u:
            if (u > hi and step > 0.0) or (u < lo and step < 0.0):
                step = 0.0
        state.integral[k] = state.integral[k] + step
    state.has_prev[0] = True


@kernel
def pid_start(pid, dt, integral, measurement, rate):
    """
    Start a multi-channel PID from a measured state, in place (:meth:`Pid.start`).

    The integrator takes ``integral``, the derivative filter its steady state for the
    estimated ``rate``, D = -kd * rate (pre-scaled by 1 + N T, which the next step with this
    ``measurement`` divides out), and ``measurement`` becomes the previous input.
    """
    cfg = pid.cfg
    state = pid.state
    for k in range(integral.shape[0]):
        d_now = -cfg.kd[k] * rate[k]
        state.derivative[k] = d_now * (1.0 + cfg.n[k] * dt)
        state.y_prev[k] = measurement[k]
        state.integral[k] = integral[k]
    state.has_prev[0] = True


@kernel
def pid_preview(pid, dt, error, y, output):
    """Write the unclipped output :func:`pid_step` would give into ``output``; no state change."""
    cfg = pid.cfg
    state = pid.state
    for k in range(error.shape[0]):
        output[k] = (pid_proportional(cfg, k, error[k], y[k]) + state.integral[k]
                     + pid_derivative(cfg, state, dt, k, y[k]))


class Pid:
    """
    Independent filtered PIDs, one per channel, stepped together.

    The state lives in arrays updated in place by the kernel :func:`pid_step` (the same
    kernel runs in the compiled offline loop, :mod:`msbs_core.fast_loop`).

    Parameters
    ----------
    gains : sequence of PidGains
        One gain set per channel.
    dt : float
        Control period T [s], > 0.
    output_min, output_max : array_like, shape (n,)
        Output limits per channel (output_min < output_max).

    """

    def __init__(self, gains: Sequence[PidGains], *, dt: float, output_min, output_max):
        """Store the gains and limits and reset the state."""
        if not dt > 0.0:
            raise ValueError(f'dt must be > 0, got {dt!r}')
        self.dt = float(dt)
        self._cfg = None
        self.set_gains(gains)
        self.set_limits(output_min, output_max)
        n = self.n_channels
        self._state = PidState(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(1, dtype=bool))
        self.reset()

    @property
    def n_channels(self) -> int:
        """Return the number of channels."""
        return len(self._gains)

    @property
    def arrays(self) -> PidArrays:
        """Return the configuration and state :func:`pid_step` takes (updated in place)."""
        return PidArrays(self._cfg, self._state)

    def set_gains(self, gains: Sequence[PidGains]):
        """Replace the gains (the integrator contribution is kept: no kick from ki)."""
        gains = tuple(gains)
        if not gains or not all(isinstance(g, PidGains) for g in gains):
            raise ValueError('gains must be a non-empty sequence of PidGains')
        if hasattr(self, '_gains') and len(gains) != len(self._gains):
            raise ValueError('the number of channels cannot change')
        self._gains = gains
        values = dict(
            kp=[g.kp for g in gains], ki=[g.ki for g in gains], kd=[g.kd for g in gains],
            n=[g.n for g in gains], tracking_time=[g.tracking_time for g in gains],
            anti_windup=[ANTI_WINDUP_STRATEGIES.index(g.anti_windup) for g in gains],
            output=[PID_OUTPUTS.index(g.output) for g in gains],
            setpoint_weight=[g.setpoint_weight for g in gains])
        if self._cfg is None:
            count = len(gains)
            self._cfg = PidConfig(
                **{name: np.array(v, dtype=np.int64 if name in ('anti_windup', 'output')
                                  else float) for name, v in values.items()},
                output_min=np.zeros(count), output_max=np.zeros(count))
        else:
            for name, v in values.items():
                getattr(self._cfg, name)[:] = v

    def set_limits(self, output_min, output_max):
        """Set the output limits, arrays of shape (n,)."""
        lo = np.broadcast_to(np.asarray(output_min, dtype=float), (self.n_channels,)).copy()
        hi = np.broadcast_to(np.asarray(output_max, dtype=float), (self.n_channels,)).copy()
        if not np.all(lo < hi):
            raise ValueError(f'output_min {lo} must be < output_max {hi}')
        self._cfg.output_min[:] = lo
        self._cfg.output_max[:] = hi

    @property
    def gains(self):
        """Return the gain sets, one per channel."""
        return self._gains

    @property
    def integral(self) -> np.ndarray:
        """Return the integrator contribution to the output, shape (n,)."""
        return self._state.integral.copy()

    def reset(self):
        """Zero the integrator and the derivative filter; forget the last measurement."""
        for values in self._state[:3]:
            values[:] = 0.0
        self._state.has_prev[0] = False

    def initialise(self, *, output, error, measurement, rate, integral_limit=None):
        """
        Set the state so that the output for (error, measurement) equals ``output``.

        Used for bumpless transfer: the derivative term of the next :meth:`update` with this
        measurement is the filter's steady state for the given rate, D = -kd * rate, and the
        integrator takes the rest, so that update returns ``output`` (before clipping).

        Parameters
        ----------
        output : array_like, shape (n,)
            Output the controller must produce now (unclipped).
        error : array_like, shape (n,)
            Control error r - y now.
        measurement : array_like, shape (n,)
            Measurement y now (the derivative filter's previous input).
        rate : array_like, shape (n,)
            Estimated dy/dt now [unit/s].
        integral_limit : float, optional
            Bound on the magnitude of the integrator taken over [output unit]. An integrator
            that must hold more than a steady state can need (a switch out of a limit cycle)
            is clipped, and the transfer is then not exactly bumpless.

        """
        cfg, state = self._cfg, self._state
        output = np.asarray(output, dtype=float)
        error = np.asarray(error, dtype=float)
        d_now = -cfg.kd * np.asarray(rate, dtype=float)
        # the next update() with this measurement filters D to D / (1 + N T): pre-scale
        state.derivative[:] = d_now * (1.0 + cfg.n * self.dt)
        state.y_prev[:] = np.asarray(measurement, dtype=float)
        state.has_prev[0] = True
        y = np.asarray(measurement, dtype=float)
        proportional = np.array([pid_proportional(cfg, k, float(error[k]), float(y[k]))
                                 for k in range(self.n_channels)])
        integral = output - proportional - d_now
        if integral_limit is not None:
            integral = np.clip(integral, -float(integral_limit), float(integral_limit))
        state.integral[:] = integral

    def start(self, *, integral, measurement, rate):
        """
        Start from a measured state: integrator = ``integral``, derivative filter settled.

        Used by the controller's transfer (``docs/control.md``, "Switching"): the integrator
        takes the load the loop must hold at its setpoint, the derivative filter its steady
        state for the estimated rate, D = -kd * rate, and the proportional term acts on the
        measured error; nothing of another law's instantaneous output is inherited.

        Parameters
        ----------
        integral : array_like, shape (n,)
            Integrator contribution to the output [output unit].
        measurement : array_like, shape (n,)
            Measurement y now.
        rate : array_like, shape (n,)
            Estimated dy/dt now [unit/s].

        """
        n = self.n_channels
        pid_start(self.arrays, self.dt,
                  *(np.asarray(v, dtype=float).reshape(n) for v in (integral, measurement, rate)))

    def set_integral(self, integral):
        """Set the integrator contribution to the output [output unit], shape (n,)."""
        self._state.integral[:] = np.asarray(integral, dtype=float)

    def preview(self, error, measurement) -> np.ndarray:
        """Return the unclipped output update() would give, without changing the state."""
        n = self.n_channels
        output = np.empty(n)
        pid_preview(self.arrays, self.dt, np.asarray(error, dtype=float).reshape(n),
                    np.asarray(measurement, dtype=float).reshape(n), output)
        return output

    def update(self, error, measurement) -> PidOutput:
        """
        Advance one control period (:func:`pid_step`).

        Parameters
        ----------
        error : array_like, shape (n,)
            Control error e = r - y.
        measurement : array_like, shape (n,)
            Measurement y (the derivative acts on it).

        Returns
        -------
        PidOutput

        """
        n = self.n_channels
        error = np.asarray(error, dtype=float).reshape(n)
        y = np.asarray(measurement, dtype=float).reshape(n)
        output = np.empty(n)
        unclipped = np.empty(n)
        saturated = np.empty(n, dtype=bool)
        pid_step(self.arrays, self.dt, error, y, output, unclipped, saturated)
        return PidOutput(output, unclipped, saturated)
