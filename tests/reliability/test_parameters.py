"""
Invalid parameter sets, for every node, through rcl_interfaces/srv/SetParameters.

Each node is started once for the module. Every row of :data:`INVALID` must be rejected with a
reason, leave the parameter's value unchanged (get_parameters) and leave the node running and
answering.
"""

import math

from msbs_core.node_parameters import (
    CONTROLLER_NODE_PARAMETERS, PLANT_NODE_PARAMETERS, SENSOR_NODE_PARAMETERS)
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from fault_tools import Graph, IDEAL_SENSOR, next_domain_id, Probe  # noqa: I100

pytestmark = pytest.mark.graph

NAN, INF = math.nan, math.inf


def _wrong_type(name, kind):
    """Return a Parameter message of ``name`` with a value of the wrong type."""
    value = ParameterValue(type=kind)
    if kind == ParameterType.PARAMETER_STRING:
        value.string_value = 'abc'
    elif kind == ParameterType.PARAMETER_BOOL:
        value.bool_value = True
    elif kind == ParameterType.PARAMETER_INTEGER:
        value.integer_value = 3
    return ParameterMsg(name=name, value=value)


#: (node, parameter, invalid value, why) -- a value of ``str`` type 'TYPE:<kind>' is sent as
#: a wrong-typed message.
INVALID = [
    # plant_node
    ('plant_node', 'variant', 'quantum', 'unknown variant'),
    ('plant_node', 'variant', 3, 'wrong type'),
    ('plant_node', 'mode', 'realtime', 'read-only'),
    ('plant_node', 'start_step', 5, 'read-only'),
    ('plant_node', 'params_file', 'other_params.yaml', 'read-only'),
    ('plant_node', 'initial_pitch_deg', NAN, 'NaN'),
    ('plant_node', 'initial_pitch_deg', INF, '+inf'),
    ('plant_node', 'initial_z_cm', -INF, '-inf'),
    ('plant_node', 'initial_pitch_deg', 45.0, 'out of range'),
    ('plant_node', 'initial_z_cm', 0.5, 'out of range'),
    ('plant_node', 'dynamic_pressure', -5.0, 'negative'),
    ('plant_node', 'failsafe_timeout', -0.1, 'negative'),
    ('plant_node', 'command_timeout', 0.0, 'out of range'),
    ('plant_node', 'command_reject_voltage', NAN, 'NaN'),
    ('plant_node', 'max_steps', -1, 'negative'),
    ('plant_node', 'max_steps', 1.5, 'wrong type'),
    ('plant_node', 'republish_period', 'fast', 'wrong type'),
    ('plant_node', 'realtime_priority', 20, 'read-only'),
    # sensor_node
    ('sensor_node', 'position_noise_std', -1e-6, 'negative noise'),
    ('sensor_node', 'current_noise_std', -0.1, 'negative noise'),
    ('sensor_node', 'position_noise_std', NAN, 'NaN'),
    ('sensor_node', 'current_noise_std', INF, '+inf'),
    ('sensor_node', 'position_bias.front', -INF, '-inf'),
    ('sensor_node', 'dropout_probability', 1.5, 'out of range'),
    ('sensor_node', 'dropout_probability', -0.01, 'negative'),
    ('sensor_node', 'pixel_size', 'big', 'wrong type'),
    ('sensor_node', 'latency_samples', 2.5, 'wrong type'),
    ('sensor_node', 'latency_samples', -1, 'negative'),
    ('sensor_node', 'sample_period', 0.0007, 'not a multiple of the control period'),
    ('sensor_node', 'field_of_view.min', 0.5, 'min above max'),
    ('sensor_node', 'stuck_at.z_front.mode', 'melted', 'unknown fault mode'),
    ('sensor_node', 'control_period', 0.001, 'read-only'),
    ('sensor_node', 'seed', -3, 'negative'),
    ('sensor_node', 'realtime_priority', 150, 'read-only, out of range'),
    # controller_node
    ('controller_node', 'strategy', 'bogus', 'unknown strategy'),
    ('controller_node', 'strategy', 1, 'wrong type'),
    ('controller_node', 'pid.kp', -1.0, 'negative gain'),
    ('controller_node', 'geometric.kd_z', -0.5, 'negative gain'),
    ('controller_node', 'feedback_decoupling.kdd', -1.0, 'negative gain'),
    ('controller_node', 'pid.ki', NAN, 'NaN'),
    ('controller_node', 'pid.kd', INF, '+inf'),
    ('controller_node', 'current_loop.bandwidth', -INF, '-inf'),
    ('controller_node', 'current_loop.bandwidth', 0.0, 'zero bandwidth'),
    ('controller_node', 'pid.kp', 'high', 'wrong type'),
    ('controller_node', 'setpoint.front', 0.5, 'out of range'),
    ('controller_node', 'setpoint.rear', NAN, 'NaN'),
    ('controller_node', 'max_measurement_age', 0.0, 'out of range'),
    ('controller_node', 'max_measurement_age', -1.0, 'negative'),
    ('controller_node', 'model_mismatch.mass', 2.0, 'read-only'),
    ('controller_node', 'estimator.latency_steps', 3, 'read-only'),
    ('controller_node', 'params_file', 'other_params.yaml', 'read-only'),
    ('controller_node', 'pid.anti_windup', 'sometimes', 'unknown anti-windup'),
    ('controller_node', 'realtime_priority', 'high', 'read-only, wrong type'),
    # recorder_node (every parameter is read-only)
    ('recorder_node', 'scenario', 'other', 'read-only'),
    ('recorder_node', 'stop_after_steps', 10, 'read-only'),
    ('recorder_node', 'reorder_window', NAN, 'read-only, NaN'),
    ('recorder_node', 'output_dir', '/tmp', 'read-only'),
    ('recorder_node', 'seed', 'x', 'read-only, wrong type'),
    ('recorder_node', 'realtime_priority', 10, 'read-only'),
    ('recorder_node', 'cpu_affinity', [0], 'read-only'),
]


