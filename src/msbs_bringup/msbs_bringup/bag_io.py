"""
Bag writing for the recorder: typestore, topic table, stamps and a time-ordering writer.

ROS-free at import (rosbags only; ``ament_index_python`` is imported lazily to find the
installed message definitions, ``msbs_ros_common.qos`` and rclpy's QoS profiles lazily for the
offered QoS recorded by default). The recorder node hands serialized CDR bytes to
:class:`BagRecorder`, which writes them to a rosbag2 bag (metadata version 9, MCAP storage) in
time order.

"""

from dataclasses import dataclass
import heapq
import json
from pathlib import Path
import struct
from typing import Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple

from msbs_ros_common.stamps import time_to_ns
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

__all__ = [
    'BAG_VERSION',
    'BATCH_TOPICS',
    'BatchSpec',
    'BagRecorder',
    'BagIoError',
    'PROJECT_MESSAGES',
    'TOPICS',
    'TopicSpec',
    'default_offered_qos',
    'find_msg_dir',
    'flush_open_chunk',
    'project_typestore',
    'rosbags_qos',
    'stamp_ns_from_cdr',
    'status_labels_from_cdr',
    'StatusLabels',
    'TAP_TOPICS',
    'timeline_json',
]

#: rosbag2 metadata version written (custom_data exists from version 6 on).
BAG_VERSION = 9

#: Names of the project's messages (``msbs_interfaces/msg/<name>``).
PROJECT_MESSAGES = ('Measurement', 'VoltageCommand', 'PlantTruth', 'ControllerStatus',
                    'PlantTruthBatch', 'ControllerStatusBatch', 'RecordBatch')


class BagIoError(ValueError):
    """Raised for a missing message definition, an unknown topic or a bad CDR buffer."""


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


@dataclass(frozen=True)
class BatchSpec:
    """
    A batched topic: its messages are written to the bag one sample at a time.

    Attributes
    ----------
    name : str
        Topic of the batches (``samples``: the per-step messages in step order).
    msgtype : str
        Type of the batch message.
    topic : str
        The per-step topic of :data:`TOPICS` each sample is written to.

    """

    name: str
    msgtype: str
    topic: str


#: Topics carrying N steps per message (a node's ``batch_steps`` > 1), and where in the bag.
BATCH_TOPICS: Tuple[BatchSpec, ...] = (
    BatchSpec('msbs/plant/truth_batch', 'msbs_interfaces/msg/PlantTruthBatch',
              'msbs/plant/truth'),
    BatchSpec('msbs/controller/status_batch', 'msbs_interfaces/msg/ControllerStatusBatch',
              'msbs/controller/status'),
)


#: Record taps of the loop nodes (``msbs_ros_common.record_tap``: ``msbs/record/<node name>``)
#: that a recorder with ``record_taps`` reads instead of the graph topics of :data:`TOPICS`.
TAP_TOPICS: Tuple[str, ...] = ('msbs/record/plant_node', 'msbs/record/sensor_node',
                               'msbs/record/controller_node')


def find_msg_dir(msg_dir: Optional[str] = None) -> Path:
    """
    Return the directory holding the project's ``.msg`` files.

    Parameters
    ----------
    msg_dir : str, optional
        Explicit directory. Empty or None: ``share/msbs_interfaces/msg`` of the installed
        package found with ament_index_python.

    Returns
    -------
    pathlib.Path
        Directory containing ``<name>.msg`` for every name in :data:`PROJECT_MESSAGES`.

    Raises
    ------
    BagIoError
        The package is not installed or a definition is missing.

    """
    if msg_dir:
        path = Path(msg_dir)
    else:
        try:
            from ament_index_python.packages import (
                get_package_share_directory,
                PackageNotFoundError,
            )
        except ImportError as exc:  # pragma: no cover - ament_index is part of ROS
            raise BagIoError('ament_index_python is not importable; pass msg_dir') from exc
        try:
            path = Path(get_package_share_directory('msbs_interfaces')) / 'msg'
        except PackageNotFoundError as exc:
            raise BagIoError(
                'package msbs_interfaces not found in AMENT_PREFIX_PATH; pass msg_dir') from exc
    missing = [n for n in PROJECT_MESSAGES if not (path / f'{n}.msg').is_file()]
    if missing:
        raise BagIoError(f'message definitions {missing} not found in {path}')
    return path


