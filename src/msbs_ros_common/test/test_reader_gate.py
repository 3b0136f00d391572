"""
ReaderGate: a node publishes nothing before the reader it waits for reads every topic.

The reader is a plain node in the same process (one participant): it announces its matched
writers with :class:`msbs_ros_common.matched_writers.MatchedWriters`, as the recorder does.
The gate is looked at while the executor serves both nodes.
"""

import time

from msbs_ros_common.matched_writers import MatchedWriters
from msbs_ros_common.qos import declare_wait_for_reader, PUBLISHER_QOS, ReaderGate
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameter_events
from rcl_interfaces.msg import ParameterEvent
from std_msgs.msg import Float64

#: Bound of every wait for discovery in one process [s].
TIMEOUT = 10.0


def _wait(executor, predicate, what):
    deadline = time.monotonic() + TIMEOUT
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        executor.spin_once(timeout_sec=0.01)


def _serve(executor, seconds):
    """Serve the nodes for ``seconds`` (the graph and the announcements have caught up)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def _gated(context):
    node = Node('gated', context=context,
                parameter_overrides=[Parameter('wait_for_reader', value='/reader')])
    declare_wait_for_reader(node)
    publisher = node.create_publisher(Float64, 'data', PUBLISHER_QOS)
    return node, publisher, ReaderGate(node, (publisher,))


def _executor(context, *nodes):
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def _read_data(reader):
    reader.create_subscription(Float64, 'data', lambda _msg: None, PUBLISHER_QOS)


def _read_events(reader):
    reader.create_subscription(ParameterEvent, '/parameter_events', lambda _msg: None,
                               qos_profile_parameter_events)


def _writer_gids(node):
    return {bytes(info.endpoint_gid).hex()
            for topic in ('/data', '/parameter_events')
            for info in node.get_publishers_info_by_topic(topic) if info.node_name == 'gated'}


def test_the_gate_opens_only_once_the_reader_also_reads_the_nodes_parameter_events(context):
    node, publisher, gate = _gated(context)
    reader = Node('reader', context=context)
    announcer = MatchedWriters(reader)
    executor = _executor(context, node, reader)
    _read_data(reader)
    _wait(executor, lambda: publisher.get_subscription_count() == 1, 'the data topic matched')
    _serve(executor, 0.2)
    assert not gate                     # a change of a parameter now would be lost to it
    _read_events(reader)
    _wait(executor, lambda: bool(gate), 'the gate to open')
    assert _writer_gids(node) <= set(announcer.announced)
    executor.shutdown()
    reader.destroy_node()
    node.destroy_node()


def test_the_gate_stays_closed_while_the_reader_reads_only_the_parameter_events(context):
    node, publisher, gate = _gated(context)
    reader = Node('reader', context=context)
    MatchedWriters(reader)
    executor = _executor(context, node, reader)
    _read_events(reader)
    events = next(p for p in node.publishers if p.topic_name == '/parameter_events')
    _wait(executor, lambda: events.get_subscription_count() >= 1, 'the parameter events matched')
    _serve(executor, 0.2)
    assert not gate
    _read_data(reader)
    _wait(executor, lambda: bool(gate), 'the gate to open')
    executor.shutdown()
    reader.destroy_node()
    node.destroy_node()


def test_the_gate_waits_for_the_reader_to_announce_the_nodes_writers_matched(context):
    node, publisher, gate = _gated(context)
    reader = Node('reader', context=context)
    executor = _executor(context, node, reader)
    _read_data(reader)
    _read_events(reader)
    events = next(p for p in node.publishers if p.topic_name == '/parameter_events')
    _wait(executor, lambda: publisher.get_subscription_count() == 1
          and events.get_subscription_count() >= 1, 'both topics matched on the writer side')
    _serve(executor, 0.3)
    assert not gate                     # matched, but the reader has said nothing
    announcer = MatchedWriters(reader)
    _wait(executor, lambda: bool(gate), 'the gate to open')
    announced = set(announcer.announced)
    assert _writer_gids(node) <= announced
    # the reader's own parameter events writer is matched by its own subscription too
    assert {bytes(info.endpoint_gid).hex()
            for info in reader.get_publishers_info_by_topic('/parameter_events')
            if info.node_name == 'reader'} <= announced
    executor.shutdown()
    reader.destroy_node()
    node.destroy_node()


def test_a_node_without_a_reader_to_wait_for_is_open_at_once(context):
    node = Node('ungated', context=context)
    declare_wait_for_reader(node)
    publisher = node.create_publisher(Float64, 'data', PUBLISHER_QOS)
    assert ReaderGate(node, (publisher,))
    node.destroy_node()
