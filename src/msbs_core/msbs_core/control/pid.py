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

from ..jit import kernel
from .gains import ANTI_WINDUP_STRATEGIES, PID_OUTPUTS, PidGains

__all__ = ['OUT_VOLTAGE', 'Pid', 'PidOutput', 'pid_derivative', 'pid_step']

#: Rows of a PID's gain array (shape (8, n)): kp, ki, kd, N, tracking time T_t, anti-windup
#: code (the index in :data:`ANTI_WINDUP_STRATEGIES`: 0 none, 1 back_calculation,
#: 2 conditional_integration), output code (the index in :data:`PID_OUTPUTS`: 0 current,
#: 1 voltage; read by the ``pid`` strategy only), setpoint weight b.
G_KP, G_KI, G_KD, G_N, G_TT, G_AW, G_OUT, G_B = range(8)
OUT_VOLTAGE = PID_OUTPUTS.index('voltage')
#: Rows of a PID's state array (shape (3, n)): integrator contribution I, filtered
#: derivative D, previous measurement y_prev.
S_I, S_D, S_Y = range(3)
AW_BACK_CALCULATION = ANTI_WINDUP_STRATEGIES.index('back_calculation')
AW_CONDITIONAL = ANTI_WINDUP_STRATEGIES.index('conditional_integration')


class PidOutput(NamedTuple):
    """Output of one :meth:`Pid.update`."""

    #: Clipped output per channel, shape (n,).
    output: np.ndarray
    #: Unclipped output per channel, shape (n,).
    unclipped: np.ndarray
    #: The output was clipped, per channel, shape (n,).
    saturated: np.ndarray


@kernel
def pid_derivative(gains, state, has_prev, dt, k, y):
    """
    Return the filtered derivative term D_k of channel ``k`` for measurement ``y``.

    Backward Euler of Eq. 38's kd N s / (s + N) on the measurement; before the first
    measurement the stored D is returned unchanged.
    """
    if not has_prev[0]:
        return state[S_D, k]
    nt = gains[G_N, k] * dt
    return (state[S_D, k] - gains[G_KD, k] * gains[G_N, k] * (y - state[S_Y, k])) / (1.0 + nt)


@kernel
def pid_proportional(gains, k, error, y):
    """Return the proportional term kp (b r - y) of channel ``k`` (r = error + y)."""
    b = gains[G_B, k]
    if b == 1.0:
        return gains[G_KP, k] * error
    return gains[G_KP, k] * (b * (error + y) - y)


