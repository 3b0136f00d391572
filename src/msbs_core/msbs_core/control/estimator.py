"""
Steady-state Kalman filter of the Eq. 17 state from the sensor readings.

The feedback-decoupling law needs the full state X_v = [z_e1, dz_e1, I_vf, z_e5, dz_e5, I_vb]
(Eq. 17) but the sensors report quantized, noisy end heights and coil currents, possibly
``latency_steps`` control periods old. The filter runs on the controller's linear model
(Eq. 22) discretised with a zero-order hold at the control period (matrix exponential), with
the applied voltage commands (clipped at +-v_max) as known input:

    x_{k+1} = Ad x_k + Bd u_k + G w_k,    y_k = Cm x_{k-d} + n_k,

x, u deviations from the operating point, y = [z_e1, z_e5, I_vf, I_vb] (the sensor channel
order), d = ``latency_steps``. The gain is the steady-state Kalman gain of the discrete
algebraic Riccati equation. At step k the filter corrects its estimate of x_{k-d} with y_k and
predicts it forward over the d inputs applied since, so the estimate refers to step k.

An invalid or non-finite channel is not used: its innovation is set to zero (that channel
predicts only); the other channels are still used. With no valid channel the filter only
predicts. Design and tuning: ``docs/control.md``.
"""

from collections import deque
from typing import NamedTuple

import numpy as np
import scipy.linalg

__all__ = ['EstimatorOutput', 'MAX_GAP_STEPS', 'SteadyStateKalman', 'discretise',
           'measurement_matrix']

#: X_v indices of the sensor channels [z_front, z_rear, current_front, current_rear].
MEASURED_STATES = (0, 3, 2, 5)

#: Largest gap [control periods] propagated by :meth:`SteadyStateKalman.update` (0.1 s at 2 kHz;
#: a longer gap has made the measurement stale and the controller fail safe anyway).
MAX_GAP_STEPS = 200


def measurement_matrix() -> np.ndarray:
    """Return Cm mapping X_v to [z_e1, z_e5, I_vf, I_vb], shape (4, 6)."""
    cm = np.zeros((4, 6))
    for row, col in enumerate(MEASURED_STATES):
        cm[row, col] = 1.0
    return cm


