"""The controller node's parameter file matches the core's default gains."""

from pathlib import Path

from msbs_core.control.gains import default_gains
import yaml

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'


def test_controller_yaml_gains_equal_the_core_defaults():
    values = yaml.safe_load(CONFIG.read_text())['controller_node']['ros__parameters']
    for key, value in default_gains().to_flat().items():
        assert values[key] == value, key


def test_controller_yaml_names_only_known_parameters():
    values = yaml.safe_load(CONFIG.read_text())['controller_node']['ros__parameters']
    known = set(default_gains().to_flat()) | {
        'strategy', 'params_file', 'setpoint.front', 'setpoint.rear', 'max_measurement_age',
        'estimator.latency_steps'} | {f'model_mismatch.{n}' for n in (
            'mass', 'inertia', 'stiffness', 'current_gain', 'resistance', 'inductance')}
    assert set(values) <= known
    assert values['strategy'] in ('pid', 'feedback_decoupling', 'geometric')
