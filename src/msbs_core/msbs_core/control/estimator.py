"""
Steady-state Kalman filter of the Eq. 17 state from the sensor readings.

The feedback-decoupling law needs the full state X_v = [z_e1, dz_e1, I_vf, z_e5, dz_e5, I_vb]
(Eq. 17) but the sensors report quantized, noisy end heights and coil currents, possibly
``latency_steps`` control periods old. The filter runs on the controller's linear model
(Eq. 22) discretised with a zero-order hold at the control period
(:func:`discretise`, the computation of ``scipy.signal.cont2discrete``), with
the applied voltage commands (clipped at +-v_max) as known input:

    x_{k+1} = Ad x_k + Bd u_k + G w_k,    y_k = Cm x_{k-d} + n_k,

x, u deviations from the operating point, y = [z_e1, z_e5, I_vf, I_vb] (the sensor channel
order), d = ``latency_steps``. With ``load_std`` the model is augmented with a constant load
(:func:`load_augmented`): two states a_load = [a_f, a_r], the end accelerations [m/s^2] that
the model's forces do not explain (a wind-on lift and pitching moment, a mass error), a random
walk of ``load_std`` per step; x is then [X_v, a_load] (8 states) and the estimated end
accelerations, hence the decoupling law's d2y/dt2, are unbiased under a constant load. The
gain is the steady-state Kalman gain of the discrete algebraic Riccati equation. At step k
the filter corrects its estimate of x_{k-d} with y_k and predicts it forward over the d
inputs applied since, so the estimate refers to step k.

An invalid or non-finite channel is not used: its innovation is set to zero (that channel
predicts only); the other channels are still used. With no valid channel the filter only
predicts. Design and tuning: ``docs/control.md``.
"""

from typing import NamedTuple, Optional

import numpy as np
import scipy.linalg

from ..jit import kernel, record_type

__all__ = ['EstimatorArrays', 'EstimatorOutput', 'EstimatorRecord', 'LOAD_STATES',
           'MAX_GAP_STEPS', 'SteadyStateKalman', 'discretise', 'estimator_record',
           'kalman_clear_load', 'kalman_predict_forward', 'kalman_push_input',
           'kalman_update', 'load_augmented', 'measurement_matrix']

#: X_v indices of the sensor channels [z_front, z_rear, current_front, current_rear].
MEASURED_STATES = (0, 3, 2, 5)

#: Indices of the load states [a_f, a_r] in the augmented state (:func:`load_augmented`).
LOAD_STATES = (6, 7)
#: X_v rows of the end accelerations the load states enter (d(dz_e1)/dt, d(dz_e5)/dt).
_ACCELERATION_ROWS = (1, 4)

#: Largest gap [control periods] propagated by :meth:`SteadyStateKalman.update` (0.1 s at 2 kHz;
#: a longer gap has made the measurement stale and the controller fail safe anyway).
MAX_GAP_STEPS = 200


def measurement_matrix(n: int = 6) -> np.ndarray:
    """Return Cm mapping the n-state model to [z_e1, z_e5, I_vf, I_vb], shape (4, n)."""
    cm = np.zeros((4, n))
    for row, col in enumerate(MEASURED_STATES):
        cm[row, col] = 1.0
    return cm


def load_augmented(a, b, c=None):
    """
    Return the model augmented with a constant load on the end accelerations.

    x_a = [X_v, a_f, a_r]: the load states a_f, a_r [m/s^2] add to the accelerations of the
    front and rear ends (X_v rows 1 and 4) and are constant, so

        A_a = [[A, E_a], [0, 0]],  B_a = [[B], [0]],  C_a = [C, 0],

    with E_a the unit columns of rows 1 and 4. A lift F [N] and pitching moment M [N m] about
    the centre of mass give a_f = F/m + (l/2) M / J_y, a_r = F/m - (l/2) M / J_y (Eq. 14,
    small angle; :meth:`Controller.load_estimate`).

    Parameters
    ----------
    a : array_like, shape (6, 6)
        State matrix A_v (deviations, Eq. 22).
    b : array_like, shape (6, m)
        Input matrix B_v.
    c : array_like, shape (p, 6), optional
        Output matrix C_v.

    Returns
    -------
    tuple
        (A_a (8, 8), B_a (8, m)) or, with ``c``, (A_a, B_a, C_a (p, 8)).

    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[0]
    a_aug = np.zeros((n + 2, n + 2))
    a_aug[:n, :n] = a
    for col, row in zip(LOAD_STATES, _ACCELERATION_ROWS):
        a_aug[row, col] = 1.0
    b_aug = np.vstack([b, np.zeros((2, b.shape[1]))])
    if c is None:
        return a_aug, b_aug
    c = np.asarray(c, dtype=float)
    return a_aug, b_aug, np.hstack([c, np.zeros((c.shape[0], 2))])


def discretise(a, b, dt: float):
    """
    Return (Ad, Bd) of the zero-order-hold discretisation at period ``dt``.

    The computation of ``scipy.signal.cont2discrete(..., method='zoh')``, the same floating
    point operations (Van Loan: ``expm(dt [[A, B], [0, 0]]) = [[Ad, Bd], [0, I]]``), without
    importing ``scipy.signal``: that import (``scipy.stats`` with it) was most of the start-up
    time of a controller process (``python -X importtime``).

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
    em = np.vstack((np.hstack((a, b)), np.zeros((m, n + m))))
    ms = scipy.linalg.expm(float(dt) * em)[:n, :]
    return ms[:, :n], ms[:, n:]


