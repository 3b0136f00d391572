"""ReaderGate: a node publishes nothing before the reader it waits for reads every topic."""

import time

from msbs_ros_common.qos import declare_wait_for_reader, PUBLISHER_QOS, ReaderGate
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameter_events
from rcl_interfaces.msg import ParameterEvent
from std_msgs.msg import Float64

#: Bound of every wait for discovery in one process [s].
TIMEOUT = 10.0


def _wait(predicate, what):
    deadline = time.monotonic() + TIMEOUT
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.01)


def _gated(context):
    node = Node('gated', context=context,
                parameter_overrides=[Parameter('wait_for_reader', value='/reader')])
    declare_wait_for_reader(node)
    publisher = node.create_publisher(Float64, 'data', PUBLISHER_QOS)
    return node, publisher, ReaderGate(node, (publisher,))


def test_the_gate_opens_only_once_the_reader_also_reads_the_nodes_parameter_events(context):
    node, publisher, gate = _gated(context)
    reader = Node('reader', context=context)
    reader.create_subscription(Float64, 'data', lambda _msg: None, PUBLISHER_QOS)
    _wait(lambda: publisher.get_subscription_count() == 1, 'the data topic matched')
    time.sleep(0.2)                     # the graph has had time to show all there is
    assert not gate                     # a change of a parameter now would be lost to it
    reader.create_subscription(ParameterEvent, '/parameter_events', lambda _msg: None,
                               qos_profile_parameter_events)
    _wait(lambda: bool(gate), 'the gate to open')
    assert gate                         # and it stays open
    reader.destroy_node()
    node.destroy_node()


def test_the_gate_stays_closed_while_the_reader_reads_only_the_parameter_events(context):
    node, publisher, gate = _gated(context)
    reader = Node('reader', context=context)
    reader.create_subscription(ParameterEvent, '/parameter_events', lambda _msg: None,
                               qos_profile_parameter_events)
    events = next(p for p in node.publishers if p.topic_name == '/parameter_events')
    _wait(lambda: events.get_subscription_count() >= 1, 'the parameter events matched')
    time.sleep(0.2)
    assert not gate
    reader.create_subscription(Float64, 'data', lambda _msg: None, PUBLISHER_QOS)
    _wait(lambda: bool(gate), 'the gate to open')
    reader.destroy_node()
    node.destroy_node()


def test_a_node_without_a_reader_to_wait_for_is_open_at_once(context):
    node = Node('ungated', context=context)
    declare_wait_for_reader(node)
    publisher = node.create_publisher(Float64, 'data', PUBLISHER_QOS)
    assert ReaderGate(node, (publisher,))
    node.destroy_node()
