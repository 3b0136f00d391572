"""RecordTap: a node's recorded messages, byte for byte, record_batch_steps steps per message."""

from msbs_interfaces.msg import PlantTruth, PlantTruthBatch
from msbs_ros_common import cdr
from msbs_ros_common.batch import BatchPublisher
from msbs_core.parameter_spec import RECORD_BATCH_STEPS
from msbs_ros_common.parameters import declare_parameters
from msbs_ros_common.record_tap import RecordTap
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock


class Sent:
    """Stands for a tap's publisher: what a reader of the tap would take, per message."""

    def __init__(self):
        self.batches = []

    def publish(self, data):
        assert isinstance(data, bytes)
        names, messages = cdr.read_record_batch(data)
        self.batches.append([(names[index], bytes(raw)) for index, raw in messages])


def _tap(node, topics, steps):
    tap = RecordTap(node, topics, steps=steps)
    tap.publisher = Sent()
    return tap


def _clock(k):
    return serialize_message(Clock(clock=rclpy.time.Time(nanoseconds=k * 500_000).to_msg()))


def test_a_tap_publishes_every_steps_steps_the_messages_as_added(context):
    node = Node('tapped', namespace='/rig', context=context)
    tap = _tap(node, ('/clock', 'msbs/plant/measurement'), 3)
    for k in range(7):
        tap.add(0, _clock(k))
        tap.add(1, bytes([0, 1, 0, 0, k]))
        tap.end_step()
    expected = [[('/clock', _clock(k)), ('/rig/msbs/plant/measurement', bytes([0, 1, 0, 0, k]))]
                for k in range(7)]
    assert tap.publisher.batches == [sum(expected[0:3], []), sum(expected[3:6], [])]
    assert tap.pending == 2
    tap.flush()
    tap.flush()                             # nothing held: nothing sent
    assert tap.publisher.batches[2:] == [expected[6]]
    node.destroy_node()


def test_the_tap_gets_the_per_step_truth_of_a_batched_publisher(context):
    node = Node('batched', context=context)
    per_step = Node('per_step', context=context)
    taps = {}
    for name, owner, steps in (('batched', node, 4), ('per_step', per_step, 1)):
        taps[name] = _tap(owner, ('msbs/plant/truth',), 100)
        batch = BatchPublisher(owner, sample_type=PlantTruth, batch_type=PlantTruthBatch,
                               topic='msbs/plant/truth', batch_topic='msbs/plant/truth_batch',
                               batch_steps=steps, layout=cdr.truth_layout, tap=taps[name])
        batch.publisher = Sent()            # not read here
        batch.publisher.publish = lambda data: None
        for k in range(6):
            batch.publish(('linear',), 0, k, 1, b'', k, *cdr.string_values('linear'),
                          *[0.25 * k] * 19, *[k % 2 == 0] * 6, k, 0, False, k, 1e-4, 0)
        taps[name].flush()
    batched, single = taps['batched'].publisher.batches, taps['per_step'].publisher.batches
    assert len(batched[0]) == 6 and batched == single
    # each is the PlantTruth message of its step
    from rclpy.serialization import deserialize_message
    assert [deserialize_message(raw, PlantTruth).step for _, raw in batched[0]] == list(range(6))
    node.destroy_node()
    per_step.destroy_node()


def test_a_parameter_change_in_the_process_publishes_every_tap_first(context):
    plant = Node('plant_like', context=context)
    controller = Node('controller_like', context=context)
    controller.declare_parameter('gain', 1.0)
    plant_tap = _tap(plant, ('/clock',), 20)
    controller_tap = _tap(controller, ('msbs/controller/command',), 20)
    plant_tap.add(0, _clock(5))
    plant_tap.end_step()
    controller_tap.add(0, b'\x00\x01\x00\x00')
    controller.set_parameters([Parameter('gain', value=2.0)])
    assert plant_tap.publisher.batches == [[('/clock', _clock(5))]]
    assert controller_tap.publisher.batches == [[('/msbs/controller/command',
                                                  b'\x00\x01\x00\x00')]]
    assert controller.get_parameter('gain').value == 2.0
    plant.destroy_node()
    controller.destroy_node()


def test_record_batch_steps_is_read_only_and_0_means_no_tap(context):
    node = Node('with_parameter', context=context,
                parameter_overrides=[Parameter('record_batch_steps', value=0)])
    declare_parameters(node, [RECORD_BATCH_STEPS])
    assert node.get_parameter('record_batch_steps').value == 0
    result = node.set_parameters([Parameter('record_batch_steps', value=5)])[0]
    assert not result.successful
    with pytest.raises(ValueError):
        RecordTap(node, ('/clock',), steps=0)
    node.destroy_node()
