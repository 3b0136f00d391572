"""
Per-step samples published one per message, or ``batch_steps`` per message, as CDR bytes.

The plant's truth and the controller's status are read by the recorder and the analysis; a
live reader follows them too. With ``batch_steps`` 1 a node publishes one sample message per
step on ``topic``; above 1 it publishes a batch message (a ``samples`` array of the sample
type) on ``batch_topic`` once ``batch_steps`` samples are packed. The recorder writes every
sample of a batch as one message on ``topic``, so the bag is the same either way
(docs/qos.md). Samples are packed into CDR as they come (:class:`msbs_ros_common.cdr.SampleBatch`)
and the message goes out as bytes: the same message for every reader, without the conversion of
a Python message of 20 samples to C (``benchmarks/publish_cost.py``).
"""

import time

from msbs_ros_common.cdr import SampleBatch
from msbs_ros_common.qos import PUBLISHER_QOS
from msbs_ros_common.step_flushes import step_flushes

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
    layout : callable
        ``layout(offset, *strings)`` -> ``struct.Struct`` of one sample starting at
        ``offset`` (:func:`msbs_ros_common.cdr.truth_layout`, ``status_layout``).
    tap : msbs_ros_common.record_tap.RecordTap, optional
        With ``tap_index``: every sample also goes to the node's record tap as the per-step
        message (``topic``'s), whatever ``batch_steps``.

    Notes
    -----
    :meth:`publish` packs one sample (and publishes it, or the batch once full); :meth:`flush`
    publishes a batch not yet full (a pause, a reset, a stop). ``last_fill`` is the monotonic
    time of the last sample taken.

    """

    def __init__(self, node, *, sample_type, batch_type, topic: str, batch_topic: str,
                 batch_steps: int, layout, tap=None, tap_index: int = 0):
        self.steps = int(batch_steps)
        self._flushes = step_flushes(getattr(node, 'context', None))
        self._packed = SampleBatch(layout, single=self.steps == 1)
        self._tap, self._tap_index = tap, int(tap_index)
        # the per-step message of each sample also goes to the tap (with steps 1 it is the
        # published one)
        self._tap_each = tap is not None and self.steps > 1
        self.last_fill = 0.0
        if self.steps == 1:
            self.publisher = node.create_publisher(sample_type, topic, PUBLISHER_QOS)
        else:
            self.publisher = node.create_publisher(batch_type, batch_topic, PUBLISHER_QOS)

    @property
    def pending(self) -> int:
        """Count the samples packed but not yet published."""
        return self._packed.count

    def publish(self, strings: tuple, *values):
        """
        Pack one sample (the layout's ``strings``, then its values) and publish when due.

        With ``batch_steps`` 1 the sample goes out at once; above, the batch once full.
        """
        packed = self._packed
        packed.add(strings, *values)
        self.last_fill = time.monotonic()
        if self._tap_each:
            self._tap.add(self._tap_index, packed.message(strings, *values))
        if packed.count >= self.steps:
            if 1 < self.steps and packed.count < 2 * self.steps and self._flushes.defer(self):
                return                  # published at the end of the real-time step
            payload = self._publish_packed()
            if self._tap is not None and not self._tap_each:
                self._tap.add(self._tap_index, payload)

    def flush(self):
        """Publish the samples of a batch not yet full (nothing with batch_steps 1)."""
        if self._packed.count:
            self._publish_packed()

    def _publish_packed(self) -> bytes:
        """Publish the samples packed so far, no longer due at the end of the step; return it."""
        payload = self._packed.payload()
        self.publisher.publish(payload)
        self._packed.clear()
        self._flushes.forget(self)
        return payload
