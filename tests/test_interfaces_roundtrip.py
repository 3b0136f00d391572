"""Every msbs_interfaces message crosses a process boundary intact, field by field."""

from pathlib import Path
import sys
import time

from message_fill import diff, fill
from msbs_bringup.processes import start_command
import pytest

rclpy = pytest.importorskip('rclpy')
msgs = pytest.importorskip('msbs_interfaces.msg')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

TYPES = ['Measurement', 'VoltageCommand', 'PlantTruth', 'ControllerStatus']
HELPER = Path(__file__).resolve().parent / 'helpers' / 'publish_all_messages.py'


@pytest.mark.graph
def test_each_message_published_in_one_process_is_received_field_by_field_in_another(
        ros_domain_id, tmp_path):
    publisher = start_command([sys.executable, HELPER], name='publish_all_messages',
                              log_dir=tmp_path, domain_id=ros_domain_id)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = rclpy.create_node('roundtrip_subscriber', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received = {}
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for name in TYPES:
        node.create_subscription(getattr(msgs, name), f'roundtrip/{name}',
                                 lambda m, name=name: received.setdefault(name, m), qos)
    try:
        deadline = time.monotonic() + 30.0
        while len(received) < len(TYPES) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        publisher.stop()
        output = publisher.log()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert sorted(received) == sorted(TYPES), f'missing: {set(TYPES) - set(received)}\n{output}'
    for name in TYPES:
        expected = fill(getattr(msgs, name)())
        assert diff(expected, received[name]) == [], name


def test_filled_messages_differ_from_defaults_in_every_field():
    # Guard for the round-trip test: a filler that left a field at its default would let a
    # field dropped in transit pass unnoticed.
    for name in TYPES:
        cls = getattr(msgs, name)
        problems = diff(fill(cls()), cls())
        n_leaf = len(_leaf_fields(cls()))
        assert len(problems) == n_leaf > 0, name


def _leaf_fields(msg, prefix=''):
    fields = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            fields += _leaf_fields(value, prefix + name + '.')
        else:
            fields.append(prefix + name)
    return fields