def discretise(a, b, dt: float):
    """
    Return (Ad, Bd) of the zero-order-hold discretisation at period ``dt``.

    Parameters
    ----------
    a : array_like, shape (n, n)
        Continuous state matrix.
    b : array_like, shape (n, m)
        Continuous input matrix.
    dt : float
        Sample period [s].

    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    expm = scipy.linalg.expm(block * float(dt))
    return expm[:n, :n], expm[:n, n:]


class EstimatorOutput(NamedTuple):
    """Output of one :meth:`SteadyStateKalman.update`."""

    #: Estimated X_v at the current step (absolute, Eq. 17 units), shape (6,).
    state: np.ndarray
    #: Estimated deviation X_v - x_op, shape (6,).
    deviation: np.ndarray
    #: Channels used in this correction [z_front, z_rear, I_front, I_rear], shape (4,).
    used: np.ndarray


class SteadyStateKalman:
    """
    Steady-state Kalman filter with measurement latency compensation.

    Parameters
    ----------
    a, b : array_like, shapes (6, 6), (6, 2)
        Continuous linear model (deviations, Eq. 22).
    x_op : array_like, shape (6,)
        Operating point of the model (absolute X_v).
    u_op : array_like, shape (2,)
        Operating-point voltages [V].
    dt : float
        Control period [s].
    position_std : float
        Position measurement noise standard deviation [m] (quantization included).
    current_std : float
        Current measurement noise standard deviation [A].
    acceleration_std : float
        Process noise: unmodelled end acceleration, standard deviation per step [m/s^2].
    current_process_std : float
        Process noise on the coil currents, standard deviation per step [A].
    latency_steps : int
        Age of the measurements in control periods (the sensor's latency), >= 0.

    """

    def __init__(self, a, b, *, x_op, u_op, dt: float, position_std: float = 5.0e-6,
                 current_std: float = 0.01, acceleration_std: float = 0.5,
                 current_process_std: float = 2.0e-3, latency_steps: int = 1):
        """Discretise the model and solve the Riccati equation for the gain."""
        self.dt = float(dt)
        if int(latency_steps) != latency_steps or latency_steps < 0:
            raise ValueError(f'latency_steps must be an integer >= 0, got {latency_steps!r}')
        for name, value in (('position_std', position_std), ('current_std', current_std),
                            ('acceleration_std', acceleration_std),
                            ('current_process_std', current_process_std)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        self.latency_steps = int(latency_steps)
        self.x_op = np.asarray(x_op, dtype=float).reshape(6)
        self.u_op = np.asarray(u_op, dtype=float).reshape(2)
        self.ad, self.bd = discretise(a, b, self.dt)
        self.cm = measurement_matrix()
        t = self.dt
        g = np.zeros((6, 4))
        g[0, 0], g[1, 0] = 0.5 * t * t, t          # front end acceleration
        g[3, 1], g[4, 1] = 0.5 * t * t, t          # rear end acceleration
        g[2, 2] = 1.0
        g[5, 3] = 1.0
        w = np.diag([acceleration_std ** 2, acceleration_std ** 2,
                     current_process_std ** 2, current_process_std ** 2])
        q = g @ w @ g.T
        r = np.diag([position_std ** 2, position_std ** 2, current_std ** 2, current_std ** 2])
        p_prior = scipy.linalg.solve_discrete_are(self.ad.T, self.cm.T, q, r)
        s = self.cm @ p_prior @ self.cm.T + r
        self.gain = np.linalg.solve(s, self.cm @ p_prior).T          # P C^T S^-1, (6, 4)
        self.prior_covariance = p_prior
        self.reset()

    def reset(self, x0=None, inputs=None, initialised=None):
        """
        Restart: estimate at the operating point (or ``x0``), input history at u_op.

        Parameters
        ----------
        x0 : array_like, shape (6,), optional
            Absolute X_v of the delayed estimate to start from.
        inputs : sequence of array_like, optional
            Absolute voltages applied over the last ``latency_steps + 1`` periods, oldest
            first (see :attr:`inputs`); default u_op.
        initialised : bool, optional
            Whether the estimate already holds measured values (default: ``x0`` given).

        """
        self._xd = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float) - self.x_op
        history = [np.zeros(2)] * (self.latency_steps + 1)
        if inputs is not None:
            history = [np.asarray(u, dtype=float).reshape(2) - self.u_op for u in inputs]
            history = ([history[0]] * (self.latency_steps + 1) + history)[
                -(self.latency_steps + 1):]
        self._inputs = deque(history, maxlen=self.latency_steps + 1)
        self._initialised = (x0 is not None) if initialised is None else bool(initialised)
        self._x = self._predict_forward(self._xd)

    @property
    def initialised(self) -> bool:
        """Return True once a valid position measurement has been used."""
        return self._initialised

    @property
    def delayed_state(self) -> np.ndarray:
        """Return the absolute estimate of X_v at the step the last measurement showed."""
        return self.x_op + self._xd

    @property
    def inputs(self) -> list:
        """Return the absolute voltages of the input history, oldest first."""
        return [self.u_op + u for u in self._inputs]

    @property
    def state(self) -> np.ndarray:
        """Return the latest absolute estimate of X_v at the current step, shape (6,)."""
        return self.x_op + self._x

    @property
    def deviation(self) -> np.ndarray:
        """Return the latest estimated deviation X_v - x_op, shape (6,)."""
        return self._x.copy()

    def _predict_forward(self, xd):
        x = xd.copy()
        inputs = list(self._inputs)[1:]            # u_{k-d} .. u_{k-1}
        for u in inputs:
            x = self.ad @ x + self.bd @ u
        return x

    def push_input(self, voltage):
        """
        Record the voltage applied over the coming control period (after clipping) [V].

        Parameters
        ----------
        voltage : array_like, shape (2,)
            Absolute voltages [u_vf, u_vb] [V]; non-finite entries are taken as u_op.

        """
        u = np.asarray(voltage, dtype=float).reshape(2) - self.u_op
        u = np.where(np.isfinite(u), u, 0.0)
        self._inputs.append(u)

    def update(self, measurement, valid, steps: int = 1) -> EstimatorOutput:
        """
        Correct with the measurement of this step and predict to this step.

        Parameters
        ----------
        measurement : array_like, shape (4,)
            [z_front [m], z_rear [m], I_front [A], I_rear [A]] (absolute).
        valid : array_like of bool, shape (4,)
            Validity flags; a non-finite value is treated as invalid.
        steps : int
            Control periods since the previous update (>= 1). A real-time controller that
            could not answer every period gets the measurement of step k + steps after that
            of step k; the plant held the last command over the periods in between, so the
            estimate is first propagated over them with that input (at most
            ``MAX_GAP_STEPS``), then corrected as usual.

        Returns
        -------
        EstimatorOutput

        """
        for _ in range(min(max(int(steps), 1), MAX_GAP_STEPS + 1) - 1):
            self._xd = self.ad @ self._xd + self.bd @ self._inputs[0]
            self._inputs.append(self._inputs[-1])          # the held command
        y = np.asarray(measurement, dtype=float).reshape(4)
        used = np.asarray(valid, dtype=bool).reshape(4) & np.isfinite(y)
        y_dev = y - self.cm @ self.x_op
        # time update of the delayed estimate with u_{k-d-1}
        prior = self.ad @ self._xd + self.bd @ self._inputs[0]
        if not self._initialised and used[0] and used[1]:
            prior = prior.copy()
            for row, col in enumerate(MEASURED_STATES):
                if used[row]:
                    prior[col] = y_dev[row]
            prior[1] = prior[4] = 0.0
            self._initialised = True
        innovation = np.where(used, y_dev - self.cm @ prior, 0.0)
        self._xd = prior + self.gain @ innovation
        self._x = self._predict_forward(self._xd)
        return EstimatorOutput(self.x_op + self._x, self._x.copy(), used)
