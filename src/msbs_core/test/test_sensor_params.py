"""Validation and flat (ROS parameter) form of the sensor parameters."""

import math

import pytest

from msbs_core.sensor import (
    SensorParameterError, SensorParams, StuckFault, params_from_flat, params_to_flat)


@pytest.mark.parametrize('changes, field', [
    (dict(position_noise_std=-1e-6), 'position_noise_std'),
    (dict(position_noise_std=math.nan), 'position_noise_std'),
    (dict(current_noise_std=-0.1), 'current_noise_std'),
    (dict(pixel_size=-7e-6), 'pixel_size'),
    (dict(pixel_size=math.inf), 'pixel_size'),
    (dict(optical_magnification=0.0), 'optical_magnification'),
    (dict(dropout_probability=1.5), 'dropout_probability'),
    (dict(dropout_probability=-0.1), 'dropout_probability'),
    (dict(field_of_view=(0.01, 0.01)), 'field_of_view'),
    (dict(field_of_view=(0.02, -0.02)), 'field_of_view'),
    (dict(field_of_view=(0.0,)), 'field_of_view'),
    (dict(position_bias=(math.nan, 0.0)), 'position_bias'),
    (dict(sample_period=0.0), 'sample_period'),
    (dict(latency_samples=-1), 'latency_samples'),
    (dict(latency_samples=101), 'latency_samples'),
    (dict(latency_samples=1.5), 'latency_samples'),
    (dict(current_adc_bits=33), 'current_adc_bits'),
    (dict(current_range=0.0), 'current_range'),
    (dict(seed=-1), 'seed'),
    (dict(seed=True), 'seed'),
    (dict(stuck_at=(StuckFault(),)), 'stuck_at'),
])
def test_invalid_parameter_is_rejected_naming_the_field(changes, field):
    with pytest.raises(SensorParameterError) as raised:
        SensorParams(**changes)
    assert raised.value.field == field
    assert str(raised.value).startswith(field)
    assert isinstance(raised.value, ValueError)


def test_invalid_stuck_fault_is_rejected():
    with pytest.raises(SensorParameterError, match='mode'):
        StuckFault(mode='sticky')
    with pytest.raises(SensorParameterError, match='start_time'):
        StuckFault(mode='hold', start_time=-1.0)


def test_defaults_describe_a_14_micron_2_khz_line_array():
    params = SensorParams()
    assert params.effective_pitch == pytest.approx(14e-6)
    assert params.sample_period == pytest.approx(0.5e-3)
    assert params.position_noise_std < params.effective_pitch


def test_flat_form_round_trips_and_names_the_ros_parameter_on_error():
    params = SensorParams(position_bias=(1e-5, -2e-5), seed=3,
                          stuck_at=(StuckFault('hold', 0.1), StuckFault(),
                                    StuckFault('fixed', 0.2, 4.0), StuckFault()))
    flat = params_to_flat(params)
    assert flat['position_bias.rear'] == -2e-5
    assert flat['stuck_at.current_front.value'] == 4.0
    assert params_from_flat(flat) == params
    with pytest.raises(SensorParameterError) as raised:
        params_from_flat({'stuck_at.z_rear.mode': 'broken'})
    assert raised.value.field == 'stuck_at.z_rear.mode'
    with pytest.raises(SensorParameterError) as raised:
        params_from_flat({'field_of_view.min': 0.5})
    assert 'field_of_view.min' in raised.value.field
    with pytest.raises(SensorParameterError, match='unknown'):
        params_from_flat({'pixel_sise': 1e-6})
