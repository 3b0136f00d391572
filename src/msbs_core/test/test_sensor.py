"""Behaviour of the sensor model: quantization, noise, timing, faults, determinism, kernels."""

import hashlib
import os
import subprocess
import sys

import numpy as np
from numpy.testing import assert_array_equal
import pytest

import msbs_core
from msbs_core import jit
from msbs_core.sensor_params import CHANNELS
from msbs_core.sensor import (
    DRAW_BLOCK, HISTORY_SIZE, N_CHANNELS, process_sample, sensor_arrays, sensor_due, sensor_run,
    sensor_step, sensor_step_drawn, SensorModel, SensorParameterError, SensorParams,
    SensorStepError, StuckFault, quantize, simulate_sensor)

DT = 0.5e-3
OFF = StuckFault()
QUIET = dict(position_noise_std=0.0, current_noise_std=0.0, latency_samples=0)


def _faults(**per_channel):
    return tuple(per_channel.get(name, OFF) for name in CHANNELS)


def _truth(count, seed=1):
    """Return clean values (count, 4) inside the default field of view and ADC range."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.02, 0.02, count), rng.uniform(-0.02, 0.02, count),
                            rng.uniform(-15.0, 15.0, count), rng.uniform(-15.0, 15.0, count)])


def _step_by_step(params, truth, steps=None, times=None):
    model = SensorModel(params, control_period=DT)
    steps = np.arange(len(truth)) if steps is None else steps
    times = np.asarray(steps) * DT if times is None else times
    readings = [model.sample(int(k), float(t), *row) for k, t, row in zip(steps, times, truth)]
    values = np.array([r[:4] for r in readings], dtype=float)
    valid = np.array([r[4:8] for r in readings], dtype=bool)
    return values, valid


def test_effective_pitch_is_pixel_size_over_magnification():
    params = SensorParams(pixel_size=7e-6, optical_magnification=0.5)
    assert params.effective_pitch == pytest.approx(14e-6)
    assert SensorParams(current_adc_bits=16, current_range=100.0).current_resolution == \
        pytest.approx(100.0 / 65536)


def test_quantization_error_is_bounded_by_half_a_pixel_pitch_over_1e5_samples():
    params = SensorParams(**QUIET)
    truth = _truth(100_000)
    trace = simulate_sensor(params, truth, control_period=DT)
    pitch = params.effective_pitch
    assert trace.valid.all()
    error = trace.values[:, :2] - truth[:, :2]
    assert np.abs(error).max() <= 0.5 * pitch * (1 + 1e-9)
    # the quantizer is really at work: the error fills the half-pitch band, values on the grid
    assert np.abs(error).max() > 0.49 * pitch
    codes = trace.values[:, :2] / pitch
    assert np.abs(codes - np.round(codes)).max() < 1e-6


def test_current_quantization_error_is_bounded_by_half_the_adc_resolution():
    params = SensorParams(**QUIET)
    truth = _truth(100_000)
    trace = simulate_sensor(params, truth, control_period=DT)
    resolution = params.current_resolution
    error = trace.values[:, 2:] - truth[:, 2:]
    assert np.abs(error).max() <= 0.5 * resolution * (1 + 1e-9)
    assert np.abs(error).max() > 0.49 * resolution


def test_quantize_rounds_to_nearest_multiple_and_zero_step_is_identity():
    assert_array_equal(quantize([0.26, -0.74, 1.0], 0.5), [0.5, -0.5, 1.0])
    assert_array_equal(quantize([0.123], 0.0), [0.123])


@pytest.mark.parametrize('std', [3e-6, 2e-5])
def test_position_noise_std_is_within_5_percent_of_the_set_value(std):
    params = SensorParams(pixel_size=0.0, position_noise_std=std, latency_samples=0)
    truth = _truth(100_000)
    trace = simulate_sensor(params, truth, control_period=DT)
    error = trace.values[:, :2] - truth[:, :2]
    assert np.std(error, axis=0) == pytest.approx([std, std], rel=0.05)
    assert np.abs(np.mean(error, axis=0)).max() < 0.05 * std


def test_current_noise_std_is_within_5_percent_of_the_set_value():
    params = SensorParams(current_adc_bits=0, current_noise_std=0.02, latency_samples=0)
    truth = _truth(100_000)
    trace = simulate_sensor(params, truth, control_period=DT)
    error = trace.values[:, 2:] - truth[:, 2:]
    assert np.std(error, axis=0) == pytest.approx([0.02, 0.02], rel=0.05)


def test_noise_is_added_before_quantization_so_it_dithers_the_quantizer():
    pitch = SensorParams().effective_pitch
    truth = np.tile([0.3 * pitch, 0.0, 0.0, 0.0], (20_000, 1))
    quiet = simulate_sensor(SensorParams(**QUIET), truth, control_period=DT)
    noisy = simulate_sensor(SensorParams(position_noise_std=pitch, latency_samples=0), truth,
                            control_period=DT)
    assert_array_equal(quiet.values[:, 0], 0.0)
    # dithered mean recovers the sub-pitch position; every value still on the pixel grid
    assert np.mean(noisy.values[:, 0]) == pytest.approx(0.3 * pitch, abs=0.03 * pitch)
    codes = noisy.values[:, 0] / pitch
    assert np.abs(codes - np.round(codes)).max() < 1e-6


def test_bias_shifts_each_end_by_its_offset():
    params = SensorParams(pixel_size=0.0, position_bias=(1e-4, -2e-4), **QUIET)
    truth = _truth(100)
    trace = simulate_sensor(params, truth, control_period=DT)
    assert trace.values[:, 0] - truth[:, 0] == pytest.approx(np.full(100, 1e-4))
    assert trace.values[:, 1] - truth[:, 1] == pytest.approx(np.full(100, -2e-4))


@pytest.mark.parametrize('latency', [1, 3, 7])
def test_latency_shifts_the_sequence_by_exactly_the_set_number_of_samples(latency):
    truth = _truth(500)
    base = simulate_sensor(SensorParams(latency_samples=0, seed=3), truth, control_period=DT)
    late = simulate_sensor(SensorParams(latency_samples=latency, seed=3), truth,
                           control_period=DT)
    assert_array_equal(late.values[latency:], base.values[:-latency])
    assert_array_equal(late.valid[latency:], base.valid[:-latency])
    # the first readings have no sample yet: invalid, NaN
    assert not late.valid[:latency].any()
    assert np.isnan(late.values[:latency]).all()


def test_latency_with_a_slower_sensor_counts_sensor_samples():
    truth = _truth(400)
    base = simulate_sensor(SensorParams(sample_period=4 * DT, latency_samples=0), truth,
                           control_period=DT)
    late = simulate_sensor(SensorParams(sample_period=4 * DT, latency_samples=2), truth,
                           control_period=DT)
    assert_array_equal(late.values[8:], base.values[:-8])
    assert not late.valid[:8].any()


def test_slower_sensor_holds_each_sample_for_its_period():
    params = SensorParams(pixel_size=0.0, sample_period=4 * DT, **QUIET)
    truth = _truth(40)
    trace = simulate_sensor(params, truth, control_period=DT)
    held = np.repeat(truth[::4], 4, axis=0)
    assert_array_equal(trace.values[:, :2], held[:, :2])
    assert trace.values[:, 2:] == pytest.approx(held[:, 2:], abs=params.current_resolution)


def test_sample_period_that_is_not_a_multiple_of_the_control_period_is_rejected():
    with pytest.raises(SensorParameterError, match='sample_period'):
        SensorModel(SensorParams(sample_period=0.7e-3), control_period=DT)
    with pytest.raises(SensorParameterError, match='sample_period'):
        SensorModel(SensorParams(sample_period=0.25e-3), control_period=DT)


def test_same_seed_gives_identical_sequence_and_different_seeds_do_not():
    truth = _truth(2000)
    params = SensorParams(dropout_probability=0.1, seed=11)
    first = simulate_sensor(params, truth, control_period=DT)
    again = simulate_sensor(params, truth, control_period=DT)
    other = simulate_sensor(params.replace(seed=12), truth, control_period=DT)
    assert_array_equal(first.values, again.values)
    assert_array_equal(first.valid, again.valid)
    assert not np.array_equal(first.values, other.values, equal_nan=True)
    assert not np.array_equal(first.valid, other.valid)
    step_values, step_valid = _step_by_step(params, truth)
    step_other, _ = _step_by_step(params.replace(seed=12), truth)
    assert_array_equal(step_values, first.values)
    assert not np.array_equal(step_values, step_other, equal_nan=True)


def _rich_params(**changes):
    params = SensorParams(
        position_noise_std=5e-6, position_bias=(1e-5, -1e-5), sample_period=2 * DT,
        latency_samples=2, dropout_probability=0.1, seed=5,
        stuck_at=_faults(z_rear=StuckFault('hold', start_time=0.05),
                         current_front=StuckFault('fixed', start_time=0.08, value=3.5)))
    return params.replace(**changes)


def _excursion_truth(count):
    k = np.arange(count)
    return np.column_stack([0.035 * np.sin(2 * np.pi * k / 97), 0.01 * np.cos(k / 7.0),
                            15.0 + 8.0 * np.sin(k / 11.0), -5.0 + np.sin(k / 5.0)])


def test_vectorised_simulation_equals_step_by_step_sampling():
    truth = _excursion_truth(400)
    params = _rich_params()
    trace = simulate_sensor(params, truth, control_period=DT)
    values, valid = _step_by_step(params, truth)
    assert_array_equal(values, trace.values)
    assert_array_equal(valid, trace.valid)
    # the scenario exercises every path: out of view, out of ADC range, dropouts, faults
    assert (~trace.valid[:, 0]).sum() > 100
    assert (~trace.valid).all(axis=1).sum() > 10
    assert (~trace.valid[:, 2]).any() and trace.valid[:, 2].any()


def test_vectorised_simulation_equals_step_by_step_with_gaps_in_the_steps():
    truth = _excursion_truth(300)
    steps = np.cumsum(np.random.default_rng(2).integers(1, 4, 300)) + 17
    params = _rich_params(sample_period=3 * DT)
    trace = simulate_sensor(params, truth, control_period=DT, steps=steps)
    values, valid = _step_by_step(params, truth, steps=steps)
    assert_array_equal(values, trace.values)
    assert_array_equal(valid, trace.valid)
    assert_array_equal(trace.steps, steps)


def test_position_outside_the_field_of_view_is_invalid_not_clipped():
    params = SensorParams(field_of_view=(-0.01, 0.02), **QUIET)
    truth = np.array([[-0.011, 0.021, 0.0, 0.0], [-0.0099, 0.0199, 0.0, 0.0]])
    trace = simulate_sensor(params, truth, control_period=DT)
    assert_array_equal(trace.valid[:, :2], [[False, False], [True, True]])
    assert np.isnan(trace.values[0, :2]).all()
    assert trace.values[1, :2] == pytest.approx(truth[1, :2], abs=params.effective_pitch / 2)


def test_current_outside_the_adc_range_is_invalid():
    params = SensorParams(current_range=100.0, **QUIET)
    truth = np.array([[0.0, 0.0, 50.1, -50.1], [0.0, 0.0, 49.9, -49.9]])
    trace = simulate_sensor(params, truth, control_period=DT)
    assert_array_equal(trace.valid[:, 2:], [[False, False], [True, True]])
    ideal = simulate_sensor(params.replace(current_adc_bits=0), truth, control_period=DT)
    assert_array_equal(ideal.valid[:, 2:], [[False, False], [True, True]])


@pytest.mark.parametrize('probability', [0.0, 0.2, 1.0])
def test_dropout_flags_every_channel_invalid_at_the_set_rate(probability):
    params = SensorParams(dropout_probability=probability, latency_samples=0)
    trace = simulate_sensor(params, _truth(20_000), control_period=DT)
    dropped = ~trace.valid.any(axis=1)
    assert dropped.mean() == pytest.approx(probability, abs=0.02)
    assert_array_equal(~trace.valid[dropped], True)
    assert np.isnan(trace.values[dropped]).all()


def test_stuck_hold_fault_repeats_the_value_reported_when_it_started():
    start = 0.01
    params = SensorParams(latency_samples=0, stuck_at=_faults(z_front=StuckFault('hold', start)))
    truth = _truth(100)
    trace = simulate_sensor(params, truth, control_period=DT)
    free = simulate_sensor(params.replace(stuck_at=_faults()), truth, control_period=DT)
    first = int(np.argmax(trace.t >= start))
    assert first > 0
    assert_array_equal(trace.values[:first], free.values[:first])
    assert_array_equal(trace.values[first:, 0], free.values[first, 0])
    assert_array_equal(trace.values[first:, 1:], free.values[first:, 1:])


def test_current_adc_codes_span_minus_half_to_half_minus_one():
    params = SensorParams(current_range=40.0, current_adc_bits=16, **QUIET)
    res = params.current_resolution
    truth = np.array([[0.0, 0.0, 20.0 - res, -20.0], [0.0, 0.0, 20.0, -20.0 - res]])
    trace = simulate_sensor(params, truth, control_period=DT)
    assert_array_equal(trace.valid[:, 2:], [[True, True], [False, False]])
    assert_array_equal(trace.values[0, 2:], truth[0, 2:])
    ideal = simulate_sensor(params.replace(current_adc_bits=0), truth + [0, 0, res, 0],
                            control_period=DT)
    assert_array_equal(ideal.valid[:, 2:], [[True, True], [False, False]])


def test_stuck_hold_fault_started_before_the_first_sample_holds_an_invalid_reading():
    params = SensorParams(latency_samples=2, stuck_at=_faults(z_rear=StuckFault('hold', 0.0)))
    trace = simulate_sensor(params, _truth(30), control_period=DT)
    values, valid = _step_by_step(params, _truth(30))
    assert_array_equal(valid, trace.valid)
    assert not trace.valid[:, 1].any() and np.isnan(trace.values[:, 1]).all()
    assert trace.valid[2:, [0, 2, 3]].all()


def test_stuck_fixed_fault_reports_its_value_flagged_valid():
    params = SensorParams(latency_samples=3,
                          stuck_at=_faults(current_rear=StuckFault('fixed', 0.0, 12.5)))
    trace = simulate_sensor(params, _truth(50), control_period=DT)
    assert_array_equal(trace.values[:, 3], 12.5)
    assert trace.valid[:, 3].all()
    assert not trace.valid[:3, :3].any()


def test_repeated_step_returns_the_same_reading_without_advancing_the_stream():
    params = SensorParams(dropout_probability=0.3, seed=4)
    truth = _truth(20)
    model = SensorModel(params, control_period=DT)
    first = model.sample(0, 0.0, *truth[0])
    repeated = [model.sample(0, 0.0, *truth[0]) for _ in range(5)]
    rest = [model.sample(k, k * DT, *truth[k]) for k in range(1, 20)]
    values, valid = _step_by_step(params, truth)
    assert_array_equal(np.array(repeated, dtype=float), np.array([first] * 5, dtype=float))
    got = np.array([r[:4] for r in [first] + rest])
    assert_array_equal(got, values)


def test_step_going_backwards_is_an_error_and_reset_restarts_the_sequence():
    model = SensorModel(SensorParams(seed=9), control_period=DT)
    truth = _truth(10)
    first = [model.sample(k, k * DT, *truth[k]) for k in range(10)]
    with pytest.raises(SensorStepError):
        model.sample(3, 3 * DT, *truth[3])
    model.reset()
    again = [model.sample(k, k * DT, *truth[k]) for k in range(10)]
    assert_array_equal(np.array(again, dtype=float), np.array(first, dtype=float))


def test_parameter_update_keeps_the_random_stream_and_a_new_seed_reseeds_it():
    truth = np.zeros((200, 4))
    # the largest noise the parameter bounds allow, 1 cm, scaled to unit std
    unit = simulate_sensor(SensorParams(pixel_size=0.0, position_noise_std=1e-2,
                                        field_of_view=(-1.0, 1.0), latency_samples=0, seed=2),
                           truth, control_period=DT).values[:, 0] / 1e-2
    params = SensorParams(pixel_size=0.0, position_noise_std=1e-6, latency_samples=0, seed=2)
    model = SensorModel(params, control_period=DT)
    out = [model.sample(k, k * DT, *truth[k]).z_front for k in range(100)]
    model.update_params(params.replace(position_noise_std=3e-6))
    out += [model.sample(k, k * DT, *truth[k]).z_front for k in range(100, 200)]
    scaled = np.concatenate([unit[:100] * 1e-6, unit[100:] * 3e-6])
    assert np.asarray(out) == pytest.approx(scaled, rel=1e-12, abs=0.0)
    model.update_params(params.replace(seed=8))
    after = [model.sample(k, k * DT, *truth[k - 200]).z_front for k in range(200, 210)]
    fresh = simulate_sensor(params.replace(seed=8), truth[:10], control_period=DT)
    assert_array_equal(after, fresh.values[:, 0])


def test_updates_and_a_new_seed_in_the_middle_of_a_draw_block_keep_the_streams_order():
    # SensorModel draws DRAW_BLOCK numbers of each stream at once; across blocks, a noise
    # update and a reseed in the middle of one, it gives a draw per step's sequence
    updated, reseeded, end = DRAW_BLOCK + 190, 2 * DRAW_BLOCK + 77, 3 * DRAW_BLOCK + 300
    truth = np.zeros((end, 4))
    base = dict(pixel_size=0.0, latency_samples=0, dropout_probability=0.2)
    unit = simulate_sensor(SensorParams(position_noise_std=1e-2, field_of_view=(-1.0, 1.0),
                                        seed=3, **base), truth, control_period=DT)
    params = SensorParams(position_noise_std=1e-6, seed=3, **base)
    model = SensorModel(params, control_period=DT)
    out = [model.sample(k, k * DT, *truth[k]) for k in range(updated)]
    model.update_params(params.replace(position_noise_std=3e-6))
    out += [model.sample(k, k * DT, *truth[k]) for k in range(updated, reseeded)]
    scale = np.where(np.arange(reseeded) < updated, 1e-6, 3e-6)
    expected = unit.values[:reseeded, 0] / 1e-2 * scale
    got = np.array([r.z_front for r in out])
    assert_array_equal(np.isnan(got), ~unit.valid[:reseeded, 0])
    assert got[~np.isnan(got)] == pytest.approx(expected[~np.isnan(got)], rel=1e-12, abs=0.0)
    model.update_params(params.replace(position_noise_std=3e-6, seed=8))
    after = [model.sample(k, k * DT, *truth[k]) for k in range(reseeded, end)]
    fresh = simulate_sensor(params.replace(position_noise_std=3e-6, seed=8),
                            truth[:end - reseeded], control_period=DT)
    assert_array_equal(np.array([r[:4] for r in after]), fresh.values)
    assert_array_equal(np.array([r[4:8] for r in after], dtype=bool), fresh.valid)


def test_invalid_step_index_is_rejected():
    model = SensorModel(SensorParams(), control_period=DT)
    with pytest.raises(SensorStepError):
        model.sample(-1, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(SensorStepError):
        simulate_sensor(SensorParams(), np.zeros((3, 4)), control_period=DT, steps=[0, 2, 2])


def test_sample_period_update_makes_the_next_step_sample():
    params = SensorParams(pixel_size=0.0, sample_period=2 * DT, **QUIET)
    truth = _truth(12)
    model = SensorModel(params, control_period=DT)
    first = [model.sample(k, k * DT, *truth[k]).z_front for k in range(4)]
    assert first == [truth[0, 0], truth[0, 0], truth[2, 0], truth[2, 0]]
    # step 4 // 4 == 1 == 2 // 2: only the forced sample makes step 4 sample
    model.update_params(params.replace(sample_period=4 * DT))
    after = [model.sample(k, k * DT, *truth[k]).z_front for k in range(4, 12)]
    assert after == [truth[4, 0]] * 4 + [truth[8, 0]] * 4


def test_changed_stuck_fault_forgets_its_held_value_and_an_unchanged_one_keeps_it():
    hold = StuckFault('hold', 0.0)
    params = SensorParams(pixel_size=0.0, stuck_at=_faults(z_front=hold, z_rear=hold), **QUIET)
    truth = _truth(10)
    model = SensorModel(params, control_period=DT)
    before = [model.sample(k, k * DT, *truth[k]) for k in range(5)]
    assert [r.z_front for r in before] == [truth[0, 0]] * 5
    model.update_params(params.replace(
        stuck_at=_faults(z_front=StuckFault('hold', 1e-3), z_rear=hold)))
    after = [model.sample(k, k * DT, *truth[k]) for k in range(5, 10)]
    assert [r.z_front for r in after] == [truth[5, 0]] * 5
    assert [r.z_rear for r in after] == [truth[0, 1]] * 5


def test_readings_are_python_scalars():
    reading = SensorModel(SensorParams(latency_samples=0), control_period=DT).sample(
        np.int64(3), np.float64(1.5e-3), 0.001, 0.0, 1.0, 2.0)
    assert [type(v) for v in reading] == [float] * 4 + [bool] * 4 + [int, float]
    assert reading.step == 3 and reading.t == 1.5e-3 and reading.z_front_valid


# Reference scenario: 3000 steps, noise, bias, sample period 2 DT, latency 2, a hold and a
# fixed fault, dropout 0.1, positions out of view and currents out of the ADC range.
# REFERENCE_* are a characterisation (regression) record: digests of what the vectorised numpy
# implementation that preceded the kernels produced. They detect any change of the random
# stream or the arithmetic, not whether the readings are right; that is checked against the
# sensor model's definition by test_reference_scenario_readings_follow_the_sensor_model.
REFERENCE_STEPS = 3000
REFERENCE_DIGEST = 'fe136a557776fecbc790a63d47e4bfcb2e9b23b932766dc0e2380e5e5b9c8b28'
REFERENCE_VALID_PER_CHANNEL = [2081, 2703, 2397, 2703]
REFERENCE_DROPPED_ROWS = 297
REFERENCE_NANSUM = 5141.262984328124
REFERENCE_ROWS = {
    2: ['nan'] * 4,
    4: ['0x1.d5c31593e5fb7p-17', '0x1.88b11409a2403p-7', '0x1.8033000000000p+3',
        '-0x1.0068000000000p+2'],
    1234: ['-0x1.af3a14cec41ddp-6', '-0x1.ed9dfdac68a93p-8', '0x1.644a000000000p+3',
           '-0x1.1c42000000000p+2'],
    2999: ['0x1.c8eabffcdab19p-6', '-0x1.ed9dfdac68a93p-8', '-0x1.4000000000000p+1',
           '-0x1.90f0000000000p+1'],
}


def _reference_params():
    return SensorParams(
        position_noise_std=4e-6, position_bias=(2e-5, -1e-5), sample_period=2 * DT,
        latency_samples=2, current_noise_std=0.01, dropout_probability=0.1, seed=2024,
        stuck_at=_faults(z_rear=StuckFault('hold', start_time=0.6),
                         current_front=StuckFault('fixed', start_time=1.1, value=-2.5)))


def _reference_truth(count=REFERENCE_STEPS):
    k = np.arange(count)
    return np.column_stack([0.03 * np.sin(2 * np.pi * k / 211), 0.012 * np.cos(k / 13.0),
                            12.0 + 9.0 * np.sin(k / 17.0), -4.0 + 2.0 * np.sin(k / 7.0)])


def _digest(values, valid):
    digest = hashlib.sha256()
    digest.update(np.where(valid, values, 0.0).astype('<f8').tobytes())
    digest.update(np.asarray(valid, dtype=np.uint8).tobytes())
    return digest.hexdigest()


def _assert_reference(values, valid):
    rows = {k: [float(v).hex() if v == v else 'nan' for v in values[k]] for k in REFERENCE_ROWS}
    assert rows == REFERENCE_ROWS
    assert valid.sum(axis=0).tolist() == REFERENCE_VALID_PER_CHANNEL
    assert int((~valid).all(axis=1).sum()) == REFERENCE_DROPPED_ROWS
    assert float(np.nansum(values)) == REFERENCE_NANSUM
    assert_array_equal(np.isnan(values), ~valid)
    assert _digest(values, valid) == REFERENCE_DIGEST


def test_reference_scenario_readings_follow_the_sensor_model():
    """Timing, bias, noise, quantisation, dropout and faults of the reference scenario."""
    params, truth = _reference_params(), _reference_truth()
    trace = simulate_sensor(params, truth, control_period=DT)
    values, valid = trace.values, trace.valid
    steps = np.arange(REFERENCE_STEPS)
    ratio = int(round(params.sample_period / DT))
    # reading k shows the truth of the sample taken latency sensor samples before k's sample
    source = ratio * (steps // ratio - params.latency_samples)
    seen = source >= 0
    assert not valid[~seen].any()
    pitch, resolution = params.effective_pitch, params.current_resolution
    hold_start = int(round(params.stuck_at[1].start_time / DT))
    fixed_start = int(round(params.stuck_at[2].start_time / DT))
    for channel, bias, healthy in ((0, params.position_bias[0], seen),
                                   (1, params.position_bias[1], seen & (steps < hold_start))):
        expected = truth[np.maximum(source, 0), channel] + bias
        in_view = (expected > params.field_of_view[0] + 1e-4) & \
            (expected < params.field_of_view[1] - 1e-4)
        out_view = (expected < params.field_of_view[0] - 1e-4) | \
            (expected > params.field_of_view[1] + 1e-4)
        assert not valid[healthy & out_view, channel].any()
        used = healthy & in_view & valid[:, channel]
        codes = values[used, channel] / pitch
        assert np.abs(codes - np.round(codes)).max() < 1e-6            # on the pixel grid
        error = values[used, channel] - expected[used]
        # noise and a uniform quantisation error: variance sigma^2 + q^2 / 12
        std = np.sqrt(params.position_noise_std ** 2 + pitch ** 2 / 12.0)
        assert np.std(error) == pytest.approx(std, rel=0.1)
        assert abs(np.mean(error)) < 4.0 * std / np.sqrt(used.sum() / ratio)
    used = seen & valid[:, 3]
    codes = values[used, 3] / resolution
    assert np.abs(codes - np.round(codes)).max() < 1e-6                # on the ADC grid
    error = values[used, 3] - truth[source[used], 3]
    std = np.sqrt(params.current_noise_std ** 2 + resolution ** 2 / 12.0)
    assert np.std(error) == pytest.approx(std, rel=0.1)
    # the fixed fault reports its value, flagged valid, whenever the sample is not dropped
    faulted = (steps >= fixed_start + ratio) & valid[:, 3]
    assert_array_equal(values[faulted, 2], params.stuck_at[2].value)
    assert valid[faulted, 2].all()
    # dropout: whole rows invalid at the set rate (binomial over the sensor samples)
    samples = seen.sum() / ratio
    dropped = (~valid[seen]).all(axis=1).sum() / ratio
    p = params.dropout_probability
    assert dropped / samples == pytest.approx(p, abs=4.0 * np.sqrt(p * (1 - p) / samples))


def test_characterisation_simulation_and_step_by_step_readings_reproduce_the_recorded_digest():
    params, truth = _reference_params(), _reference_truth()
    trace = simulate_sensor(params, truth, control_period=DT)
    _assert_reference(trace.values, trace.valid)
    values, valid = _step_by_step(params, truth)
    _assert_reference(values, valid)


def test_characterisation_interpreted_kernels_reproduce_the_recorded_digest():
    """MSBS_JIT=0 in a fresh interpreter: the Python source of the kernels, not compiled."""
    code = ('import sys, numpy as np; from msbs_core import jit, sensor; '
            'assert not jit.ENABLED and sensor.sensor_step is jit.python_source('
            'sensor.sensor_step); sys.path.insert(0, %r); import test_sensor as t; '
            'tr = sensor.simulate_sensor(t._reference_params(), t._reference_truth(), '
            'control_period=t.DT); print(t._digest(tr.values, tr.valid)); '
            'v, ok = t._step_by_step(t._reference_params(), t._reference_truth()); '
            'print(t._digest(v, ok))' % os.path.dirname(os.path.abspath(__file__)))
    package_root = os.path.dirname(os.path.dirname(os.path.abspath(msbs_core.__file__)))
    env = dict(os.environ, MSBS_JIT='0', PYTHONPATH=os.pathsep.join(
        [package_root] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    done = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [REFERENCE_DIGEST] * 2


def _drive(arrays, truth, steps=None, times=None):
    """Call sensor_step_drawn once per row from Python; return (values, valid)."""
    count = len(truth)
    steps = np.arange(count) if steps is None else steps
    times = np.asarray(steps) * DT if times is None else times
    values = np.empty((count, N_CHANNELS))
    valid = np.empty((count, N_CHANNELS), dtype=bool)
    for k in range(count):
        sensor_step_drawn(*arrays, int(steps[k]), float(times[k]),
                          tuple(float(v) for v in truth[k]))
        values[k], valid[k] = arrays.state.values, arrays.state.valid
    return values, valid


def _compiled_loop(arrays, truth, dt, values, valid):
    """Closed-loop style driver: the kernel called from a compiled loop."""
    for k in range(truth.shape[0]):
        sensor_step_drawn(arrays.cfg, arrays.state, arrays.draws, k, k * dt,
                          (truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3]))
        values[k] = arrays.state.values
        valid[k] = arrays.state.valid


_compiled_loop = jit.kernel(_compiled_loop)


@pytest.mark.parametrize('ratio', [1, 2, 3])
def test_pre_drawn_arrays_drive_the_kernel_exactly_like_the_model(ratio):
    params = _reference_params().replace(sample_period=ratio * DT)
    count = 1000
    truth = _reference_truth(count)
    expected_values, expected_valid = _step_by_step(params, truth)
    arrays = sensor_arrays(params, DT, count)
    assert arrays.draws.normals.shape == (-(-count // ratio), N_CHANNELS)
    assert arrays.draws.uniforms.shape == (count,)
    assert arrays.state.history_values.shape == (HISTORY_SIZE, N_CHANNELS)
    values, valid = _drive(arrays, truth)
    assert_array_equal(values, expected_values)
    assert_array_equal(valid, expected_valid)
    assert arrays.state.counters.normals_used == arrays.draws.normals.shape[0]
    assert arrays.state.counters.uniforms_used == count
    # the same from a compiled loop
    arrays = sensor_arrays(params, DT, count)
    values = np.empty((count, N_CHANNELS))
    valid = np.empty((count, N_CHANNELS), dtype=bool)
    _compiled_loop(arrays, truth, DT, values, valid)
    assert_array_equal(values, expected_values)
    assert_array_equal(valid, expected_valid)
    # the draws really are the model's: other draws give other readings
    arrays = sensor_arrays(params, DT, count)
    arrays.draws.normals[:] = arrays.draws.normals[::-1].copy()
    other, _ = _drive(arrays, truth)
    assert not np.array_equal(other, expected_values, equal_nan=True)


def test_pre_drawn_arrays_that_run_out_raise_index_error():
    params = SensorParams(sample_period=2 * DT)
    arrays = sensor_arrays(params, DT, 3)
    truth = np.zeros((4, 4))
    _drive(arrays, truth[:3])
    with pytest.raises(IndexError):
        _drive(arrays, truth[3:], steps=[4])
    with pytest.raises(SensorParameterError, match='sample_period'):
        sensor_arrays(SensorParams(sample_period=1.5 * DT), DT, 3)


def _random_sample_inputs(rng, count):
    """Clean values near and beyond the view / ADC limits, special values included."""
    truth = np.column_stack([rng.uniform(-0.03, 0.03, (count, 2)),
                             rng.uniform(-25, 25, (count, 2))])
    truth[::17, 0] = np.nan
    truth[::23, 2] = np.inf
    return truth, rng.standard_normal((count, N_CHANNELS))


@pytest.mark.skipif(not jit.ENABLED, reason='kernels are not compiled (MSBS_JIT=0)')
@pytest.mark.parametrize('changes', [
    dict(), dict(current_adc_bits=0), dict(pixel_size=0.0), dict(current_adc_bits=1),
    dict(current_adc_bits=32, current_noise_std=3.0, position_noise_std=1e-3)])
def test_compiled_kernels_equal_their_python_source(changes):
    params = _reference_params().replace(**changes)
    rng = np.random.default_rng(7)
    truth, draws = _random_sample_inputs(rng, 600)
    arrays = sensor_arrays(params, DT, len(truth))
    for row, normals in zip(truth, draws):
        results = []
        for function in (process_sample, jit.python_source(process_sample)):
            values, valid = np.empty(N_CHANNELS), np.empty(N_CHANNELS, dtype=bool)
            function(arrays.cfg, tuple(float(v) for v in row), normals, values, valid)
            results.append((values, valid))
        assert_array_equal(results[0][0], results[1][0])
        assert_array_equal(results[0][1], results[1][1])
    # whole-step kernels over a run, each from its own fresh arrays
    steps = np.arange(len(truth), dtype=np.int64)
    runs = []
    for function in (sensor_run, jit.python_source(sensor_run)):
        arrays = sensor_arrays(params, DT, len(truth))
        values = np.empty((len(truth), N_CHANNELS))
        valid = np.empty((len(truth), N_CHANNELS), dtype=bool)
        function(*arrays, steps, steps * DT, truth, values, valid)
        runs.append((values, valid, tuple(arrays.state.counters),
                     arrays.state.held_values.copy()))
    for compiled, interpreted in zip(*runs):
        assert_array_equal(compiled, interpreted)
    for function in (sensor_step, sensor_due):
        assert jit.python_source(function) is not function
    state = sensor_arrays(params, DT, 1)
    for function in (sensor_due, jit.python_source(sensor_due)):
        assert function(state.cfg, state.state, 0)