class EstimatorOutput(NamedTuple):
    """Output of one :meth:`SteadyStateKalman.update`."""

    #: Estimated X_v at the current step (absolute, Eq. 17 units), shape (6,).
    state: np.ndarray
    #: Estimated deviation X_v - x_op, shape (6,).
    deviation: np.ndarray
    #: Channels used in this correction [z_front, z_rear, I_front, I_rear], shape (4,).
    used: np.ndarray


class EstimatorArrays(NamedTuple):
    """The filter as :func:`kalman_update` takes it (the last five fields its state)."""

    #: Discrete model A_d, (n, n); n = 6, or 8 with the load states.
    ad: np.ndarray
    #: Discrete model B_d, (n, 2).
    bd: np.ndarray
    #: Steady-state Kalman gain, (n, 4).
    gain: np.ndarray
    #: Operating point (absolute X_v; zero load), (n,).
    x_op: np.ndarray
    #: Delayed deviation estimate (the step the last measurement showed), (n,); updated.
    x_delayed: np.ndarray
    #: Current deviation estimate, (n,); updated.
    x: np.ndarray
    #: Input-deviation ring of the last d + 1 inputs [V], (d + 1, 2); updated.
    inputs: np.ndarray
    #: Index of the ring's oldest entry, int64 (1,); updated.
    ring: np.ndarray
    #: The estimate holds measured values, bool (1,); set at the first valid positions.
    initialised: np.ndarray


#: The record of :class:`EstimatorArrays` (:func:`msbs_core.jit.record_type`) that the
#: controller's handle holds (:func:`estimator_record`).
EstimatorRecord = record_type(EstimatorArrays, 'EstimatorRecord')


@kernel
def estimator_record(est):
    """Return the :data:`EstimatorRecord` of ``est`` (the same arrays)."""
    return EstimatorRecord(*est)


@kernel
def _mat_vec_add(a, x, b, u, out):
    """Write a @ x + b @ u into ``out`` (6-state loops, no temporaries)."""
    n = a.shape[0]
    for r in range(n):
        acc = 0.0
        for c in range(a.shape[1]):
            acc += a[r, c] * x[c]
        for c in range(b.shape[1]):
            acc += b[r, c] * u[c]
        out[r] = acc


@kernel
def kalman_predict_forward(ad, bd, xd, inputs, ring, x):
    """
    Predict the delayed estimate ``xd`` over the inputs u_{k-d} .. u_{k-1} into ``x``.

    ``inputs`` is the ring buffer of the last d + 1 input deviations, shape (d + 1, 2), its
    oldest entry at ``ring[0]``.
    """
    m = inputs.shape[0]
    tmp = xd.copy()
    for i in range(1, m):
        _mat_vec_add(ad, tmp, bd, inputs[(ring[0] + i) % m], x)
        tmp[:] = x
    x[:] = tmp


@kernel
def kalman_push_input(inputs, ring, u_op, voltage_front, voltage_rear):
    """Append the applied voltage (as a deviation; non-finite -> u_op) to the input ring."""
    m = inputs.shape[0]
    head = ring[0]
    du = voltage_front - u_op[0]
    inputs[head, 0] = du if np.isfinite(du) else 0.0
    du = voltage_rear - u_op[1]
    inputs[head, 1] = du if np.isfinite(du) else 0.0
    ring[0] = (head + 1) % m


@kernel
def kalman_clear_load(est):
    """Set the load states (if any) of the delayed and the current estimate to zero."""
    for r in range(6, est.x.shape[0]):
        est.x_delayed[r] = 0.0
        est.x[r] = 0.0


