"""
Model of the measurement chain: CCD line arrays for the end positions, ADCs for the currents.

The controller of the paper sees the model's end heights z_e1, z_e5 (Eq. 13, outputs x1 and x4
of Eq. 17) through the CCD line-array system of Section 2.1 (Fig. 2) and the coil-pair currents
I_vf, I_vb (x3 and x6 of Eq. 17) through current sensors (Section 4.3). This module turns the
plant's clean values into what those sensors report, one control step at a time
(:class:`SensorModel`) or for a whole run at once (:func:`simulate_sensor`); both give the
identical sequence for the same seed.

Per control step k with time t_k the chain is (``docs/sensor.md``):

1. Sampling: a new sensor sample is taken when ``step // M`` changes, M = sample_period /
   control_period (an integer); in between the last sample is held. The first call samples.
2. A sample draws 4 standard normal numbers (channel order :data:`CHANNELS`) from the noise
   stream, always, whatever the noise levels. Positions: ``q = Q(z + bias + std * n, pitch)``,
   valid iff ``z_min <= q <= z_max`` (never clipped). Currents: ``q = Q(I + std * n, res)``,
   valid iff its ADC code is in ``[-2**(b-1), 2**(b-1) - 1]`` (ideal converter, b = 0:
   ``|q| <= range/2``). Q rounds to the nearest multiple of the step (error <= step/2).
3. Latency: the output is the sample taken ``latency_samples`` samples before the newest;
   while fewer samples exist the output is invalid (NaN).
4. Stuck-at faults per channel, from the first step with ``t_k >= start_time``.
5. Dropout: one uniform number per step from the dropout stream, always; if it is below
   ``dropout_probability`` every channel of the step is invalid (NaN).

Random streams: ``noise, dropout = [Generator(PCG64(s)) for s in SeedSequence(seed).spawn(2)]``.
Invalid values are NaN.
"""

from collections import deque
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from msbs_core.sensor_params import (
    CHANNELS, LATENCY_SAMPLES_MAX, SensorParameterError, SensorParams, StuckFault,
    params_from_flat, params_to_flat, STUCK_MODES)

__all__ = [
    'CHANNELS',
    'STUCK_MODES',
    'SensorModel',
    'SensorParameterError',
    'SensorParams',
    'SensorReading',
    'SensorStepError',
    'SensorTrace',
    'StuckFault',
    'params_from_flat',
    'params_to_flat',
    'quantize',
    'sample_ratio',
    'simulate_sensor',
]

#: Relative tolerance on sample_period / control_period being an integer [-].
_RATIO_TOLERANCE = 1e-9


class SensorStepError(ValueError):
    """Step indices given to the sensor model went backwards (or are not integers >= 0)."""


class SensorReading(NamedTuple):
    """
    What the sensors report for one control step (fields as in the Measurement message).

    Values are in m (positions) and A (currents); an invalid value is NaN.
    """

    z_front: float
    z_rear: float
    current_front: float
    current_rear: float
    z_front_valid: bool
    z_rear_valid: bool
    current_front_valid: bool
    current_rear_valid: bool
    step: int
    t: float


class SensorTrace(NamedTuple):
    """
    Sensor output of a whole run (see :func:`simulate_sensor`).

    Attributes
    ----------
    values : ndarray, shape (N, 4)
        Reported values in :data:`CHANNELS` order [m, m, A, A]; NaN where invalid.
    valid : ndarray of bool, shape (N, 4)
        Validity flags in the same order.
    steps : ndarray of int, shape (N,)
        Control step indices.
    t : ndarray, shape (N,)
        Step times [s].

    """

    values: np.ndarray
    valid: np.ndarray
    steps: np.ndarray
    t: np.ndarray


def quantize(x, step):
    """
    Round to the nearest multiple of ``step`` (no quantization when ``step`` is 0).

    Parameters
    ----------
    x : array_like
        Values [any unit].
    step : float
        Quantization step [same unit], >= 0.

    Returns
    -------
    ndarray
        ``step * round(x / step)``; ``|result - x| <= step / 2``.

    """
    x = np.asarray(x, dtype=float)
    if step == 0.0:
        return x.copy()
    return step * np.round(x / step)


def sample_ratio(params: SensorParams, control_period: float) -> int:
    """
    Return M = sample_period / control_period, checked to be an integer >= 1.

    Raises
    ------
    SensorParameterError
        If the control period is not positive or the ratio is not an integer >= 1.

    """
    control_period = float(control_period)
    if not (math.isfinite(control_period) and control_period > 0.0):
        raise SensorParameterError('control_period', 'must be finite and > 0, got %r'
                                   % (control_period,))
    ratio = params.sample_period / control_period
    rounded = int(round(ratio))
    if rounded < 1 or abs(ratio - rounded) > _RATIO_TOLERANCE * max(1.0, ratio):
        raise SensorParameterError(
            'sample_period', 'must be an integer multiple (>= 1) of the control period %r s, '
            'got %r s' % (control_period, params.sample_period))
    return rounded