@pytest.fixture(scope='module')
def nodes(tmp_path_factory):
    """Start the four nodes once for the module (no loop: the plant waits at step 0)."""
    directory = tmp_path_factory.mktemp('parameters')
    graph = Graph(next_domain_id(), directory)
    probe = None
    try:
        graph.start('plant_node', {'republish_period': 0.5})
        graph.start('sensor_node', IDEAL_SENSOR)
        graph.start('controller_node', {'strategy': 'pid'})
        graph.start('recorder_node', {'output_dir': str(directory / 'bag')})
        probe = Probe(graph.domain_id, 'parameter_probe')
        for name in ('plant_node', 'sensor_node', 'controller_node', 'recorder_node'):
            # a node answers once its start-up (kernel cache loading included) is over
            probe.get_parameters(name, ['use_sim_time'], timeout=60.0)
        yield graph, probe
    finally:
        if probe is not None:
            probe.close()
        graph.stop_all()


def _existing_value(probe, node, name):
    """Return the current value; fail when the node does not declare ``name`` (stale table)."""
    values = probe.get_parameters(node, [name])
    assert values[name] is not None, f'{node} has no parameter {name}: fix the table'
    return values[name]


@pytest.mark.parametrize('node, name, value, why', INVALID,
                         ids=[f'{n}-{p}-{w}' for n, p, _, w in INVALID])
def test_invalid_parameter_is_rejected_with_a_reason_and_changes_nothing(
        nodes, node, name, value, why):
    graph, probe = nodes
    before = _existing_value(probe, node, name)
    results = probe.set_parameters(node, {name: value})
    assert len(results) == 1
    result = results[0]
    assert not result.successful, f'{node}.{name} = {value!r} ({why}) was accepted'
    assert result.reason.strip(), f'{node}.{name} = {value!r} rejected without a reason'
    after = probe.get_parameters(node, [name])[name]
    assert after == before or (isinstance(before, float) and math.isnan(before)
                               and math.isnan(after))
    graph.assert_running()


