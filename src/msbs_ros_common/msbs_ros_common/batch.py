"""
Per-step samples published one per message, or ``batch_steps`` per message.

The plant's truth and the controller's status are read by the recorder and the analysis; a
live reader follows them too. With ``batch_steps`` 1 a node publishes one reused sample
message per step on ``topic``; above 1 it publishes a batch message (a ``samples`` array of
the sample type) on ``batch_topic`` once ``batch_steps`` samples are filled. The recorder
writes every sample of a batch as one message on ``topic``, so the bag is the same either
way (docs/qos.md).
"""

import time

from msbs_ros_common.qos import PUBLISHER_QOS

__all__ = ['BatchPublisher']


class BatchPublisher:
    """
    One publisher of per-step samples, batched or not.

    Parameters
    ----------
    node : rclpy.node.Node
        The publishing node.
    sample_type, batch_type : type
        The message of one step, and the message with a ``samples`` array of it.
    topic, batch_topic : str
        Topic of the per-step messages (``batch_steps`` 1) and of the batches (above 1).
    batch_steps : int
        Samples per message (>= 1).

    Notes
    -----
    :meth:`next_sample` hands out the preallocated message to fill for this step;
    :meth:`publish` takes it (publishes it, or the batch once full); :meth:`flush` publishes
    a batch not yet full (a pause, a reset, a stop). ``last_fill`` is the monotonic time of
    the last sample taken.

    """

    def __init__(self, node, *, sample_type, batch_type, topic: str, batch_topic: str,
                 batch_steps: int):
        self.steps = int(batch_steps)
        self._slots = [sample_type() for _ in range(self.steps)]
        self._used = 0
        self.last_fill = 0.0
        if self.steps == 1:
            self.publisher = node.create_publisher(sample_type, topic, PUBLISHER_QOS)
        else:
            self.publisher = node.create_publisher(batch_type, batch_topic, PUBLISHER_QOS)
            self._message = batch_type(samples=self._slots)

    @property
    def slot(self) -> int:
        """Index of the sample :meth:`next_sample` returns, 0 .. ``batch_steps - 1``."""
        return self._used

    @property
    def pending(self) -> int:
        """Count the samples taken but not yet published."""
        return self._used

    def next_sample(self):
        """Return the sample message to fill for this step."""
        return self._slots[self._used]

    def publish(self):
        """Take the sample just filled: publish it, or the batch once full."""
        if self.steps == 1:
            self.publisher.publish(self._slots[0])
            return
        self._used += 1
        self.last_fill = time.monotonic()
        if self._used == self.steps:
            self.publisher.publish(self._message)
            self._used = 0

    def flush(self):
        """Publish the samples of a batch not yet full (nothing with batch_steps 1)."""
        if self._used:
            self._message.samples = self._slots[:self._used]
            self.publisher.publish(self._message)
            self._message.samples = self._slots
            self._used = 0
