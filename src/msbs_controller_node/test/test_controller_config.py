"""The controller node's parameter file matches the core's default gains."""

from pathlib import Path

from msbs_core.control import STRATEGIES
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
    assert values['strategy'] in STRATEGIES


def test_ros_run_the_parameter_file_and_the_launch_file_start_the_same_strategy():
    import ast
    from msbs_controller_node.controller_node import DEFAULT_STRATEGY
    values = yaml.safe_load(CONFIG.read_text())['controller_node']['ros__parameters']
    launch = Path(__file__).resolve().parents[2] / 'msbs_bringup' / 'launch' / \
        'msbs_graph.launch.py'
    defaults = {}
    for call in ast.walk(ast.parse(launch.read_text())):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', '') == 'DeclareLaunchArgument':
            keywords = {k.arg: k.value for k in call.keywords}
            defaults[call.args[0].value] = keywords['default_value'].value
    assert values['strategy'] == DEFAULT_STRATEGY == defaults['strategy'] == 'geometric'