def _streams(seed):
    noise_seed, dropout_seed = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.PCG64(noise_seed)), \
        np.random.Generator(np.random.PCG64(dropout_seed))


def _process_samples(params: SensorParams, truth, draws):
    """Turn clean samples (S, 4) and standard normal draws (S, 4) into (values, valid)."""
    truth = np.asarray(truth, dtype=float)
    bias = np.asarray(params.position_bias, dtype=float)
    z = quantize(truth[:, :2] + bias + params.position_noise_std * draws[:, :2],
                 params.effective_pitch)
    z_min, z_max = params.field_of_view
    with np.errstate(invalid='ignore'):
        z_valid = np.isfinite(z) & (z >= z_min) & (z <= z_max)
    current = truth[:, 2:] + params.current_noise_std * draws[:, 2:]
    with np.errstate(invalid='ignore'):
        if params.current_adc_bits == 0:
            current_valid = np.isfinite(current) & (np.abs(current) <= params.current_range / 2)
        else:
            resolution = params.current_resolution
            code = np.round(current / resolution)
            half = 2.0 ** (params.current_adc_bits - 1)
            current_valid = np.isfinite(code) & (code >= -half) & (code <= half - 1)
            current = code * resolution
    values = np.concatenate([z, current], axis=1)
    valid = np.concatenate([z_valid, current_valid], axis=1)
    values[~valid] = np.nan
    return values, valid


class SensorModel:
    """
    Step-by-step sensor model, deterministic given ``params.seed``.

    Parameters
    ----------
    params : SensorParams
        Sensor parameters.
    control_period : float
        Control period of the loop [s]; ``params.sample_period`` must be an integer multiple.

    Notes
    -----
    :meth:`sample` keyed on ``step``: calling it again with the step of the previous call
    returns the previous reading and consumes no random number (the plant re-publishes step 0
    while it waits for subscribers).

    """

    def __init__(self, params: SensorParams, *, control_period: float):
        self._ratio = sample_ratio(params, control_period)
        self._params = params
        self._control_period = float(control_period)
        self.reset()

    @property
    def params(self) -> SensorParams:
        """Return the current parameters."""
        return self._params

    @property
    def control_period(self) -> float:
        """Return the control period [s]."""
        return self._control_period

    @property
    def last_step(self) -> Optional[int]:
        """Return the step of the last :meth:`sample` call (None after :meth:`reset`)."""
        return self._last_step

    def reset(self):
        """Restart the sensor: re-seed the streams, empty the history, clear held faults."""
        self._noise_rng, self._dropout_rng = _streams(self._params.seed)
        self._history = deque(maxlen=LATENCY_SAMPLES_MAX + 1)
        self._last_period_index = None
        self._last_step = None
        self._last_reading = None
        self._held = [None] * len(CHANNELS)

    def update_params(self, params: SensorParams):
        """
        Apply new parameters from the next step on, without restarting the sensor.

        The random streams and the sample history are kept, except that a new ``seed``
        re-seeds both streams, a new ``sample_period`` makes the next step take a sample,
        and a changed stuck-at fault of a channel forgets the value it held.

        Raises
        ------
        SensorParameterError
            If the sample period is not an integer multiple of the control period (the model
            is then unchanged).

        """
        ratio = sample_ratio(params, self._control_period)
        old = self._params
        self._params = params
        self._ratio = ratio
        if params.seed != old.seed:
            self._noise_rng, self._dropout_rng = _streams(params.seed)
        if params.sample_period != old.sample_period:
            self._last_period_index = None
        for index, (new_fault, old_fault) in enumerate(zip(params.stuck_at, old.stuck_at)):
            if new_fault != old_fault:
                self._held[index] = None

    def sample(self, step: int, t: float, z_front: float, z_rear: float,
               i_front: float, i_rear: float) -> SensorReading:
        """
        Return the sensor reading of control step ``step``.

        Parameters
        ----------
        step : int
            Control step index k >= 0, non-decreasing from call to call.
        t : float
            Time of the step [s].
        z_front, z_rear : float
            True end heights z_e1, z_e5 (Eq. 13) [m].
        i_front, i_rear : float
            True coil-pair currents I_vf, I_vb [A].

        Returns
        -------
        SensorReading

        Raises
        ------
        SensorStepError
            If ``step`` is smaller than the previous call's.

        """
        step = _step_index(step)
        if self._last_step is not None:
            if step == self._last_step:
                return self._last_reading
            if step < self._last_step:
                raise SensorStepError('step %d after step %d: steps must not go backwards'
                                      % (step, self._last_step))
        params = self._params
        period_index = step // self._ratio
        if period_index != self._last_period_index:
            truth = np.array([[z_front, z_rear, i_front, i_rear]], dtype=float)
            draws = self._noise_rng.standard_normal((1, len(CHANNELS)))
            values, valid = _process_samples(params, truth, draws)
            self._history.append((values[0], valid[0]))
            self._last_period_index = period_index
        lag = params.latency_samples
        if len(self._history) > lag:
            values, valid = (array.copy() for array in self._history[-1 - lag])
        else:
            values = np.full(len(CHANNELS), np.nan)
            valid = np.zeros(len(CHANNELS), dtype=bool)
        t = float(t)
        for index, fault in enumerate(params.stuck_at):
            if fault.mode == 'off' or not t >= fault.start_time:
                continue
            if fault.mode == 'fixed':
                values[index], valid[index] = fault.value, True
            else:
                if self._held[index] is None:
                    self._held[index] = (values[index], valid[index])
                values[index], valid[index] = self._held[index]
        if self._dropout_rng.random() < params.dropout_probability:
            values[:] = np.nan
            valid[:] = False
        reading = SensorReading(*(float(v) for v in values), *(bool(v) for v in valid),
                                step=step, t=t)
        self._last_step = step
        self._last_reading = reading
        return reading