def project_typestore(msg_dir: Optional[str] = None):
    """
    Build a ROS 2 Jazzy typestore with the project's messages registered from .msg files.

    Parameters
    ----------
    msg_dir : str, optional
        See :func:`find_msg_dir`.

    Returns
    -------
    rosbags.typesys.store.Typestore
        Typestore knowing every type in :data:`TOPICS`.

    """
    path = find_msg_dir(msg_dir)
    types = {}
    for name in PROJECT_MESSAGES:
        text = (path / f'{name}.msg').read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, f'msbs_interfaces/msg/{name}'))
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(types)
    return store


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


def stamp_ns_from_cdr(data: bytes) -> int:
    """
    Read the leading ``builtin_interfaces/Time`` of a CDR message without deserializing.

    Every header-stamped message of the project starts with ``std_msgs/Header`` whose first
    field is the stamp; rosgraph_msgs/Clock starts with its ``clock`` Time. After the 4-byte
    encapsulation header come ``int32 sec`` and ``uint32 nanosec``.

    Parameters
    ----------
    data : bytes
        Serialized message (CDR, little or big endian).

    Returns
    -------
    int
        Stamp [ns].

    Raises
    ------
    BagIoError
        Buffer too short or unknown encapsulation.

    """
    if len(data) < 12:
        raise BagIoError(f'CDR buffer of {len(data)} bytes is too short for a stamp')
    layout = _STAMPS.get(data[1])
    if layout is None:
        _byte_order(data)                           # raises: unknown encapsulation
    return time_to_ns(*layout.unpack_from(data, 4))


#: The leading Time (int32 sec, uint32 nanosec) of a CDR message by its encapsulation kind.
_STAMPS = {0x01: struct.Struct('<iI'), 0x00: struct.Struct('>iI')}


def _byte_order(buf) -> str:
    """Return the struct byte order ('<' or '>') of a CDR buffer's encapsulation header."""
    kind = buf[1]
    if kind == 0x01:
        return '<'
    if kind == 0x00:
        return '>'
    raise BagIoError(f'unknown CDR encapsulation 0x{kind:02x}')


class StatusLabels(NamedTuple):
    """The fields of a ControllerStatus that the strategy timeline needs."""

    stamp_ns: int
    step: int
    strategy: str
    previous_strategy: str
    switch_count: int


def _cdr_string(buf, pos: int, fmt: str) -> Tuple[str, int]:
    """Return the CDR string at ``pos`` (4-aligned length with NUL, then bytes) and the end."""
    pos += -pos % 4
    (size,) = struct.unpack_from(fmt + 'I', buf, pos)
    pos += 4
    if size < 1 or pos + size > len(buf):
        raise BagIoError(f'CDR string of {size} bytes at {pos} outside the buffer')
    return bytes(buf[pos:pos + size - 1]).decode('utf-8'), pos + size


def status_labels_from_cdr(data: bytes) -> StatusLabels:
    """
    Read stamp, step, strategy, previous strategy and switch count of a ControllerStatus.

    The recorder needs only these leading fields of every status for its strategy timeline;
    reading them from the CDR bytes costs a small fraction of deserializing the whole message.
    The layout is that of ``msbs_interfaces/msg/ControllerStatus`` (XCDR1: each primitive
    aligned to its size, counted from the end of the 4-byte encapsulation header):
    ``header`` (``stamp`` int32 + uint32, ``frame_id`` string), ``uint64 step``, ``string
    strategy``, ``string previous_strategy``, ``builtin_interfaces/Time last_switch_stamp``,
    ``uint32 switch_count``.

    Parameters
    ----------
    data : bytes
        Serialized ControllerStatus (CDR, little or big endian).

    Returns
    -------
    StatusLabels

    Raises
    ------
    BagIoError
        Buffer too short or unknown encapsulation.

    """
    stamp = stamp_ns_from_cdr(data)
    fmt = _byte_order(data)
    body = memoryview(data)[4:]
    try:
        _, pos = _cdr_string(body, 8, fmt)                   # header.frame_id
        pos += -pos % 8
        (step,) = struct.unpack_from(fmt + 'Q', body, pos)
        strategy, pos = _cdr_string(body, pos + 8, fmt)
        previous, pos = _cdr_string(body, pos, fmt)
        pos += -pos % 4
        (switch_count,) = struct.unpack_from(fmt + 'I', body, pos + 8)   # after the Time
    except struct.error as exc:
        raise BagIoError(f'ControllerStatus CDR buffer of {len(data)} bytes too short') \
            from exc
    return StatusLabels(stamp, step, strategy, previous, switch_count)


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
        From :func:`project_typestore`; provides definitions and RIHS01 hashes.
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
