"""
ReaderGate: a node publishes nothing before the reader it waits for reads every topic.

The reader is a plain node in the same process (one participant): it announces its matched
writers with :class:`msbs_ros_common.matched_writers.MatchedWriters`, as the recorder does.
The gate is looked at while the executor serves both nodes.
"""

import time

from msbs_ros_common.matched_writers import MatchedWriters
from msbs_ros_common.qos import declare_wait_for_reader, PUBLISHER_QOS, ReaderGate
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameter_events
from rcl_interfaces.msg import ParameterEvent
from std_msgs.msg import Float64

#: Bound of every wait for discovery in one process [s].
TIMEOUT = 10.0


class Pair:
    """A node waiting for ``/reader`` (its gate on one data topic) and that reader."""

    def __init__(self, context):
        self.node = Node('gated', context=context,
                         parameter_overrides=[Parameter('wait_for_reader', value='/reader')])
        declare_wait_for_reader(self.node)
        self.publisher = self.node.create_publisher(Float64, 'data', PUBLISHER_QOS)
        self.events = next(p for p in self.node.publishers
                           if p.topic_name == '/parameter_events')
        self.gate = ReaderGate(self.node, (self.publisher,))
        self.reader = Node('reader', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.reader)

    def read_data(self):
        self.reader.create_subscription(Float64, 'data', lambda _msg: None, PUBLISHER_QOS)

    def read_events(self):
        self.reader.create_subscription(ParameterEvent, '/parameter_events', lambda _msg: None,
                                        qos_profile_parameter_events)

    def wait(self, predicate, what):
        deadline = time.monotonic() + TIMEOUT
        while not predicate():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)

    def serve(self, seconds):
        """Serve both nodes for ``seconds`` (the graph and announcements have caught up)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def writer_gids(self, name):
        """Return the GIDs of node ``name``'s writers on the data topic and its events."""
        return {bytes(info.endpoint_gid).hex()
                for topic in ('/data', '/parameter_events')
                for info in self.node.get_publishers_info_by_topic(topic)
                if info.node_name == name}

    def close(self):
        self.executor.shutdown()
        self.reader.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def pair(context):
    """Yield a :class:`Pair` in ``context``; destroy its nodes afterwards."""
    made = Pair(context)
    yield made
    made.close()


def test_the_gate_opens_only_once_the_reader_also_reads_the_nodes_parameter_events(pair):
    announcer = MatchedWriters(pair.reader)
    pair.read_data()
    pair.wait(lambda: pair.publisher.get_subscription_count() == 1, 'the data topic matched')
    pair.serve(0.2)
    assert not pair.gate                # a change of a parameter now would be lost to it
    pair.read_events()
    pair.wait(lambda: bool(pair.gate), 'the gate to open')
    assert pair.writer_gids('gated') <= set(announcer.announced)


def test_the_gate_stays_closed_while_the_reader_reads_only_the_parameter_events(pair):
    MatchedWriters(pair.reader)
    pair.read_events()
    pair.wait(lambda: pair.events.get_subscription_count() >= 1, 'the events matched')
    pair.serve(0.2)
    assert not pair.gate
    pair.read_data()
    pair.wait(lambda: bool(pair.gate), 'the gate to open')


def test_the_gate_waits_for_the_reader_to_announce_the_nodes_writers_matched(pair):
    pair.read_data()
    pair.read_events()
    pair.wait(lambda: pair.publisher.get_subscription_count() == 1
              and pair.events.get_subscription_count() >= 1,
              'both topics matched on the writer side')
    pair.serve(0.3)
    assert not pair.gate                # matched, but the reader has said nothing
    announcer = MatchedWriters(pair.reader)
    pair.wait(lambda: bool(pair.gate), 'the gate to open')
    announced = set(announcer.announced)
    assert pair.writer_gids('gated') <= announced
    # the reader's own parameter events writer is matched by its own subscription too
    assert pair.writer_gids('reader') <= announced and pair.writer_gids('reader')


def test_a_node_without_a_reader_to_wait_for_is_open_at_once(context):
    node = Node('ungated', context=context)
    declare_wait_for_reader(node)
    publisher = node.create_publisher(Float64, 'data', PUBLISHER_QOS)
    assert ReaderGate(node, (publisher,))
    node.destroy_node()
