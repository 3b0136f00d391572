"""RecordTap: a node's recorded messages, byte for byte, record_batch_steps steps per message."""

from pathlib import Path
import sys

from msbs_core.parameter_spec import MAX_RECORD_BATCH_STEPS, RECORD_BATCH_STEPS
from msbs_interfaces.msg import RecordBatch
from msbs_ros_common.parameters import declare_parameters, ParameterValueError
from msbs_ros_common.record_tap import RECORD_BATCH, RecordTap, tap_topic
from msbs_ros_common.wire import installed
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wire_values import plain, samples  # noqa: E402

MESSAGES = installed()
CLOCK = 'rosgraph_msgs/msg/Clock'
MEASUREMENT = 'msbs_interfaces/msg/Measurement'


def _split(names, index, ends, data):
    """Return ``(topic, bytes)`` of each message of a RecordBatch's fields."""
    messages, start = [], 0
    for topic, end in zip(index, ends):
        messages.append((names[topic], bytes(data[start:end])))
        start = end
    return messages


class Sent:
    """Stands for a tap's publisher: what a reader of the tap takes, per RecordBatch."""

    def __init__(self):
        self.batches = []

    def publish(self, data):
        """Read one RecordBatch with rclpy and with the wire layer; keep its messages."""
        assert isinstance(data, bytes)
        msg = deserialize_message(data, RecordBatch)
        record = MESSAGES.layout(RECORD_BATCH).unpack(data)
        assert plain(record) == plain(msg)
        assert len(record.ends) == len(record.topic_index) and record.ends[-1] == len(
            record.data)
        self.batches.append(_split(record.topic_names, record.topic_index, record.ends,
                                   record.data))


def _tap(node, topics, steps):
    tap = RecordTap(node, topics, steps=steps)
    tap.publisher = Sent()
    return tap


def _messages(typename, count):
    layout = MESSAGES.layout(typename)
    return [layout.pack(record) for record in samples(MESSAGES, typename, count)]


def test_a_tap_publishes_every_steps_steps_the_messages_as_added(context):
    node = Node('tapped', namespace='/rig', context=context)
    tap = _tap(node, ('/clock', 'msbs/plant/measurement'), 3)
    clocks, measurements = _messages(CLOCK, 7), _messages(MEASUREMENT, 7)
    for k in range(7):
        tap.add(0, clocks[k])
        tap.add(1, measurements[k])
        tap.end_step()
    expected = [[('/clock', clocks[k]), ('/rig/msbs/plant/measurement', measurements[k])]
                for k in range(7)]
    assert tap.publisher.batches == [sum(expected[0:3], []), sum(expected[3:6], [])]
    assert tap.pending == 2
    tap.flush()
    tap.flush()                             # nothing held: nothing sent
    assert tap.publisher.batches[2:] == [expected[6]]
    assert tap.pending == 0
    # each message read back is the message packed
    layout = MESSAGES.layout(MEASUREMENT)
    assert [layout.unpack(raw) for batch in tap.publisher.batches for topic, raw in batch
            if topic.endswith('measurement')] == samples(MESSAGES, MEASUREMENT, 7)
    assert tap_topic(node) == 'msbs/record/tapped'
    node.destroy_node()


def test_a_tap_holds_messages_of_every_length_and_type_in_order(context):
    node = Node('mixed', context=context)
    topics = tuple(f'topic_{i}' for i in range(len(MESSAGES.project_types())))
    tap = _tap(node, topics, 1000)
    added = []
    for i, typename in enumerate(MESSAGES.project_types()):
        for raw in _messages(typename, 5):
            tap.add(i, raw)
            added.append((f'/topic_{i}', raw))
    tap.add(0, b'')                         # an empty message is kept as one
    added.append(('/topic_0', b''))
    tap.end_step()
    tap.flush()
    assert tap.publisher.batches == [added]
    node.destroy_node()


def test_a_parameter_change_in_the_process_publishes_every_tap_first(context):
    plant = Node('plant_like', context=context)
    controller = Node('controller_like', context=context)
    controller.declare_parameter('gain', 1.0)
    plant_tap = _tap(plant, ('/clock',), 20)
    controller_tap = _tap(controller, ('msbs/controller/command',), 20)
    [clock] = _messages(CLOCK, 1)
    [command] = _messages('msbs_interfaces/msg/VoltageCommand', 1)
    plant_tap.add(0, clock)
    plant_tap.end_step()
    controller_tap.add(0, command)
    controller.set_parameters([Parameter('gain', value=2.0)])
    assert plant_tap.publisher.batches == [[('/clock', clock)]]
    assert controller_tap.publisher.batches == [[('/msbs/controller/command', command)]]
    assert controller.get_parameter('gain').value == 2.0
    plant.destroy_node()
    controller.destroy_node()


@pytest.mark.parametrize('steps', [0, -1, MAX_RECORD_BATCH_STEPS + 1])
def test_record_batch_steps_outside_1_to_the_maximum_is_refused(context, steps):
    node = Node('out_of_range', context=context,
                parameter_overrides=[Parameter('record_batch_steps', value=steps)])
    # refused by the descriptor's range (rclpy) or by the spec's check, naming it
    with pytest.raises((InvalidParameterValueException, ParameterValueError),
                       match='record_batch_steps'):
        declare_parameters(node, [RECORD_BATCH_STEPS])
    if steps < 1:
        with pytest.raises(ValueError):
            RecordTap(node, ('/clock',), steps=steps)
    node.destroy_node()


@pytest.mark.parametrize('steps', [1, MAX_RECORD_BATCH_STEPS])
def test_record_batch_steps_is_read_only_within_its_range(context, steps):
    node = Node('in_range', context=context,
                parameter_overrides=[Parameter('record_batch_steps', value=steps)])
    declare_parameters(node, [RECORD_BATCH_STEPS])
    assert node.get_parameter('record_batch_steps').value == steps
    result = node.set_parameters([Parameter('record_batch_steps', value=5)])[0]
    assert not result.successful
    assert RecordTap(node, ('/clock',), steps=steps).steps == steps
    node.destroy_node()
