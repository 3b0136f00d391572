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

Kernels (:mod:`msbs_core.jit`): the chain is written once, as the kernels
:func:`process_sample` (step 2 without the draws), :func:`sensor_due` (step 1),
:func:`sensor_step` (steps 1-5 given the draws) and :func:`sensor_step_drawn` (the same,
taking the draws from pre-drawn arrays). :class:`SensorModel` calls :func:`sensor_step_drawn`
once per step on blocks of :data:`DRAW_BLOCK` draws of each stream, which it draws again
once used up; :func:`simulate_sensor` and a compiled closed loop call it with the draws of
:func:`sensor_arrays`, a whole run's. Both take the streams' numbers in the same order, so
they give the same readings.

Records (:class:`SensorConfig`, :class:`SensorState`, :class:`SensorDraws`, made by
:func:`sensor_config`, :func:`sensor_state` and :func:`sensor_arrays`): the configuration is an
immutable NamedTuple in SI units, the state a NamedTuple of arrays (the sample ring, the held
values of ``hold`` faults, the reading of the last step) and of one structured record of
integer counters (``state.counters.head`` ...).
"""

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from msbs_core.jit import bound, kernel, record_type
from msbs_core.sensor_params import (
    CHANNELS, LATENCY_SAMPLES_MAX, SensorParameterError, SensorParams, StuckFault,
    params_from_flat, params_to_flat, STUCK_MODES)

__all__ = [
    'CHANNELS',
    'DRAW_BLOCK',
    'STUCK_MODES',
    'SensorArrays',
    'SensorBuffers',
    'SensorConfig',
    'SensorDraws',
    'SensorHandle',
    'SensorModel',
    'SensorParameterError',
    'SensorParams',
    'SensorReading',
    'SensorState',
    'SensorStepError',
    'SensorTrace',
    'StuckFault',
    'make_sensor_handle',
    'params_from_flat',
    'params_to_flat',
    'process_sample',
    'quantize',
    'sample_ratio',
    'sensor_answer',
    'sensor_arrays',
    'sensor_config',
    'sensor_due',
    'sensor_run',
    'sensor_state',
    'sensor_step',
    'sensor_step_drawn',
    'simulate_sensor',
]

#: Relative tolerance on sample_period / control_period being an integer [-].
_RATIO_TOLERANCE = 1e-9

#: Number of channels (:data:`CHANNELS`).
N_CHANNELS = len(CHANNELS)
#: Rows of the sample history ring (the largest latency plus the newest sample).
HISTORY_SIZE = LATENCY_SAMPLES_MAX + 1

#: Stuck-at fault mode codes of :attr:`SensorConfig.stuck_mode` (index in :data:`STUCK_MODES`).
STUCK_OFF = STUCK_MODES.index('off')
STUCK_HOLD = STUCK_MODES.index('hold')
STUCK_FIXED = STUCK_MODES.index('fixed')

#: Rows of each random stream :class:`SensorModel` draws at once (its ``SensorDraws`` block):
#: one numpy call per block instead of one or two per step.
DRAW_BLOCK = 512

#: Integer counters of :attr:`SensorState.counters` (a structured record).
COUNTERS = np.dtype([
    ('head', np.int64),            # ring row of the newest sample
    ('count', np.int64),           # samples in the ring
    ('period', np.int64),          # step // M of the newest sample (-1: none, next step samples)
    ('normals_used', np.int64),    # rows of SensorDraws.normals consumed
    ('uniforms_used', np.int64),   # entries of SensorDraws.uniforms consumed
])


class SensorConfig(NamedTuple):
    """Configuration of the sensor kernels (SI units), made by :func:`sensor_config`."""

    #: Position bias (front, rear) [m].
    position_bias: tuple
    #: Position noise standard deviation [m].
    position_noise_std: float
    #: Effective pitch of the position quantization [m] (0: none).
    effective_pitch: float
    #: Field of view, lower edge [m].
    z_min: float
    #: Field of view, upper edge [m].
    z_max: float
    #: Current noise standard deviation [A].
    current_noise_std: float
    #: ADC resolution [A] (0: ideal converter).
    current_resolution: float
    #: 2**(b-1) of a b-bit ADC [-] (0 for the ideal converter).
    current_half_codes: float
    #: Half the current range of the ideal converter [A].
    current_half_range: float
    #: Probability that a step drops every channel [-].
    dropout_probability: float
    #: M = sample_period / control_period [-].
    sample_ratio: int
    #: Latency [samples].
    latency_samples: int
    #: Stuck-at fault mode code per channel (:data:`STUCK_OFF` ...).
    stuck_mode: tuple
    #: Fault start time per channel [s].
    stuck_start: tuple
    #: Value of a ``fixed`` fault per channel [m or A].
    stuck_value: tuple


class SensorState(NamedTuple):
    """State of a sensor (arrays and a record, updated in place), made by :func:`sensor_state`."""

    #: Sample history ring, float64 (``HISTORY_SIZE``, 4).
    history_values: np.ndarray
    #: Validity of the history ring, bool (``HISTORY_SIZE``, 4).
    history_valid: np.ndarray
    #: Values held by ``hold`` faults, float64 (4,).
    held_values: np.ndarray
    #: Validity held by ``hold`` faults, bool (4,).
    held_valid: np.ndarray
    #: The channel's held value is set, bool (4,).
    holding: np.ndarray
    #: Reported values of the last step (NaN where invalid), float64 (4,).
    values: np.ndarray
    #: Validity of the last step's values, bool (4,).
    valid: np.ndarray
    #: Integer counters (:data:`COUNTERS`), a ``numpy.record``.
    counters: np.record


class SensorDraws(NamedTuple):
    """Pre-drawn random numbers of a sensor run (:func:`sensor_arrays`)."""

    #: Standard normal draws of the noise stream, one row per sensor sample, (n_samples, 4).
    normals: np.ndarray
    #: Uniform draws of the dropout stream, one per step, (n_steps,).
    uniforms: np.ndarray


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


class SensorArrays(NamedTuple):
    """
    Configuration, fresh state and pre-drawn random numbers of a sensor run.

    Made by :func:`sensor_arrays`. One step of a compiled loop is
    ``sensor_step_drawn(a.cfg, a.state, a.draws, k, t_k, (z_front, z_rear, i_front, i_rear))``;
    the reading is then in ``a.state.values`` / ``a.state.valid``.
    """

    cfg: SensorConfig
    state: SensorState
    draws: SensorDraws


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


def sensor_config(params: SensorParams, ratio: int) -> SensorConfig:
    """Return the :class:`SensorConfig` of ``params`` with the sample ratio M."""
    faults = params.stuck_at
    return SensorConfig(
        position_bias=tuple(float(v) for v in params.position_bias),
        position_noise_std=float(params.position_noise_std),
        effective_pitch=float(params.effective_pitch),
        z_min=float(params.field_of_view[0]), z_max=float(params.field_of_view[1]),
        current_noise_std=float(params.current_noise_std),
        current_resolution=float(params.current_resolution),
        current_half_codes=(2.0 ** (params.current_adc_bits - 1)
                            if params.current_adc_bits > 0 else 0.0),
        current_half_range=float(params.current_range / 2),
        dropout_probability=float(params.dropout_probability),
        sample_ratio=int(ratio), latency_samples=int(params.latency_samples),
        stuck_mode=tuple(STUCK_MODES.index(f.mode) for f in faults),
        stuck_start=tuple(float(f.start_time) for f in faults),
        stuck_value=tuple(float(f.value) for f in faults))


def sensor_state() -> SensorState:
    """Return a fresh :class:`SensorState`: empty ring, no held values, the next step samples."""
    counters = np.rec.array(np.zeros(1, dtype=COUNTERS))[0]
    counters.head = HISTORY_SIZE - 1
    counters.period = -1
    return SensorState(
        history_values=np.full((HISTORY_SIZE, N_CHANNELS), np.nan),
        history_valid=np.zeros((HISTORY_SIZE, N_CHANNELS), dtype=bool),
        held_values=np.full(N_CHANNELS, np.nan), held_valid=np.zeros(N_CHANNELS, dtype=bool),
        holding=np.zeros(N_CHANNELS, dtype=bool), values=np.full(N_CHANNELS, np.nan),
        valid=np.zeros(N_CHANNELS, dtype=bool), counters=counters)


@kernel
def _quantize(x, step):
    """Return ``x`` rounded to the nearest multiple of ``step`` (unchanged if ``step`` is 0)."""
    if step == 0.0:
        return x
    return step * np.rint(x / step)


@kernel(inline=True)
def process_sample(cfg, clean, draws, out_values, out_valid):
    """
    Turn one clean sample and its 4 standard normal draws into values and validity (step 2).

    Parameters
    ----------
    cfg : SensorConfig
        Configuration.
    clean : tuple of 4 floats
        Clean end heights [m] and coil-pair currents [A], :data:`CHANNELS` order.
    draws : ndarray, shape (4,)
        Standard normal numbers, :data:`CHANNELS` order.
    out_values : ndarray, shape (4,)
        Written: sampled values, NaN where invalid.
    out_valid : ndarray of bool, shape (4,)
        Written: validity.

    """
    for channel in range(2):
        z = _quantize(clean[channel] + cfg.position_bias[channel]
                      + cfg.position_noise_std * draws[channel], cfg.effective_pitch)
        ok = math.isfinite(z) and z >= cfg.z_min and z <= cfg.z_max
        out_values[channel] = z if ok else np.nan
        out_valid[channel] = ok
    resolution = cfg.current_resolution
    half = cfg.current_half_codes
    for channel in range(2, N_CHANNELS):
        current = clean[channel] + cfg.current_noise_std * draws[channel]
        if resolution == 0.0:
            ok = math.isfinite(current) and abs(current) <= cfg.current_half_range
        else:
            code = np.rint(current / resolution)
            ok = math.isfinite(code) and code >= -half and code <= half - 1.0
            current = code * resolution
        out_values[channel] = current if ok else np.nan
        out_valid[channel] = ok


@kernel
def sensor_due(cfg, state, step):
    """Return whether control step ``step`` takes a new sensor sample (step 1)."""
    return step // cfg.sample_ratio != state.counters.period


@kernel(inline=True)
def sensor_step(cfg, state, step, t, clean, draws, uniform):
    """
    Compute the reading of one control step and advance the state (steps 1-5), in place.

    Parameters
    ----------
    cfg : SensorConfig
        Configuration.
    state : SensorState
        State; updated. The reading is written to ``state.values`` / ``state.valid``.
    step : int
        Control step index k >= 0.
    t : float
        Time of the step [s].
    clean : tuple of 4 floats
        Clean values of the step [m, m, A, A].
    draws : ndarray, shape (4,)
        The 4 standard normal draws of a new sample; unused unless the step samples
        (:func:`sensor_due`).
    uniform : float
        The step's uniform draw of the dropout stream, in [0, 1).

    """
    counters = state.counters
    out_values = state.values
    out_valid = state.valid
    size = state.history_values.shape[0]
    if sensor_due(cfg, state, step):
        head = (counters.head + 1) % size
        process_sample(cfg, clean, draws, state.history_values[head],
                       state.history_valid[head])
        counters.head = head
        if counters.count < size:
            counters.count += 1
        counters.period = step // cfg.sample_ratio
    lag = cfg.latency_samples
    if counters.count > lag:
        row = (counters.head - lag) % size
        for channel in range(N_CHANNELS):
            out_values[channel] = state.history_values[row, channel]
            out_valid[channel] = state.history_valid[row, channel]
    else:
        for channel in range(N_CHANNELS):
            out_values[channel] = np.nan
            out_valid[channel] = False
    for channel in range(N_CHANNELS):
        mode = cfg.stuck_mode[channel]
        if mode == STUCK_OFF or not t >= cfg.stuck_start[channel]:
            continue
        if mode == STUCK_FIXED:
            out_values[channel] = cfg.stuck_value[channel]
            out_valid[channel] = True
        else:
            if not state.holding[channel]:
                state.held_values[channel] = out_values[channel]
                state.held_valid[channel] = out_valid[channel]
                state.holding[channel] = True
            out_values[channel] = state.held_values[channel]
            out_valid[channel] = state.held_valid[channel]
    if uniform < cfg.dropout_probability:
        for channel in range(N_CHANNELS):
            out_values[channel] = np.nan
            out_valid[channel] = False


@kernel(inline=True)
def sensor_step_drawn(cfg, state, draws, step, t, clean):
    """
    Run :func:`sensor_step`, taking the draws from pre-drawn arrays (:func:`sensor_arrays`).

    The next row of ``draws.normals`` is used when the step samples and the next entry of
    ``draws.uniforms`` always; ``state.counters.normals_used`` / ``uniforms_used`` count
    them. Raises IndexError when an array is exhausted.
    """
    counters = state.counters
    row = counters.normals_used
    if sensor_due(cfg, state, step):
        if row >= draws.normals.shape[0]:
            raise IndexError('sensor_step_drawn: normals exhausted')
        counters.normals_used = row + 1
    elif row > 0:
        row -= 1    # unused by sensor_step; any row of the right type
    index = counters.uniforms_used
    if index >= draws.uniforms.shape[0]:
        raise IndexError('sensor_step_drawn: uniforms exhausted')
    counters.uniforms_used = index + 1
    sensor_step(cfg, state, step, t, clean, draws.normals[row], draws.uniforms[index])


class SensorBuffers(NamedTuple):
    """What :func:`sensor_answer` works on (the fields of :class:`SensorHandle`)."""

    cfg: SensorConfig
    state: SensorState
    #: A block of the random streams' next draws (:data:`DRAW_BLOCK` rows each), taken in
    #: order as :func:`sensor_step_drawn` does; drawn again by the caller once used up.
    draws: SensorDraws


#: The record of :class:`SensorBuffers` that :func:`sensor_answer` takes
#: (:func:`msbs_core.jit.record_type`); made by :func:`make_sensor_handle`.
SensorHandle = record_type(SensorBuffers, 'SensorHandle')


@kernel
def make_sensor_handle(cfg, state, draws):
    """Return the :data:`SensorHandle` of these arrays (the arrays themselves, shared)."""
    return SensorHandle(cfg, state, draws)


@kernel
def sensor_answer(handle, step, t, z_front, z_rear, i_front, i_rear):
    """
    :func:`sensor_step_drawn` on a :data:`SensorHandle` (``SensorModel.sample``), in place.

    Returns the reading (values [m, m, A, A], then their validity) and the rows of
    ``handle.draws`` used so far (normals, uniforms): one tuple of 10, so that the caller
    reads no array.
    """
    state = handle.state
    sensor_step_drawn(handle.cfg, state, handle.draws, step, t,
                      (z_front, z_rear, i_front, i_rear))
    values = state.values
    valid = state.valid
    counters = state.counters
    return (values[0], values[1], values[2], values[3], valid[0], valid[1], valid[2],
            valid[3], counters.normals_used, counters.uniforms_used)


@kernel
def sensor_run(cfg, state, draws, steps, times, truth, out_values, out_valid):
    """Run :func:`sensor_step_drawn` for every row of ``truth`` (N, 4); writes (N, 4) rows."""
    for k in range(truth.shape[0]):
        sensor_step_drawn(cfg, state, draws, steps[k], times[k],
                          (truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3]))
        out_values[k] = state.values
        out_valid[k] = state.valid


def _sample_count(steps, ratio):
    """Return the number of sensor samples a fresh sensor takes over ``steps`` (int64)."""
    if steps.shape[0] == 0:
        return 0
    period_index = steps // ratio
    return 1 + int(np.count_nonzero(period_index[1:] != period_index[:-1]))


def _arrays(params: SensorParams, ratio: int, steps) -> SensorArrays:
    noise_rng, dropout_rng = _streams(params.seed)
    normals = noise_rng.standard_normal((_sample_count(steps, ratio), N_CHANNELS))
    uniforms = dropout_rng.random(steps.shape[0])
    return SensorArrays(sensor_config(params, ratio), sensor_state(),
                        SensorDraws(normals, uniforms))


def sensor_arrays(params: SensorParams, control_period: float, n_steps: int) -> SensorArrays:
    """
    Return the arrays a compiled loop needs to run a fresh sensor over steps 0 .. n_steps-1.

    Parameters
    ----------
    params : SensorParams
        Sensor parameters.
    control_period : float
        Control period [s]; ``params.sample_period`` must be an integer multiple.
    n_steps : int
        Number of control steps, numbered 0 .. n_steps-1.

    Returns
    -------
    SensorArrays
        Configuration, fresh state and the random draws, in exactly the order a fresh
        :class:`SensorModel` consumes them: ``normals`` (ceil(n_steps / M), 4), ``uniforms``
        (n_steps,). Feed them to :func:`sensor_step_drawn` once per step.

    """
    ratio = sample_ratio(params, control_period)
    n_steps = int(n_steps)
    if n_steps < 0:
        raise ValueError('n_steps must be >= 0, got %d' % n_steps)
    return _arrays(params, ratio, np.arange(n_steps, dtype=np.int64))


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
        ratio = sample_ratio(params, control_period)
        self._params = params
        self._cfg = sensor_config(params, ratio)
        self._control_period = float(control_period)
        # the streams' next draws (SensorBuffers), and the handle, made when first used
        self._draws = SensorDraws(np.empty((DRAW_BLOCK, N_CHANNELS)), np.empty(DRAW_BLOCK))
        self._handle = None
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
        self._state = sensor_state()
        self._reseed(self._params.seed)
        self._handle = None
        self._last_step = None
        self._last_reading = None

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
        self._cfg = sensor_config(params, ratio)
        self._handle = None
        if params.seed != old.seed:
            self._reseed(params.seed)
        if params.sample_period != old.sample_period:
            self._state.counters.period = -1
        for index, (new_fault, old_fault) in enumerate(zip(params.stuck_at, old.stuck_at)):
            if new_fault != old_fault:
                self._state.holding[index] = False

    def _reseed(self, seed):
        """Start the two random streams of ``seed`` and draw their first blocks."""
        self._noise_rng, self._dropout_rng = _streams(seed)
        self._draw_blocks(normals=True, uniforms=True)

    def _draw_blocks(self, *, normals: bool, uniforms: bool):
        """
        Draw the streams' next :data:`DRAW_BLOCK` rows into the used-up blocks.

        The streams give the same numbers in blocks as one sample's or one step's at a time
        (numpy's ``Generator`` fills an array element after element), so the readings are
        those of a draw per step: what :func:`simulate_sensor` pre-draws for a whole run.
        """
        counters = self._state.counters
        if normals:
            self._noise_rng.standard_normal(out=self._draws.normals)
            counters.normals_used = 0
        if uniforms:
            self._dropout_rng.random(out=self._draws.uniforms)
            counters.uniforms_used = 0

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
        t = float(t)
        handle = self._handle
        if handle is None:
            handle = self._handle = make_sensor_handle(self._cfg, self._state, self._draws)
            self._answer = bound(sensor_answer, handle, 0, 0.0, 0.0, 0.0, 0.0, 0.0)
        answer = self._answer(handle, step, t, float(z_front), float(z_rear), float(i_front),
                              float(i_rear))
        normals_used_up, uniforms_used_up = answer[8] == DRAW_BLOCK, answer[9] == DRAW_BLOCK
        if normals_used_up or uniforms_used_up:
            self._draw_blocks(normals=normals_used_up, uniforms=uniforms_used_up)
        reading = SensorReading(*answer[:8], step, t)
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
    Run the sensor model over a whole run at once (one compiled loop, :func:`sensor_run`).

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
    truth = np.ascontiguousarray(truth, dtype=float)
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
        times = np.ascontiguousarray(times, dtype=float)
        if times.shape != (count,):
            raise ValueError('times must have shape (%d,), got %s' % (count, times.shape))
    arrays = _arrays(params, ratio, steps)
    values = np.empty((count, N_CHANNELS))
    valid = np.empty((count, N_CHANNELS), dtype=bool)
    sensor_run(*arrays, steps, times, truth, values, valid)
    return SensorTrace(values=values, valid=valid, steps=steps, t=times)
