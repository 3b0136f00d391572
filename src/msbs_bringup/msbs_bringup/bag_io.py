"""
Bag writing for the recorder: topic table, offered QoS and a time-ordering writer.

ROS-free at import (rosbags only; ``msbs_ros_common.qos`` and rclpy's QoS profiles are
imported lazily for the offered QoS recorded by default). The recorder node hands serialized
CDR bytes to :class:`BagRecorder`, which writes them to a rosbag2 bag (metadata version 9, MCAP
storage) in time order. The definitions and CDR layouts come from :mod:`msbs_ros_common.wire`.

"""

from dataclasses import dataclass
import heapq
import json
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

__all__ = [
    'BAG_VERSION',
    'BagRecorder',
    'BagIoError',
    'TOPICS',
    'TopicSpec',
    'default_offered_qos',
    'flush_open_chunk',
    'rosbags_qos',
    'TAP_TOPICS',
    'timeline_json',
]

#: rosbag2 metadata version written (custom_data exists from version 6 on).
BAG_VERSION = 9


class BagIoError(ValueError):
    """Raised for an unknown topic or a bad argument."""


@dataclass(frozen=True)
class TopicSpec:
    """
    One recorded topic.

    Attributes
    ----------
    name : str
        Topic name as in docs/architecture.md (relative names resolve in the node's namespace).
    msgtype : str
        ROS 2 type name, e.g. ``'msbs_interfaces/msg/PlantTruth'``.
    stamp : str
        Where the bag timestamp comes from: ``'header'`` (``header.stamp``, first field),
        ``'clock'`` (the ``clock`` field of rosgraph_msgs/Clock) or ``'receive'`` (the last
        simulated time the recorder saw on ``/clock``).
    qos : str
        ``'graph'`` (the publishers' ``msbs_ros_common.qos.PUBLISHER_QOS``) or
        ``'parameter_events'`` (rclpy's ``qos_profile_parameter_events``).

    """

    name: str
    msgtype: str
    stamp: str
    qos: str


#: Every topic of the graph, in the order of one lockstep step.
TOPICS: Tuple[TopicSpec, ...] = (
    TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', 'clock', 'graph'),
    TopicSpec('msbs/plant/truth', 'msbs_interfaces/msg/PlantTruth', 'header', 'graph'),
    TopicSpec('msbs/plant/measurement', 'msbs_interfaces/msg/Measurement', 'header', 'graph'),
    TopicSpec('msbs/sensor/measurement', 'msbs_interfaces/msg/Measurement', 'header', 'graph'),
    TopicSpec('msbs/controller/command', 'msbs_interfaces/msg/VoltageCommand', 'header',
              'graph'),
    TopicSpec('msbs/controller/status', 'msbs_interfaces/msg/ControllerStatus', 'header',
              'graph'),
    TopicSpec('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 'receive',
              'parameter_events'),
)


#: Record taps of the loop nodes (``msbs_ros_common.record_tap``: ``msbs/record/<node name>``):
#: the way the per-step messages of :data:`TOPICS` reach the recorder.
TAP_TOPICS: Tuple[str, ...] = ('msbs/record/plant_node', 'msbs/record/sensor_node',
                               'msbs/record/controller_node')


