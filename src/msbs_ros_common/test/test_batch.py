"""BatchPublisher: one sample per message, or batch_steps samples per message."""

from dataclasses import dataclass, field

from msbs_ros_common.batch import BatchPublisher


@dataclass
class Sample:
    step: int = -1


@dataclass
class Batch:
    samples: list = field(default_factory=list)


class FakePublisher:
    def __init__(self, topic):
        self.topic = topic
        self.sent = []

    def publish(self, msg):
        # what the middleware would serialize at this moment
        if isinstance(msg, Batch):
            self.sent.append([s.step for s in msg.samples])
        else:
            self.sent.append(msg.step)


class FakeNode:
    def create_publisher(self, msg_type, topic, qos):
        return FakePublisher(topic)


def _fill(batch, steps):
    for step in steps:
        batch.next_sample().step = step
        batch.publish()


def _publisher(steps):
    return BatchPublisher(FakeNode(), sample_type=Sample, batch_type=Batch, topic='t',
                          batch_topic='t_batch', batch_steps=steps)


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
