"""Tests of the validated parameter set (msbs_core.params)."""

import dataclasses
import math

from msbs_core.params import (
    default_params_path, load_params, MsbsParams, override_params, ParameterError,
    params_from_dict, params_to_dict, save_params)
import pytest


def test_default_file_is_package_data_and_loads():
    path = default_params_path()
    assert path.name == 'msbs_params.yaml' and path.is_file()
    params = load_params()
    assert isinstance(params, MsbsParams)
    assert params.timing.control_period == pytest.approx(0.5e-3)
    assert params.aero.dynamic_pressure == 0.0


def test_parameters_are_frozen():
    params = load_params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.model.mass = 2.0


def test_negative_mass_is_rejected_naming_the_field():
    d = params_to_dict(load_params())
    d['model']['mass'] = -1.0
    with pytest.raises(ParameterError, match='model.mass'):
        params_from_dict(d)


@pytest.mark.parametrize('value', [math.nan, math.inf, 'heavy', None, True])
def test_non_finite_or_non_numeric_value_is_rejected(value):
    d = params_to_dict(load_params())
    d['coils']['k_m'] = value
    with pytest.raises(ParameterError, match='coils.k_m'):
        params_from_dict(d)


def test_missing_field_is_named():
    d = params_to_dict(load_params())
    del d['coils']['resistance_rear']
    with pytest.raises(ParameterError, match='coils.resistance_rear'):
        params_from_dict(d)


def test_unknown_field_is_rejected():
    d = params_to_dict(load_params())
    d['stops']['z_mim'] = -0.01
    with pytest.raises(ParameterError, match='stops.z_mim'):
        params_from_dict(d)


def test_missing_section_is_rejected():
    d = params_to_dict(load_params())
    del d['aero']
    with pytest.raises(ParameterError, match='aero'):
        params_from_dict(d)


def test_stops_inside_the_gaps_are_required():
    with pytest.raises(ParameterError, match='gap_upper'):
        override_params(load_params(), {'stops.z_max': 0.07})


def test_stops_must_bracket_nominal_height():
    with pytest.raises(ParameterError, match='z_min'):
        override_params(load_params(), {'stops.z_min': 0.001})


def test_substeps_must_be_a_positive_integer():
    with pytest.raises(ParameterError, match='timing.substeps'):
        override_params(load_params(), {'timing.substeps': 2.5})


def test_dict_and_yaml_round_trip_is_lossless(tmp_path):
    params = load_params()
    assert params_from_dict(params_to_dict(params)) == params
    path = save_params(params, tmp_path / 'copy.yaml')
    assert load_params(path) == params


def test_unreadable_file_raises_parameter_error(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: [1, 2\n')
    with pytest.raises(ParameterError):
        load_params(bad)
    with pytest.raises(ParameterError):
        load_params(tmp_path / 'absent.yaml')


def test_mismatched_scales_exactly_the_named_parameters():
    p = load_params()
    q = p.mismatched(mass=1.1, inertia=0.9, stiffness=1.2, current_gain=0.8, resistance=1.3,
                     inductance=0.7)
    assert q.model.mass == pytest.approx(1.1 * p.model.mass)
    assert q.model.pitch_inertia == pytest.approx(0.9 * p.model.pitch_inertia)
    assert q.coils.stiffness_scale == pytest.approx(1.2)
    assert q.coils.k_m == pytest.approx(0.8 * p.coils.k_m)
    assert q.coils.resistance_front == pytest.approx(1.3 * p.coils.resistance_front)
    assert q.coils.resistance_rear == pytest.approx(1.3 * p.coils.resistance_rear)
    assert q.coils.inductance_front == pytest.approx(0.7 * p.coils.inductance_front)
    assert q.coils.inductance_rear == pytest.approx(0.7 * p.coils.inductance_rear)
    assert q.model.magnet_length == p.model.magnet_length
    assert q.stops == p.stops and q.timing == p.timing
    assert p.mismatched() == p


def test_mismatch_factor_must_be_positive():
    with pytest.raises(ParameterError, match='mass'):
        load_params().mismatched(mass=0.0)


def test_override_rejects_unknown_name():
    with pytest.raises(ParameterError, match='coils.nope'):
        override_params(load_params(), {'coils.nope': 1.0})
