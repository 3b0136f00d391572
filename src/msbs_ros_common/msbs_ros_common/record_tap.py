"""
A node's recorded messages for the recorder in batches: the record tap (docs/recording.md).

The one way the loop's per-step messages reach the bag. Every message a loop node publishes
on a recorded topic goes out on that topic (the loop and any live reader, ``ros2 topic echo``,
take it there) and is also appended, as the same CDR bytes, to the node's :class:`RecordTap`.
The tap publishes what it holds as one ``msbs_interfaces/RecordBatch`` on
``msbs/record/<node name>`` every ``record_batch_steps`` steps. The recorder subscribes to the
taps, not to the per-step topics, so the node's process writes to the recorder's process once
per ``record_batch_steps`` steps instead of several times per step, and the recorder writes
every message to the bag under its own topic and type.

A tap not yet full is published at a pause, a reset and a stop (:meth:`RecordTap.flush`, where
the nodes publish their batches), once no step came for :data:`TAP_IDLE`, and before a
parameter of a node of the process changes (rclpy's pre-set callback): the recorder then holds
every message published before the parameter event that the change publishes. The parameter
``record_batch_steps``: its spec :data:`msbs_core.parameter_spec.RECORD_BATCH_STEPS`, in each
loop node's table. The RecordBatch is packed by the wire layer (:mod:`msbs_ros_common.wire`).
"""

from array import array
import time

from msbs_core.parameter_spec import MAX_RECORD_BATCH_STEPS, RECORD_BATCH_STEPS
from msbs_ros_common.loop import steady_clock
from msbs_ros_common.qos import PUBLISHER_QOS
from msbs_ros_common.step_flushes import step_flushes
from msbs_ros_common.wire import installed

__all__ = ['DEFAULT_RECORD_BATCH_STEPS', 'MAX_RECORD_BATCH_STEPS', 'RECORD_BATCH',
           'RecordTap', 'TAP_IDLE', 'record_tap', 'tap_topic']

#: Steps per RecordBatch of a loop node started without ``record_batch_steps``.
DEFAULT_RECORD_BATCH_STEPS = RECORD_BATCH_STEPS.default
#: A tap not yet full is published once no step came for this long [s] (wall; a pause).
TAP_IDLE = 0.05
#: The type of a tap's messages.
RECORD_BATCH = 'msbs_interfaces/msg/RecordBatch'


def tap_topic(node) -> str:
    """Return the (relative) tap topic of ``node``: ``msbs/record/<node name>``."""
    return f'msbs/record/{node.get_name()}'


def record_tap(node, topics, steps=None):
    """
    Return the :class:`RecordTap` of ``node`` for ``topics``.

    ``steps`` None: the node's ``record_batch_steps`` parameter.
    """
    if steps is None:
        steps = node.get_parameter(RECORD_BATCH_STEPS.name).value
    return RecordTap(node, topics, steps=int(steps))


class RecordTap:
    """
    The recorded messages of one node, published ``steps`` steps per RecordBatch.

    Parameters
    ----------
    node : rclpy.node.Node
        The publishing node.
    topics : sequence of str
        Its recorded topics (resolved in the node's namespace); :meth:`add` names a message's
        topic by its index here.
    steps : int
        Steps per RecordBatch (>= 1); a step ends with :meth:`end_step`.

    """

    def __init__(self, node, topics, *, steps: int):
        from msbs_interfaces.msg import RecordBatch
        if steps < 1:
            raise ValueError(f'steps must be >= 1, not {steps}')
        self.steps = int(steps)
        self.topic_names = tuple(node.resolve_topic_name(topic) for topic in topics)
        layout = installed().layout(RECORD_BATCH)
        self._record, self._pack = layout.record, layout.packer(layout.record)
        self.publisher = node.create_publisher(RecordBatch, tap_topic(node), PUBLISHER_QOS)
        self._flushes = step_flushes(node.context)
        self._flushes.register(self)
        self._clear()
        self.last_fill = 0.0
        node.create_timer(TAP_IDLE, self._flush_idle, clock=steady_clock())
        node.add_pre_set_parameters_callback(self._before_parameters)

    def _clear(self):
        self._index = bytearray()
        self._ends = array('I')
        self._data = bytearray()
        self._held_steps = 0

    @property
    def pending(self) -> int:
        """Count the messages held but not yet published."""
        return len(self._index)

    def add(self, index: int, data: bytes) -> None:
        """Append one message published on topic ``index`` of the publishers (its bytes)."""
        self._index.append(index)
        self._data += data
        self._ends.append(len(self._data))

    def end_step(self) -> None:
        """Count one step; publish once ``steps`` steps are held."""
        self.last_fill = time.monotonic()
        self._held_steps += 1
        if self._held_steps >= self.steps:
            if self._held_steps < 2 * self.steps and self._flushes.defer(self):
                return                  # published at the end of the real-time step
            self.flush()

    def flush(self) -> None:
        """Publish the messages held (nothing when there are none)."""
        if not self._index:
            return
        payload = self._pack(self._record(topic_names=self.topic_names, topic_index=self._index,
                                          ends=self._ends, data=self._data))
        self._clear()
        self._flushes.forget(self)
        self.publisher.publish(payload)

    def _flush_idle(self):
        if self._index and time.monotonic() - self.last_fill >= TAP_IDLE:
            self.flush()

    def _before_parameters(self, parameters):
        # the parameter event follows: first what the process's nodes published before it
        self._flushes.flush_registered()
        return parameters