@kernel(inline=True)
def kalman_update(est, y, valid, steps, used):
    """
    One update of the latency-compensated steady-state Kalman filter, in place.

    Parameters
    ----------
    est : EstimatorArrays
        Model, gain and state (updated; the input ring over a gap).
    y : ndarray, shape (4,)
        Measurement [z_front, z_rear, I_front, I_rear] (absolute).
    valid : ndarray of bool, shape (4,)
        Validity flags.
    steps : int
        Control periods since the previous update (>= 1; at most MAX_GAP_STEPS + 1 used).
    used : ndarray of bool, shape (4,)
        Written: channels used (valid and finite).

    """
    ad = est.ad
    bd = est.bd
    gain = est.gain
    x_op = est.x_op
    xd = est.x_delayed
    inputs = est.inputs
    ring = est.ring
    initialised = est.initialised
    m = inputs.shape[0]
    n = ad.shape[0]
    gap = steps
    if gap < 1:
        gap = 1
    if gap > MAX_GAP_STEPS + 1:
        gap = MAX_GAP_STEPS + 1
    prior = np.empty(n)
    for _ in range(gap - 1):
        head = ring[0]
        _mat_vec_add(ad, xd, bd, inputs[head], prior)
        xd[:] = prior
        newest = (head + m - 1) % m
        inputs[head, 0] = inputs[newest, 0]              # the held command
        inputs[head, 1] = inputs[newest, 1]
        ring[0] = (head + 1) % m
    y_dev = np.empty(4)
    for row in range(4):
        used[row] = valid[row] and np.isfinite(y[row])
        y_dev[row] = y[row] - x_op[MEASURED_STATES[row]]
    # time update of the delayed estimate with u_{k-d-1}
    _mat_vec_add(ad, xd, bd, inputs[ring[0]], prior)
    if not initialised[0] and used[0] and used[1]:
        for row in range(4):
            if used[row]:
                prior[MEASURED_STATES[row]] = y_dev[row]
        for r in range(6, n):
            prior[r] = 0.0                       # the load states, if any
        prior[1] = 0.0
        prior[4] = 0.0
        initialised[0] = True
    for r in range(n):
        acc = 0.0
        for row in range(4):
            if used[row]:
                acc += gain[r, row] * (y_dev[row] - prior[MEASURED_STATES[row]])
        xd[r] = prior[r] + acc
    kalman_predict_forward(ad, bd, xd, inputs, ring, est.x)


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
    load_std : float, optional
        Process noise of the load states (:func:`load_augmented`): random-walk increment of
        each end's load acceleration per step [m/s^2], >= 0; None or 0 (default None): no
        load states, the 6-state filter of Eq. 22.

    """

    def __init__(self, a, b, *, x_op, u_op, dt: float, position_std: float = 5.0e-6,
                 current_std: float = 0.01, acceleration_std: float = 0.5,
                 current_process_std: float = 2.0e-3, latency_steps: int = 1,
                 load_std: Optional[float] = None):
        """Discretise the model and solve the Riccati equation for the gain."""
        self.dt = float(dt)
        if int(latency_steps) != latency_steps or latency_steps < 0:
            raise ValueError(f'latency_steps must be an integer >= 0, got {latency_steps!r}')
        for name, value in (('position_std', position_std), ('current_std', current_std),
                            ('acceleration_std', acceleration_std),
                            ('current_process_std', current_process_std)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if load_std is not None and not (np.isfinite(load_std) and load_std >= 0.0):
            raise ValueError(f'load_std must be finite and >= 0, got {load_std!r}')
        self.latency_steps = int(latency_steps)
        self.has_load = load_std is not None and load_std > 0.0
        if self.has_load:
            a, b = load_augmented(a, b)
        n = np.asarray(a).shape[0]
        self.n_states = n
        self.x_op = np.zeros(n)
        self.x_op[:6] = np.array(x_op, dtype=float).reshape(6)
        self.u_op = np.array(u_op, dtype=float).reshape(2)
        self.ad, self.bd = (np.ascontiguousarray(m) for m in discretise(a, b, self.dt))
        self.cm = measurement_matrix(n)
        t = self.dt
        g = np.zeros((n, 4 + n - 6))
        g[0, 0], g[1, 0] = 0.5 * t * t, t          # front end acceleration
        g[3, 1], g[4, 1] = 0.5 * t * t, t          # rear end acceleration
        g[2, 2] = 1.0
        g[5, 3] = 1.0
        noise = [acceleration_std ** 2, acceleration_std ** 2,
                 current_process_std ** 2, current_process_std ** 2]
        if self.has_load:
            for k, state in enumerate(LOAD_STATES):   # the load's random walk
                g[state, 4 + k] = 1.0
            noise += [load_std ** 2, load_std ** 2]
        w = np.diag(noise)
        q = g @ w @ g.T
        r = np.diag([position_std ** 2, position_std ** 2, current_std ** 2, current_std ** 2])
        p_prior = scipy.linalg.solve_discrete_are(self.ad.T, self.cm.T, q, r)
        s = self.cm @ p_prior @ self.cm.T + r
        self.gain = np.ascontiguousarray(np.linalg.solve(s, self.cm @ p_prior).T)  # P C^T S^-1
        self.prior_covariance = p_prior
        self.reset()

    def reset(self, x0=None, inputs=None, initialised=None):
        """
        Restart: estimate at the operating point (or ``x0``), input history at u_op.

        Parameters
        ----------
        x0 : array_like, shape (6,) or (n,), optional
            Absolute X_v of the delayed estimate to start from (and the load states, if
            given; zero otherwise).
        inputs : sequence of array_like, optional
            Absolute voltages applied over the last ``latency_steps + 1`` periods, oldest
            first (see :attr:`inputs`); default u_op.
        initialised : bool, optional
            Whether the estimate already holds measured values (default: ``x0`` given).

        """
        m = self.latency_steps + 1
        n = self.n_states
        if not hasattr(self, '_xd'):
            self._xd = np.zeros(n)
            self._x = np.zeros(n)
            self._inputs = np.zeros((m, 2))
            self._ring = np.zeros(1, dtype=np.int64)
            self._initialised = np.zeros(1, dtype=bool)
        self._xd[:] = 0.0
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float).reshape(-1)
            k = min(x0.shape[0], n)
            self._xd[:k] = x0[:k] - self.x_op[:k]
        history = [np.zeros(2)] * m
        if inputs is not None:
            history = [np.asarray(u, dtype=float).reshape(2) - self.u_op for u in inputs]
            history = ([history[0]] * m + history)[-m:]
        self._inputs[:] = history
        self._ring[0] = 0
        self._initialised[0] = (x0 is not None) if initialised is None else bool(initialised)
        kalman_predict_forward(self.ad, self.bd, self._xd, self._inputs, self._ring, self._x)

    @property
    def arrays(self) -> EstimatorArrays:
        """Return the :class:`EstimatorArrays` :func:`kalman_update` works on (in place)."""
        return EstimatorArrays(self.ad, self.bd, self.gain, self.x_op, self._xd, self._x,
                               self._inputs, self._ring, self._initialised)

    @property
    def initialised(self) -> bool:
        """Return True once a valid position measurement has been used."""
        return bool(self._initialised[0])

    @property
    def delayed_state(self) -> np.ndarray:
        """Return the absolute estimate at the step the last measurement showed, (n,)."""
        return self.x_op + self._xd

    @property
    def inputs(self) -> list:
        """Return the absolute voltages of the input history, oldest first."""
        m = self._inputs.shape[0]
        head = int(self._ring[0])
        return [self.u_op + self._inputs[(head + i) % m] for i in range(m)]

    @property
    def state(self) -> np.ndarray:
        """Return the latest absolute estimate of X_v at the current step, shape (6,)."""
        return self.x_op[:6] + self._x[:6]

    @property
    def deviation(self) -> np.ndarray:
        """Return the latest estimated deviation X_v - x_op, shape (6,)."""
        return self._x[:6].copy()

    @property
    def load(self) -> np.ndarray:
        """Return the estimated load accelerations [a_f, a_r] [m/s^2] (zero without)."""
        if not self.has_load:
            return np.zeros(2)
        return self._x[list(LOAD_STATES)].copy()

    def push_input(self, voltage):
        """
        Record the voltage applied over the coming control period (after clipping) [V].

        Parameters
        ----------
        voltage : array_like, shape (2,)
            Absolute voltages [u_vf, u_vb] [V]; non-finite entries are taken as u_op.

        """
        u = np.asarray(voltage, dtype=float).reshape(2)
        kalman_push_input(self._inputs, self._ring, self.u_op, float(u[0]), float(u[1]))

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
            ``MAX_GAP_STEPS``), then corrected as usual (:func:`kalman_update`).

        Returns
        -------
        EstimatorOutput

        """
        y = np.asarray(measurement, dtype=float).reshape(4)
        valid = np.asarray(valid, dtype=bool).reshape(4)
        used = np.empty(4, dtype=bool)
        kalman_update(self.arrays, y, valid, int(steps), used)
        return EstimatorOutput(self.state, self.deviation, used)