def rosbags_qos(profile) -> Qos:
    """
    Return the rosbags description of an rclpy QoS profile (policies matched by name).

    Parameters
    ----------
    profile : rclpy.qos.QoSProfile
        Or any object with its attributes (``history``, ``depth``, ``reliability``,
        ``durability``, ``deadline``, ``lifespan``, ``liveliness``,
        ``liveliness_lease_duration``, ``avoid_ros_namespace_conventions``).

    Returns
    -------
    rosbags.interfaces.Qos
        Stored as a topic's offered QoS in the bag metadata (``ros2 bag play`` republishes
        with it).

    """
    def duration(value) -> QosTime:
        ns = int(value.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(QosHistory[profile.history.name], int(profile.depth),
               QosReliability[profile.reliability.name], QosDurability[profile.durability.name],
               duration(profile.deadline), duration(profile.lifespan),
               QosLiveliness[profile.liveliness.name],
               duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def default_offered_qos() -> Dict[str, Qos]:
    """
    Return the offered QoS of each :attr:`TopicSpec.qos` kind, from the publishers' profiles.

    ``'graph'``: ``msbs_ros_common.qos.PUBLISHER_QOS`` (what every graph publisher offers);
    ``'parameter_events'``: rclpy's ``qos_profile_parameter_events``.
    """
    from msbs_ros_common.qos import PUBLISHER_QOS
    from rclpy.qos import qos_profile_parameter_events
    return {'graph': rosbags_qos(PUBLISHER_QOS),
            'parameter_events': rosbags_qos(qos_profile_parameter_events)}


def flush_open_chunk(writer) -> bool:
    """
    Write the open MCAP chunk of a rosbags ``Writer`` to disk and flush the file.

    rosbags' MCAP writer keeps the open chunk in memory until it reaches 1 MiB or the bag is
    closed and offers no public flush. This function is the one place that reaches into its
    storage (``storage.chunk.bio``, ``storage.close_chunk()``, ``storage.bio``);
    ``test_bag_io.py::test_flushed_messages_are_on_disk_before_the_bag_is_closed`` fails if
    rosbags changes them.

    Returns
    -------
    bool
        True if a chunk was written, False if there was nothing to write or the writer does
        not have the expected internals (the bag is then only complete at close).

    """
    storage = getattr(writer, 'storage', None)
    chunk = getattr(storage, 'chunk', None)
    bio = getattr(chunk, 'bio', None)
    if bio is None or not hasattr(storage, 'close_chunk') or not bio.tell():
        return False
    storage.close_chunk()
    storage.bio.flush()
    return True


class BagRecorder:
    """
    Write serialized messages of :data:`TOPICS` to a rosbag2 MCAP bag in time order.

    Messages are held in a reorder buffer and written once they are older than the newest
    timestamp seen minus ``reorder_window_ns``, so that the file is in timestamp order even
    when the executor delivers a step's messages interleaved with the next step's. Whatever
    is still buffered is written at :meth:`close`.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory to create (must not exist).
    typestore : Typestore
        ``msbs_ros_common.wire.MessageSet.typestore``; provides definitions and RIHS01
        hashes.
    topics : mapping of str to TopicSpec
        Resolved topic name -> spec.
    reorder_window_ns : int
        Reorder window [ns] of simulated time.
    offered_qos : mapping of str to rosbags.interfaces.Qos, optional
        Offered QoS recorded per :attr:`TopicSpec.qos` kind; default
        :func:`default_offered_qos` (the publishers' profiles).
    sync_interval_ns : int
        Simulated time [ns] between two :func:`flush_open_chunk`; 0: only at close.

    """

    def __init__(self, path, typestore, topics: Mapping[str, TopicSpec], *,
                 reorder_window_ns: int = 50_000_000,
                 offered_qos: Optional[Mapping[str, Qos]] = None,
                 sync_interval_ns: int = 100_000_000):
        if reorder_window_ns < 0:
            raise BagIoError('reorder_window_ns must be >= 0')
        self.path = Path(path)
        self._writer = Writer(self.path, version=BAG_VERSION,
                              storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._window = int(reorder_window_ns)
        self._sync_interval = int(sync_interval_ns)
        self._last_sync = 0
        self._specs = dict(topics)
        self._connections = {}
        offered = dict(default_offered_qos() if offered_qos is None else offered_qos)
        for name, spec in self._specs.items():
            if spec.qos not in offered:
                raise BagIoError(f'{name}: no offered QoS for kind {spec.qos!r}')
            self._connections[name] = self._writer.add_connection(
                name, spec.msgtype, typestore=typestore, offered_qos_profiles=[offered[spec.qos]])
        self._heap: List[Tuple[int, int, str, bytes]] = []
        self._seq = 0
        self._newest = 0
        self._last_written = -1
        self.late_messages = 0
        self.received: Dict[str, int] = {name: 0 for name in self._specs}
        self._closed = False

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one custom metadata entry (written at :meth:`close`; values are strings)."""
        self._writer.set_custom_data(key, str(value))

    def add(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """
        Queue one serialized message.

        Parameters
        ----------
        topic : str
            Resolved topic name (a key of ``topics``).
        timestamp_ns : int
            Bag timestamp [ns].
        data : bytes
            CDR bytes as received.

        """
        self.add_many(((topic, timestamp_ns, data),))

    def add_many(self, messages: Iterable[Tuple[str, int, bytes]]) -> None:
        """
        Queue several serialized messages, as :meth:`add` each, then write what is due once.

        Parameters
        ----------
        messages : iterable of (str, int, bytes)
            Topic, bag timestamp [ns] and CDR bytes of each message, in arrival order.

        Raises
        ------
        BagIoError
            A topic that is not recorded (the messages before it are queued).

        """
        connections, received, heap = self._connections, self.received, self._heap
        seq, newest = self._seq, self._newest
        try:
            for topic, timestamp_ns, data in messages:
                if topic not in connections:
                    raise BagIoError(f'topic {topic!r} is not recorded')
                received[topic] += 1
                stamp = int(timestamp_ns)
                heapq.heappush(heap, (stamp, seq, topic, bytes(data)))
                seq += 1
                if stamp > newest:
                    newest = stamp
        finally:
            self._seq, self._newest = seq, newest
        self._flush(newest - self._window)

    def _flush(self, upto_ns: Optional[int]) -> None:
        heap, write, connections = self._heap, self._writer.write, self._connections
        last = self._last_written
        while heap and (upto_ns is None or heap[0][0] <= upto_ns):
            stamp, _, topic, data = heapq.heappop(heap)
            if stamp < last:
                self.late_messages += 1
            else:
                last = stamp
            write(connections[topic], stamp, data)
        self._last_written = last
        if self._sync_interval and last - self._last_sync >= self._sync_interval:
            self._sync()

    def _sync(self) -> None:
        """
        Put what was written so far on disk as a complete MCAP chunk.

        Without it a recorder killed with SIGKILL would leave nothing (rosbags keeps the open
        chunk in memory). Closing the chunk every ``sync_interval_ns`` of simulated time and
        flushing the file bounds the loss to that interval plus the reorder window: an MCAP
        stream reader recovers the rest of a killed recording (``metadata.yaml`` is only
        written at close; docs/recording.md).
        """
        self._last_sync = self._last_written
        flush_open_chunk(self._writer)

    def counts(self) -> Dict[str, int]:
        """Return the number of messages received per topic."""
        return dict(self.received)

    def close(self) -> None:
        """Write the buffered messages, the metadata and close the bag (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._flush(None)
        self.set_custom_data('late_messages', str(self.late_messages))
        self._writer.close()


def timeline_json(entries: Sequence[Mapping]) -> str:
    """Encode a strategy timeline (list of dicts) as the JSON stored in custom metadata."""
    return json.dumps(list(entries), sort_keys=True)
