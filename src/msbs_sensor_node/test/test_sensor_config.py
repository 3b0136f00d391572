"""The shipped parameter file holds the sensor model's defaults, with the declared types."""

from pathlib import Path

from msbs_core.sensor import params_to_flat, SensorParams
import yaml

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'sensor.yaml'


def _flatten(tree, prefix=''):
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, prefix + key + '.'))
        else:
            flat[prefix + key] = value
    return flat


def test_config_file_equals_the_model_defaults_name_for_name_and_type_for_type():
    parameters = yaml.safe_load(CONFIG.read_text())['/**']['ros__parameters']
    flat = _flatten(parameters)
    assert flat.pop('control_period') == 0.5e-3
    defaults = params_to_flat(SensorParams())
    assert sorted(flat) == sorted(defaults)
    for name, value in defaults.items():
        assert flat[name] == value, name
        assert type(flat[name]) is type(value), name