def _step_index(step):
    if isinstance(step, (bool, np.bool_)):
        raise SensorStepError('step must be an integer >= 0, got %r' % (step,))
    try:
        step = int(np.asarray(step).item()) if not isinstance(step, int) else step
    except (TypeError, ValueError):
        raise SensorStepError('step must be an integer >= 0, got %r' % (step,)) from None
    if step < 0:
        raise SensorStepError('step must be an integer >= 0, got %r' % (step,))
    return step


def simulate_sensor(params: SensorParams, truth, *, control_period: float,
                    steps: Optional[Sequence[int]] = None,
                    times: Optional[Sequence[float]] = None) -> SensorTrace:
    """
    Run the sensor model over a whole run at once (vectorised).

    Gives exactly the sequence of a fresh :class:`SensorModel` whose :meth:`~SensorModel.sample`
    is called once per row.

    Parameters
    ----------
    params : SensorParams
        Sensor parameters.
    truth : array_like, shape (N, 4)
        Clean values per step, columns :data:`CHANNELS` [m, m, A, A].
    control_period : float
        Control period [s].
    steps : array_like of int, shape (N,), optional
        Strictly increasing step indices (default ``0 .. N-1``).
    times : array_like, shape (N,), optional
        Step times [s] (default ``steps * control_period``).

    Returns
    -------
    SensorTrace

    """
    ratio = sample_ratio(params, control_period)
    truth = np.asarray(truth, dtype=float)
    if truth.ndim != 2 or truth.shape[1] != len(CHANNELS):
        raise ValueError('truth must have shape (N, %d), got %s' % (len(CHANNELS), truth.shape))
    count = truth.shape[0]
    if steps is None:
        steps = np.arange(count, dtype=np.int64)
    else:
        steps = np.asarray(steps)
        if steps.shape != (count,) or not np.issubdtype(steps.dtype, np.integer):
            raise SensorStepError('steps must be %d integers' % count)
        steps = steps.astype(np.int64)
        if count and (steps[0] < 0 or np.any(np.diff(steps) <= 0)):
            raise SensorStepError('steps must be >= 0 and strictly increasing')
    if times is None:
        times = steps * float(control_period)
    else:
        times = np.asarray(times, dtype=float)
        if times.shape != (count,):
            raise ValueError('times must have shape (%d,), got %s' % (count, times.shape))
    noise_rng, dropout_rng = _streams(params.seed)

    period_index = steps // ratio
    taken = np.ones(count, dtype=bool)
    taken[1:] = period_index[1:] != period_index[:-1]
    draws = noise_rng.standard_normal((int(taken.sum()), len(CHANNELS)))
    sample_values, sample_valid = _process_samples(params, truth[taken], draws)

    source = np.cumsum(taken) - 1 - params.latency_samples
    delayed = source >= 0
    values = np.full((count, len(CHANNELS)), np.nan)
    valid = np.zeros((count, len(CHANNELS)), dtype=bool)
    values[delayed] = sample_values[source[delayed]]
    valid[delayed] = sample_valid[source[delayed]]

    for index, fault in enumerate(params.stuck_at):
        if fault.mode == 'off':
            continue
        active = times >= fault.start_time
        if not active.any():
            continue
        if fault.mode == 'fixed':
            values[active, index] = fault.value
            valid[active, index] = True
        else:
            first = int(np.argmax(active))
            values[first:, index] = values[first, index]
            valid[first:, index] = valid[first, index]

    dropped = dropout_rng.random(count) < params.dropout_probability
    values[dropped] = np.nan
    valid[dropped] = False
    return SensorTrace(values=values, valid=valid, steps=steps, t=times)