@kernel
def pid_step(gains, limits, state, has_prev, dt, error, y, output, unclipped, saturated):
    """
    Advance a multi-channel PID one control period, in place (Eq. 38/39).

    Parameters
    ----------
    gains : ndarray, shape (8, n)
        Rows ``G_KP`` .. ``G_B``.
    limits : ndarray, shape (2, n)
        Output limits, rows min and max.
    state : ndarray, shape (3, n)
        Rows ``S_I``, ``S_D``, ``S_Y``; updated.
    has_prev : ndarray of bool, shape (1,)
        A previous measurement exists; set.
    dt : float
        Control period [s].
    error, y : ndarray, shape (n,)
        Control error r - y and measurement y.
    output, unclipped : ndarray, shape (n,)
        Written: clipped and unclipped output.
    saturated : ndarray of bool, shape (n,)
        Written: the output was clipped.

    """
    n = error.shape[0]
    for k in range(n):
        d = pid_derivative(gains, state, has_prev, dt, k, y[k])
        state[S_D, k] = d
        state[S_Y, k] = y[k]
        u = pid_proportional(gains, k, error[k], y[k]) + state[S_I, k] + d
        lo = limits[0, k]
        hi = limits[1, k]
        o = u
        if o < lo:
            o = lo
        if o > hi:
            o = hi
        output[k] = o
        unclipped[k] = u
        saturated[k] = o != u
        step = dt * gains[G_KI, k] * error[k]
        aw = int(gains[G_AW, k])
        if aw == AW_BACK_CALCULATION:
            step += dt * (o - u) / gains[G_TT, k]
        elif aw == AW_CONDITIONAL and o != u:
            if (u > hi and step > 0.0) or (u < lo and step < 0.0):
                step = 0.0
        state[S_I, k] = state[S_I, k] + step
    has_prev[0] = True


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
        self._g = None
        self.set_gains(gains)
        self._limits = np.zeros((2, self.n_channels))
        self.set_limits(output_min, output_max)
        self._state = np.zeros((3, self.n_channels))
        self._has_prev = np.zeros(1, dtype=bool)
        self.reset()

    @property
    def n_channels(self) -> int:
        """Return the number of channels."""
        return len(self._gains)

    @property
    def arrays(self):
        """Return (gains, limits, state, has_prev): the arrays :func:`pid_step` updates."""
        return self._g, self._limits, self._state, self._has_prev

    def set_gains(self, gains: Sequence[PidGains]):
        """Replace the gains (the integrator contribution is kept: no kick from ki)."""
        gains = tuple(gains)
        if not gains or not all(isinstance(g, PidGains) for g in gains):
            raise ValueError('gains must be a non-empty sequence of PidGains')
        if hasattr(self, '_gains') and len(gains) != len(self._gains):
            raise ValueError('the number of channels cannot change')
        self._gains = gains
        table = np.array([[g.kp, g.ki, g.kd, g.n, g.tracking_time,
                           ANTI_WINDUP_STRATEGIES.index(g.anti_windup),
                           PID_OUTPUTS.index(g.output), g.setpoint_weight]
                          for g in gains], dtype=float).T
        if self._g is None:
            self._g = table
        else:
            self._g[:] = table

    def set_limits(self, output_min, output_max):
        """Set the output limits, arrays of shape (n,)."""
        lo = np.broadcast_to(np.asarray(output_min, dtype=float), (self.n_channels,)).copy()
        hi = np.broadcast_to(np.asarray(output_max, dtype=float), (self.n_channels,)).copy()
        if not np.all(lo < hi):
            raise ValueError(f'output_min {lo} must be < output_max {hi}')
        self._limits[0] = lo
        self._limits[1] = hi

    @property
    def gains(self):
        """Return the gain sets, one per channel."""
        return self._gains

    @property
    def integral(self) -> np.ndarray:
        """Return the integrator contribution to the output, shape (n,)."""
        return self._state[S_I].copy()

    def reset(self):
        """Zero the integrator and the derivative filter; forget the last measurement."""
        self._state[:] = 0.0
        self._has_prev[0] = False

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
        g = self._g
        output = np.asarray(output, dtype=float)
        error = np.asarray(error, dtype=float)
        d_now = -g[G_KD] * np.asarray(rate, dtype=float)
        # the next update() with this measurement filters D to D / (1 + N T): pre-scale
        self._state[S_D] = d_now * (1.0 + g[G_N] * self.dt)
        self._state[S_Y] = np.asarray(measurement, dtype=float)
        self._has_prev[0] = True
        y = np.asarray(measurement, dtype=float)
        proportional = np.array([pid_proportional(g, k, float(error[k]), float(y[k]))
                                 for k in range(self.n_channels)])
        integral = output - proportional - d_now
        if integral_limit is not None:
            integral = np.clip(integral, -float(integral_limit), float(integral_limit))
        self._state[S_I] = integral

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
        g = self._g
        d_now = -g[G_KD] * np.asarray(rate, dtype=float)
        self._state[S_D] = d_now * (1.0 + g[G_N] * self.dt)
        self._state[S_Y] = np.asarray(measurement, dtype=float)
        self._has_prev[0] = True
        self._state[S_I] = np.asarray(integral, dtype=float)

    def preview(self, error, measurement) -> np.ndarray:
        """Return the unclipped output update() would give, without changing the state."""
        error = np.asarray(error, dtype=float)
        y = np.asarray(measurement, dtype=float)
        d = np.array([pid_derivative(self._g, self._state, self._has_prev, self.dt, k,
                                     float(y[k])) for k in range(self.n_channels)])
        p = np.array([pid_proportional(self._g, k, float(error[k]), float(y[k]))
                      for k in range(self.n_channels)])
        return p + self._state[S_I] + d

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
        pid_step(self._g, self._limits, self._state, self._has_prev, self.dt, error, y,
                 output, unclipped, saturated)
        return PidOutput(output, unclipped, saturated)
