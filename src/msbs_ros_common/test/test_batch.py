"""BatchPublisher: one sample per message, or batch_steps samples per message, as CDR bytes."""

from msbs_interfaces.msg import PlantTruth, PlantTruthBatch
from msbs_ros_common import cdr
from msbs_ros_common.batch import BatchPublisher
from rclpy.serialization import deserialize_message


class FakePublisher:
    def __init__(self, msg_type, topic):
        self.msg_type = msg_type
        self.topic = topic
        self.sent = []

    def publish(self, data):
        # what a reader of the topic gets: the steps of the message(s)
        assert isinstance(data, bytes)          # rclpy publishes bytes as serialized
        msg = deserialize_message(data, self.msg_type)
        if isinstance(msg, PlantTruthBatch):
            self.sent.append([s.step for s in msg.samples])
        else:
            self.sent.append(msg.step)


class FakeNode:
    def create_publisher(self, msg_type, topic, qos):
        return FakePublisher(msg_type, topic)


def _fill(batch, steps):
    for step in steps:
        batch.publish(('nonlinear',), 0, step, 1, b'', step, *cdr.string_values('nonlinear'),
                      *[0.0] * 19, *[False] * 6, 0, 0, False, 0, 0.0, 0)


def _publisher(steps, node=None):
    return BatchPublisher(node or FakeNode(), sample_type=PlantTruth, batch_type=PlantTruthBatch,
                          topic='t', batch_topic='t_batch', batch_steps=steps,
                          layout=cdr.truth_layout)


def test_one_step_per_message_publishes_every_sample_on_the_per_step_topic():
    batch = _publisher(1)
    _fill(batch, range(4))
    assert batch.publisher.topic == 't'
    assert batch.publisher.sent == [0, 1, 2, 3]
    batch.flush()
    assert batch.publisher.sent == [0, 1, 2, 3]


def test_a_batch_goes_out_once_full_and_a_partial_batch_on_flush():
    batch = _publisher(3)
    _fill(batch, range(7))
    assert batch.publisher.topic == 't_batch'
    assert batch.publisher.sent == [[0, 1, 2], [3, 4, 5]]
    assert batch.pending == 1
    batch.flush()
    assert batch.publisher.sent == [[0, 1, 2], [3, 4, 5], [6]]
    assert batch.pending == 0
    batch.flush()                               # nothing pending: nothing sent
    _fill(batch, range(7, 10))                  # a full batch again after a partial one
    assert batch.publisher.sent[-1] == [7, 8, 9]


class FakeContext:
    """A process's rclpy context, as far as msbs_ros_common.step_flushes needs one."""


def test_a_full_batch_waits_for_the_end_of_a_real_time_step_when_its_process_defers():
    from msbs_ros_common.step_flushes import step_flushes
    node = FakeNode()
    node.context = FakeContext()
    batch = _publisher(3, node)
    flushes = step_flushes(node.context)
    flushes.enabled = True                      # what the real-time plant of the process does
    _fill(batch, range(3))
    assert batch.publisher.sent == []           # due, held until the step's command is taken
    flushes.run()
    assert batch.publisher.sent == [[0, 1, 2]]
    flushes.run()                               # nothing due: nothing sent
    assert batch.publisher.sent == [[0, 1, 2]]
    _fill(batch, range(3, 9))                   # no end of step comes: at twice the steps,
    assert batch.publisher.sent == [[0, 1, 2], [3, 4, 5, 6, 7, 8]]     # out at once
    _fill(batch, range(9, 10))
    flushes.run()                               # published at twice the steps: no longer due,
    assert batch.publisher.sent[-1] == [3, 4, 5, 6, 7, 8]       # no partial batch goes out
    _fill(batch, range(10, 11))
    batch.flush()                               # a pause, reset or stop publishes at once
    assert batch.publisher.sent[-1] == [9, 10]


def test_a_batch_of_a_process_that_does_not_defer_goes_out_once_full():
    node = FakeNode()
    node.context = FakeContext()
    batch = _publisher(2, node)
    _fill(batch, range(4))
    assert batch.publisher.sent == [[0, 1], [2, 3]]