@pytest.mark.parametrize('node, name, kind', [
    ('plant_node', 'initial_pitch_deg', ParameterType.PARAMETER_STRING),
    ('sensor_node', 'dropout_probability', ParameterType.PARAMETER_BOOL),
    ('controller_node', 'strategy', ParameterType.PARAMETER_INTEGER),
])
def test_wrong_typed_parameter_message_is_rejected(nodes, node, name, kind):
    graph, probe = nodes
    before = probe.get_parameters(node, [name])[name]
    result = probe.set_raw_parameters(node, [_wrong_type(name, kind)])[0]
    assert not result.successful and result.reason
    assert probe.get_parameters(node, [name])[name] == before
    graph.assert_running()


def test_an_atomic_batch_with_one_invalid_value_is_rejected_as_a_whole(nodes):
    graph, probe = nodes
    before = probe.get_parameters('controller_node', ['pid.kp', 'strategy'])
    request = SetParametersAtomically.Request()
    request.parameters = [
        Parameter('pid.kp', value=before['pid.kp'] * 1.01).to_parameter_msg(),
        Parameter('strategy', value='bogus').to_parameter_msg()]
    result = probe.call(SetParametersAtomically, '/controller_node/set_parameters_atomically',
                        request).result
    assert not result.successful and 'strategy' in result.reason
    assert probe.get_parameters('controller_node', ['pid.kp', 'strategy']) == before


def test_every_node_still_accepts_a_valid_value_after_the_invalid_ones(nodes):
    graph, probe = nodes
    valid = {
        'plant_node': {'dynamic_pressure': 100.0},
        'sensor_node': {'position_noise_std': 2e-6},
        'controller_node': {'strategy': 'geometric'},
    }
    for node, values in valid.items():
        results = probe.set_parameters(node, values)
        assert all(r.successful for r in results), (node, [r.reason for r in results])
        assert probe.get_parameters(node, list(values)) == values
    graph.assert_running()


_TABLES = {'plant_node': PLANT_NODE_PARAMETERS, 'sensor_node': SENSOR_NODE_PARAMETERS,
           'controller_node': CONTROLLER_NODE_PARAMETERS}
#: Declared by every node outside the core's tables: rclpy's own parameters and the
#: process-level ones msbs_ros_common declares on every node
_NOT_IN_TABLES = {'use_sim_time', 'start_type_description_service', 'realtime_priority',
                  'cpu_affinity', 'wait_for_reader'}
_KINDS = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          str: ParameterType.PARAMETER_STRING}


@pytest.mark.parametrize('node', sorted(_TABLES))
def test_a_running_node_declares_exactly_the_core_table_with_its_ranges(nodes, node):
    graph, probe = nodes
    listed = probe.call(ListParameters, f'/{node}/list_parameters',
                        ListParameters.Request()).result.names
    table = {spec.name: spec for spec in _TABLES[node]}
    assert set(listed) - _NOT_IN_TABLES == set(table)
    request = DescribeParameters.Request(names=sorted(table))
    described = probe.call(DescribeParameters, f'/{node}/describe_parameters',
                           request).descriptors
    for descriptor in described:
        spec = table[descriptor.name]
        assert descriptor.type == _KINDS[spec.kind], spec.name
        assert descriptor.read_only == spec.read_only, spec.name
        assert descriptor.description == spec.description, spec.name
        ranges = [(r.from_value, r.to_value) for r in
                  (*descriptor.floating_point_range, *descriptor.integer_range)]
        assert ranges == ([] if spec.bounds is None else [tuple(spec.bounds)]), spec.name
        if spec.choices:
            assert all(choice in descriptor.additional_constraints for choice in spec.choices)
    graph.assert_running()
