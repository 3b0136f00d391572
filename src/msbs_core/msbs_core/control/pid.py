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
* output u_k = clip(kp e_k + I_k + D_k, u_min, u_max).

Anti-windup strategies (names of ros2_control control_toolbox ``AntiWindupStrategy``):
``back_calculation`` adds T (u_k - v_k) / T_t to the integrator (v_k the unclipped output,
T_t the tracking time constant); ``conditional_integration`` freezes the integrator while
the output is clipped and the error drives it further into the limit; ``none``.
"""

from typing import NamedTuple, Sequence

import numpy as np

from .gains import PidGains

__all__ = ['Pid', 'PidOutput']


class PidOutput(NamedTuple):
    """Output of one :meth:`Pid.update`."""

    #: Clipped output per channel, shape (n,).
    output: np.ndarray
    #: Unclipped output per channel, shape (n,).
    unclipped: np.ndarray
    #: The output was clipped, per channel, shape (n,).
    saturated: np.ndarray


class Pid:
    """
    Independent filtered PIDs, one per channel, stepped together.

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
        self.set_gains(gains)
        self.set_limits(output_min, output_max)
        self.reset()

    @property
    def n_channels(self) -> int:
        """Return the number of channels."""
        return len(self._gains)

    def set_gains(self, gains: Sequence[PidGains]):
        """Replace the gains (the integrator contribution is kept: no kick from ki)."""
        gains = tuple(gains)
        if not gains or not all(isinstance(g, PidGains) for g in gains):
            raise ValueError('gains must be a non-empty sequence of PidGains')
        if hasattr(self, '_gains') and len(gains) != len(self._gains):
            raise ValueError('the number of channels cannot change')
        self._gains = gains
        self._kp = np.array([g.kp for g in gains])
        self._ki = np.array([g.ki for g in gains])
        self._kd = np.array([g.kd for g in gains])
        self._n = np.array([g.n for g in gains])
        self._tt = np.array([g.tracking_time for g in gains])
        self._aw = [g.anti_windup for g in gains]

    def set_limits(self, output_min, output_max):
        """Set the output limits, arrays of shape (n,)."""
        lo = np.broadcast_to(np.asarray(output_min, dtype=float), (self.n_channels,)).copy()
        hi = np.broadcast_to(np.asarray(output_max, dtype=float), (self.n_channels,)).copy()
        if not np.all(lo < hi):
            raise ValueError(f'output_min {lo} must be < output_max {hi}')
        self._lo, self._hi = lo, hi

    @property
    def gains(self):
        """Return the gain sets, one per channel."""
        return self._gains

    @property
    def integral(self) -> np.ndarray:
        """Return the integrator contribution to the output, shape (n,)."""
        return self._i.copy()

    def reset(self):
        """Zero the integrator and the derivative filter; forget the last measurement."""
        n = self.n_channels
        self._i = np.zeros(n)
        self._d = np.zeros(n)
        self._y_prev = None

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
        output = np.asarray(output, dtype=float)
        error = np.asarray(error, dtype=float)
        d_now = -self._kd * np.asarray(rate, dtype=float)
        # the next update() with this measurement filters D to D / (1 + N T): pre-scale
        self._d = d_now * (1.0 + self._n * self.dt)
        self._y_prev = np.asarray(measurement, dtype=float).copy()
        self._i = output - self._kp * error - d_now
        if integral_limit is not None:
            self._i = np.clip(self._i, -float(integral_limit), float(integral_limit))

    def preview(self, error, measurement) -> np.ndarray:
        """Return the unclipped output update() would give, without changing the state."""
        error = np.asarray(error, dtype=float)
        y = np.asarray(measurement, dtype=float)
        d = self._filtered_derivative(y)
        return self._kp * error + self._i + d

    def _filtered_derivative(self, y):
        if self._y_prev is None:
            return self._d
        nt = self._n * self.dt
        return (self._d - self._kd * self._n * (y - self._y_prev)) / (1.0 + nt)

    def update(self, error, measurement) -> PidOutput:
        """
        Advance one control period.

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
        error = np.asarray(error, dtype=float)
        y = np.asarray(measurement, dtype=float)
        self._d = self._filtered_derivative(y)                      # Eq. 38, D term
        self._y_prev = y.copy()
        unclipped = self._kp * error + self._i + self._d            # Eq. 38
        output = np.clip(unclipped, self._lo, self._hi)
        saturated = output != unclipped
        step = self.dt * self._ki * error
        for k, strategy in enumerate(self._aw):
            if strategy == 'back_calculation':
                step[k] += self.dt * (output[k] - unclipped[k]) / self._tt[k]
            elif strategy == 'conditional_integration' and saturated[k]:
                if (unclipped[k] > self._hi[k] and step[k] > 0.0) or \
                        (unclipped[k] < self._lo[k] and step[k] < 0.0):
                    step[k] = 0.0
        self._i = self._i + step
        return PidOutput(output, unclipped, saturated)
