"""
The controller node under ``use_sim_time``: one reliable /clock subscription sets its clock.

A controller node and a /clock publisher in this process (own context, domain 34): the
controller's ROS clock reads the time last published on /clock, the node holds a single
subscription on /clock (its own raw one, not rclpy's TimeSource's as well), and setting
``use_sim_time`` false and true again removes and restores that single subscription.
"""

import os
import time

import pytest

try:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
except ImportError as exc:  # pragma: no cover - environment without ROS
    pytest.skip(f'rclpy cannot be imported: {exc}', allow_module_level=True)

from msbs_controller_node.controller_node import ControllerNode  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

DOMAIN_ID = 34
WAIT = 20.0


@pytest.fixture
def nodes():
    """Yield (controller, /clock publisher, executor) in a context of their own."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    controller = ControllerNode(context=context,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
    source = rclpy.create_node('clock_source', context=context)
    publisher = source.create_publisher(
        Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(source)
    try:
        yield controller, publisher, executor
    finally:
        executor.shutdown()
        source.destroy_node()
        controller.destroy_node()
        rclpy.try_shutdown(context=context)


def _clock_subscriptions(node):
    return [s for s in node.subscriptions if s.topic_name == '/clock']


def _publish_until_seen(controller, publisher, executor, sec, nanosec):
    message = Clock()
    message.clock.sec, message.clock.nanosec = sec, nanosec
    expected = sec * 1_000_000_000 + nanosec
    deadline = time.monotonic() + WAIT
    while controller.get_clock().now().nanoseconds != expected:
        assert time.monotonic() < deadline, 'the controller never took the /clock'
        publisher.publish(message)
        executor.spin_once(timeout_sec=0.05)
    return expected


def test_the_controller_clock_reads_the_last_published_clock(nodes):
    controller, publisher, executor = nodes
    _publish_until_seen(controller, publisher, executor, 12, 345_000_000)
    assert controller.get_clock().now().nanoseconds == 12_345_000_000
    _publish_until_seen(controller, publisher, executor, 12, 345_500_000)
    assert controller.get_clock().now().nanoseconds == 12_345_500_000


def test_the_controller_holds_one_raw_clock_subscription(nodes):
    controller, _, _ = nodes
    subscriptions = _clock_subscriptions(controller)
    assert len(subscriptions) == 1
    assert subscriptions[0].raw


def test_use_sim_time_set_false_then_true_keeps_one_clock_subscription(nodes):
    controller, publisher, executor = nodes
    results = controller.set_parameters([Parameter('use_sim_time', value=False)])
    assert results[0].successful
    assert _clock_subscriptions(controller) == []
    results = controller.set_parameters([Parameter('use_sim_time', value=True)])
    assert results[0].successful
    subscriptions = _clock_subscriptions(controller)
    assert len(subscriptions) == 1 and subscriptions[0].raw
    _publish_until_seen(controller, publisher, executor, 3, 500_000)
    assert controller.get_clock().now().nanoseconds == 3_000_500_000


def test_a_parameter_event_of_the_controller_is_stamped_with_the_last_clock(nodes):
    # the /clock callback keeps the time only; the node's clock is set before a change is
    # accepted, and rclpy stamps the change's event with it
    from rcl_interfaces.msg import ParameterEvent
    controller, publisher, executor = nodes
    events = []
    controller.create_subscription(ParameterEvent, '/parameter_events', events.append, 10)
    message = Clock()
    message.clock.sec, message.clock.nanosec = 7, 250_000_000
    deadline = time.monotonic() + WAIT
    while controller._sim_now != 7.25:
        assert time.monotonic() < deadline, 'the controller never took the /clock'
        publisher.publish(message)
        executor.spin_once(timeout_sec=0.05)
    assert controller.set_parameters([Parameter('setpoint.front', value=1e-4)])[0].successful
    deadline = time.monotonic() + WAIT
    while not any(e.node == controller.get_fully_qualified_name() for e in events):
        assert time.monotonic() < deadline, 'no parameter event of the controller'
        executor.spin_once(timeout_sec=0.05)
    event = next(e for e in events if e.node == controller.get_fully_qualified_name())
    assert (event.stamp.sec, event.stamp.nanosec) == (7, 250_000_000)
    assert [p.name for p in event.changed_parameters] == ['setpoint.front']     # once
