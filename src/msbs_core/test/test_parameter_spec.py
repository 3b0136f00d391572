"""Node parameter specs: the checks of one value, and the tables the nodes declare."""

import math

import pytest

from msbs_core.node_parameters import (
    CONTROLLER_NODE_PARAMETERS, PLANT_NODE_PARAMETERS, SENSOR_NODE_PARAMETERS)
from msbs_core.parameter_spec import check_value, first_violation, ParameterSpec, spec_table
from msbs_core.sensor_params import SensorParameterError, SensorParams

GAIN = ParameterSpec('pid.kp', 1.0, 'gain', (0.0, 1e12))
STEPS = ParameterSpec('max_steps', 0, 'steps', (0, 10))
MODE = ParameterSpec('mode', 'a', 'mode', choices=('a', 'b'))


@pytest.mark.parametrize('spec, value', [
    (GAIN, 0.0), (GAIN, 1e12), (GAIN, 3), (STEPS, 0), (STEPS, 10), (MODE, 'b'),
    (ParameterSpec('free', 0.0, ''), -1e300), (ParameterSpec('name', '', ''), 'anything'),
])
def test_values_inside_the_closed_bounds_or_choices_pass(spec, value):
    assert check_value(spec, value) is None


@pytest.mark.parametrize('spec, value, words', [
    (GAIN, -1e-300, 'in [0.0, 1000000000000.0]'), (GAIN, math.nan, 'finite'),
    (GAIN, math.inf, 'finite'), (GAIN, 'high', 'real number'), (GAIN, True, 'number'),
    (STEPS, 11, 'in [0, 10]'), (STEPS, -1, 'in [0, 10]'), (STEPS, 1.5, 'integer'),
    (MODE, 'c', 'one of a, b'), (MODE, 1, 'string'),
])
def test_values_outside_are_refused_with_a_reason(spec, value, words):
    assert words in check_value(spec, value)


def test_the_first_violation_names_its_parameter_and_unknown_names_are_left_alone():
    table = spec_table([GAIN, STEPS])
    assert first_violation(table, {'use_sim_time': True, 'pid.kp': 1.0}) is None
    assert first_violation(table, {'max_steps': 1, 'pid.kp': -1.0}).startswith('pid.kp: ')
    with pytest.raises(ValueError, match='twice'):
        spec_table([GAIN, GAIN])


@pytest.mark.parametrize('table', [PLANT_NODE_PARAMETERS, SENSOR_NODE_PARAMETERS,
                                   CONTROLLER_NODE_PARAMETERS])
def test_every_table_names_each_parameter_once_and_its_defaults_are_valid(table):
    spec_table(table)
    for spec in table:
        assert check_value(spec, spec.default) is None, spec.name
        assert spec.description, spec.name


def test_sensor_params_are_validated_against_the_sensor_node_bounds():
    bounded = {spec.name: spec.bounds for spec in SENSOR_NODE_PARAMETERS}
    for name in ('pixel_size', 'position_noise_std', 'current_noise_std', 'current_range',
                 'optical_magnification', 'sample_period'):
        low, high = bounded[name]
        SensorParams(**{name: high})
        for outside in (high * (1 + 1e-12), low - max(abs(low), 1.0) * 1e-9):
            with pytest.raises(SensorParameterError) as raised:
                SensorParams(**{name: outside})
            assert raised.value.field == name
    assert bounded['latency_samples'] == (0, 100) and bounded['current_adc_bits'] == (0, 32)


def test_the_gains_refuse_what_the_controller_node_ranges_refuse():
    from msbs_core.control.gains import GainError, PidGains
    spec = {s.name: s for s in CONTROLLER_NODE_PARAMETERS}['pid.kp']
    low, high = spec.bounds
    assert (low, high) == (0.0, 1e12)
    PidGains(kp=high, ki=0.0, kd=0.0, n=800.0)
    for outside in (-1e-9, high * (1 + 1e-12)):
        with pytest.raises(GainError, match='pid.kp'):
            PidGains(kp=outside, ki=0.0, kd=0.0, n=800.0)
