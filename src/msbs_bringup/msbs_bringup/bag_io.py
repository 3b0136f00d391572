"""
Bag writing for the recorder: topic table, offered QoS and a time-ordering writer.

ROS-free at import (rosbags only; ``msbs_ros_common.qos`` and rclpy's QoS profiles are
imported lazily for the offered QoS recorded by default). The recorder node hands serialized
CDR bytes to :class:`BagRecorder`, which writes them to a rosbag2 bag (metadata version 9, MCAP
storage) in time order. The definitions and CDR layouts come from :mod:`msbs_ros_common.wire`.

A failed write (a full disk, a quota, an I/O error) ends the recording, not the bag: the
recorder keeps a reserve file in the bag directory, cuts the MCAP file back to its last complete
chunk, frees the reserve and closes the bag in its place (:class:`BagRecorder`,
:class:`BagWriteError`).

"""

from dataclasses import dataclass
import errno
import heapq
import json
import os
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
from rosbags.rosbag2.storage_mcap import McapWriter

__all__ = [
    'BAG_VERSION',
    'BagRecorder',
    'BagIoError',
    'BagWriteError',
    'TOPICS',
    'TopicSpec',
    'default_offered_qos',
    'describe_os_error',
    'RESERVE_BYTES',
    'RESERVE_NAME',
    'RESERVE_PER_CHUNK',
    'RESERVE_STEP',
    'flush_open_chunk',
    'rosbags_qos',
    'TAP_TOPICS',
    'timeline_json',
]

#: rosbag2 metadata version written (custom_data exists from version 6 on).
BAG_VERSION = 9


#: Disk space [bytes] a bag holds in reserve from its start (:data:`RESERVE_NAME`), to close
#: it on a full disk: the open chunk (at most 1 MiB of messages in rosbags' MCAP writer, plus
#: their index: 1.4 MiB at most), the summary's entries of the first :data:`RESERVE_STEP` /
#: :data:`RESERVE_PER_CHUNK` chunks, the rest of the summary and ``metadata.yaml``.
RESERVE_BYTES = 3 * 2**20
#: Reserve per complete chunk [bytes]: the chunk's entry in the summary (143 bytes for the
#: seven recorded topics).
RESERVE_PER_CHUNK = 256
#: The reserve grows by this much [bytes] each time the chunks need it (every 4096 chunks, 410 s
#: of simulated time at the recorder's 0.1 s sync interval).
RESERVE_STEP = 2**20
#: The reserve file in the bag directory; deleted when the bag is closed.
RESERVE_NAME = '.disk_reserve'


class BagIoError(ValueError):
    """Raised for an unknown topic or a bad argument."""


class BagWriteError(Exception):
    """
    The bag could not be written (an ``OSError`` of the file system): the recording has ended.

    Attributes
    ----------
    path : pathlib.Path
        The bag directory.
    cause : OSError
        The error of the file system (``ENOSPC``, ``EDQUOT``, ``EIO``, ...).
    stage : str
        What was being written: ``'open'``, ``'messages'``, ``'reserve'`` (growing the
        reserve) or ``'close'`` (:data:`STAGES`).

    """

    #: What each stage is, in the message.
    STAGES = {'open': 'opening the bag', 'messages': 'writing messages',
              'reserve': 'growing the disk reserve', 'close': 'closing the bag'}

    def __init__(self, path, cause: OSError, stage: str):
        self.path = Path(path)
        self.cause = cause
        self.stage = stage
        super().__init__(f'bag {self.path}: {describe_os_error(cause)} '
                         f'({self.STAGES.get(stage, stage)})')


def describe_os_error(error: OSError) -> str:
    """Return ``'<strerror> (<errno name>)'`` of an ``OSError``, e.g. ``ENOSPC``."""
    code = getattr(error, 'errno', None)
    name = errno.errorcode.get(code, str(code)) if code is not None else type(error).__name__
    return f'{error.strerror or error} ({name})'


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
    closed and offers no public flush. This function and :class:`_McapGuard` are the places
    that reach into its storage (``storage.chunk.bio``, ``storage.close_chunk()``,
    ``storage.bio``);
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


class _AppendFile:
    """
    The MCAP file as rosbags' MCAP writer writes it: append only, buffered here.

    Every byte written is either on disk (``os.write`` took it) or in this object's buffer, so
    after a failed write the file is cut back exactly to any earlier position (:meth:`cut`).
    Python's ``BufferedWriter`` keeps an unwritten rest it retries at ``close`` and at garbage
    collection, wherever the file position is by then.
    """

    def __init__(self, fd: int, position: int, buffer_size: int = 1 << 16):
        self._fd = fd
        self._on_disk = position
        self._buffer = bytearray()
        self._size = buffer_size

    def write(self, data) -> int:
        """Append ``data``; write the buffer once it holds ``buffer_size`` bytes."""
        self._buffer += data
        if len(self._buffer) >= self._size:
            self.flush()
        return len(data)

    def tell(self) -> int:
        """Return the position after the last byte appended."""
        return self._on_disk + len(self._buffer)

    def flush(self) -> None:
        """Write the buffer (``OSError`` leaves what was not written in the buffer)."""
        buffer = self._buffer
        while buffer:
            written = os.write(self._fd, buffer)
            del buffer[:written]
            self._on_disk += written

    def cut(self, position: int) -> None:
        """Drop every byte from ``position`` on, written or buffered."""
        if position >= self._on_disk:
            del self._buffer[position - self._on_disk:]
        else:
            os.ftruncate(self._fd, position)
            os.lseek(self._fd, position, os.SEEK_SET)
            self._on_disk = position
            self._buffer.clear()

    def close(self) -> None:
        """Write the buffer and close the file (kept open if the write fails)."""
        if self._fd < 0:
            return
        self.flush()
        os.close(self._fd)
        self._fd = -1

    def discard(self) -> None:
        """Close the file without writing the buffer."""
        self._buffer.clear()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class _ClosedStorage:
    """Stands for an MCAP file already closed, for ``Writer.close`` to write metadata.yaml."""

    def __init__(self, path: Path):
        self.path = path

    def close(self, version: int, metadata: str) -> None:
        """Do nothing: the file has its summary."""


class _McapGuard:
    """
    Keep track of where the bag's MCAP file can be cut back to after a failed write.

    This reaches into rosbags' MCAP writer (``McapWriter``: its file ``bio``, the open chunk
    ``chunk``, ``close_chunk``), as :func:`flush_open_chunk` does: it replaces the file with an
    :class:`_AppendFile` and wraps ``close_chunk`` to write each complete chunk to disk and
    note where it ends. ``test_recorder_disk_full.py`` fails if rosbags changes them.

    Attributes
    ----------
    good_end : int
        File position after the last complete chunk and its message index, written or still
        buffered: where the writer's state (its list of chunks, the open chunk) goes on.
    disk_end, disk_messages, disk_end_ns : int
        File position after the last complete chunk on disk, the number of messages in the
        chunks before it and the latest of their stamps (-1: none).
    on_chunk : callable or None
        Called with the number of complete chunks after each.

    """

    def __init__(self, writer: Writer):
        storage = writer.storage
        chunk = getattr(storage, 'chunk', None)
        if not isinstance(storage, McapWriter) or not hasattr(storage, 'bio') \
                or not hasattr(storage, 'close_chunk') or not hasattr(chunk, 'msgs') \
                or not hasattr(chunk, 'message_end_time'):
            raise BagIoError('rosbags MCAP writer internals are not those bag_io knows '
                             '(bio, chunk.msgs, close_chunk): check the rosbags version')
        self.storage = storage
        old = storage.bio
        old.flush()
        self.file = _AppendFile(os.dup(old.fileno()), old.tell())
        old.close()
        storage.bio = self.file
        self.good_end = self.disk_end = self.file.tell()
        self.disk_messages = 0
        self.disk_end_ns = -1
        self.on_chunk = None
        self._chunked = (0, -1)
        close_chunk = storage.close_chunk

        def close_and_write_chunk():
            pending = storage.chunk
            count = sum(len(msgs) for msgs in pending.msgs.values())
            end = pending.message_end_time if count else -1
            close_chunk()
            self.good_end = self.file.tell()
            messages, end_ns = self._chunked
            self._chunked = (messages + count, max(end_ns, end))
            self.file.flush()
            self.disk_end = self.good_end
            self.disk_messages, self.disk_end_ns = self._chunked
            if self.on_chunk is not None:
                self.on_chunk(len(storage.chunks))

        storage.close_chunk = close_and_write_chunk

    def cut_to_state(self) -> None:
        """Cut the file back to :attr:`good_end`, where the writer goes on from."""
        self.file.cut(self.good_end)

    def end_at_disk(self) -> None:
        """Cut the file back to :attr:`disk_end` and close it (no summary)."""
        self.file.cut(self.disk_end)
        self.file.close()


class _Reserve:
    """A file of ``size`` allocated bytes, freed by :meth:`release` to close a full bag."""

    def __init__(self, path: Path, size: int):
        self.path = path
        self.size = 0
        if size > 0:
            self.grow(size)

    def grow(self, size: int) -> None:
        """Allocate the file to ``size`` bytes (``OSError`` when the disk has no room)."""
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            os.posix_fallocate(fd, 0, size)
        finally:
            os.close(fd)
        self.size = size

    def release(self) -> None:
        """Delete the file (idempotent)."""
        self.path.unlink(missing_ok=True)
        self.size = 0


class BagRecorder:
    """
    Write serialized messages of :data:`TOPICS` to a rosbag2 MCAP bag in time order.

    Messages are held in a reorder buffer and written once they are older than the newest
    timestamp seen minus ``reorder_window_ns``, so that the file is in timestamp order even
    when the executor delivers a step's messages interleaved with the next step's. Whatever
    is still buffered is written at :meth:`close`.

    A write the file system refuses (``OSError``: ``ENOSPC``, ``EDQUOT``, ``EIO``, ...) ends the
    recording: the call that met it raises :class:`BagWriteError` (:attr:`failure`), the
    messages still in the reorder buffer are dropped, and every later :meth:`add` is dropped
    and counted, without writing. :meth:`close` then ends the bag: it cuts the MCAP file back to
    the end of its last complete chunk, deletes the reserve file (:data:`RESERVE_NAME`,
    ``reserve_bytes`` allocated at open, more as chunks accumulate) and in its room writes the
    open chunk, the summary and ``metadata.yaml``, so that the bag opens with rosbags and holds
    every message handed to the MCAP writer before the failure. If that fails as well (a
    reserve too small, space taken by another process) the file is cut back to its last
    complete chunk again and has no summary: an MCAP stream reader
    (``mcap.stream_reader.StreamReader``) reads every complete chunk. :meth:`failure_report`
    says which.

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
    reserve_bytes : int
        Disk space [bytes] held in reserve for closing the bag after a failed write
        (:data:`RESERVE_BYTES`); 0: none (a bag on a full disk then keeps its complete chunks,
        readable by an MCAP stream reader, and no summary).

    Raises
    ------
    BagWriteError
        The bag directory, the MCAP file or the reserve could not be written (a full disk at
        open); what was created is removed.

    """

    def __init__(self, path, typestore, topics: Mapping[str, TopicSpec], *,
                 reorder_window_ns: int = 50_000_000,
                 offered_qos: Optional[Mapping[str, Qos]] = None,
                 sync_interval_ns: int = 100_000_000,
                 reserve_bytes: int = RESERVE_BYTES):
        if reorder_window_ns < 0:
            raise BagIoError('reorder_window_ns must be >= 0')
        if reserve_bytes < 0:
            raise BagIoError('reserve_bytes must be >= 0')
        self.path = Path(path)
        self._writer = Writer(self.path, version=BAG_VERSION,
                              storage_plugin=StoragePlugin.MCAP)
        self._reserve = _Reserve(self.path / RESERVE_NAME, 0)
        self._reserve_base = int(reserve_bytes)
        try:
            self._writer.open()
            self._guard = _McapGuard(self._writer)
            if self._reserve_base:
                self._reserve.grow(self._reserve_base)
        except OSError as error:
            self._remove_unopened()
            raise BagWriteError(self.path, error, 'open') from error
        if self._reserve_base:
            self._guard.on_chunk = self._grow_reserve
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
        #: the write error that ended the recording, None while it goes on
        self.failure: Optional[BagWriteError] = None
        #: messages received but not in the bag (reorder buffer at the failure, later adds,
        #: and the open chunk when the bag could not be closed)
        self.lost_messages = 0
        self._outcome = ''
        self._salvage_error = ''
        self._reserve_refused = False

    def _remove_unopened(self) -> None:
        """Remove the files of a bag that could not be opened, and its directory if empty."""
        storage = self._writer.storage
        self._writer.storage = None
        bio = getattr(storage, 'bio', None)
        if isinstance(bio, _AppendFile):
            bio.discard()
        elif bio is not None:
            try:
                bio.close()             # closes the file even when its flush fails
            except OSError:
                pass
        self._reserve.release()
        if storage is not None:
            storage.path.unlink(missing_ok=True)
        try:
            self.path.rmdir()
        except OSError:
            pass

    def _grow_reserve(self, chunks: int) -> None:
        """Keep room in the reserve for the summary entries of ``chunks`` complete chunks."""
        held = self._reserve.size - self._reserve_base + RESERVE_STEP   # the base holds a step
        if RESERVE_PER_CHUNK * chunks > held:
            try:
                self._reserve.grow(self._reserve.size + RESERVE_STEP)
            except OSError:
                self._reserve_refused = True
                raise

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

        Raises
        ------
        BagWriteError
            As :meth:`add_many`.

        """
        self.add_many(((topic, timestamp_ns, data),))

    def add_many(self, messages: Iterable[Tuple[str, int, bytes]]) -> None:
        """
        Queue several serialized messages, as :meth:`add` each, then write what is due once.

        After a failed write (:attr:`failure`) the messages are dropped and counted in
        :attr:`lost_messages`.

        Parameters
        ----------
        messages : iterable of (str, int, bytes)
            Topic, bag timestamp [ns] and CDR bytes of each message, in arrival order.

        Raises
        ------
        BagIoError
            A topic that is not recorded (the messages before it are queued).
        BagWriteError
            The file system refused a write (once: the recording has ended).

        """
        if self.failure is not None:
            self.lost_messages += sum(1 for _ in messages)
            return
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
        self._write_due(newest - self._window, 'messages')

    def _write_due(self, upto_ns: Optional[int], stage: str) -> None:
        """Write the messages due; a refused write ends the recording (``BagWriteError``)."""
        try:
            self._flush(upto_ns)
        except OSError as error:
            self.failure = BagWriteError(
                self.path, error, 'reserve' if self._reserve_refused else stage)
            self.lost_messages += len(self._heap)
            self._heap.clear()
            raise self.failure from error

    def _flush(self, upto_ns: Optional[int]) -> None:
        heap, write, connections = self._heap, self._writer.write, self._connections
        last = self._last_written
        while heap and (upto_ns is None or heap[0][0] <= upto_ns):
            stamp, _, topic, data = heapq.heappop(heap)
            if stamp < last:
                self.late_messages += 1
            else:
                last = stamp
            try:
                write(connections[topic], stamp, data)
            except OSError:
                # the MCAP writer holds the message (its open chunk): counted in the metadata
                self._count_written(connections[topic], stamp)
                raise
        self._last_written = last
        if self._sync_interval and last - self._last_sync >= self._sync_interval:
            self._sync()

    def _count_written(self, connection, stamp: int) -> None:
        """Count a message the MCAP writer took before a write of its file failed."""
        writer = self._writer
        writer.counts[connection.id] += 1
        writer.min_timestamp = min(stamp, writer.min_timestamp)
        writer.max_timestamp = max(stamp, writer.max_timestamp)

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
        """
        Write the buffered messages, the metadata and close the bag (idempotent).

        After a failed write the bag is ended as the class describes; the error is not raised
        again.

        Raises
        ------
        BagWriteError
            The file system refused a write of the close (the bag is ended all the same).

        """
        if self._closed:
            return
        self._closed = True
        self._guard.on_chunk = None                 # no more reserve needed
        if self.failure is not None:
            self._end_failed()
            return
        try:
            self._write_due(None, 'close')
            self.set_custom_data('late_messages', str(self.late_messages))
            self._writer.close()
        except BagWriteError:
            pass
        except OSError as error:
            self.failure = BagWriteError(self.path, error, 'close')
        else:
            self._reserve.release()
            return
        self._end_failed()
        raise self.failure from self.failure.cause

    def _end_failed(self) -> None:
        """Close the bag after a failed write in the room of the reserve (class docstring)."""
        writer, guard = self._writer, self._guard
        self.set_custom_data('late_messages', str(self.late_messages))
        self.set_custom_data('write_error', str(self.failure))
        self.set_custom_data('messages_not_written', str(self.lost_messages))
        tmp = writer.metapath.with_suffix('.yaml.tmp')
        try:
            self._reserve.release()
            tmp.unlink(missing_ok=True)
            if writer.storage is None:  # the MCAP file is complete: only metadata.yaml failed
                writer.storage = _ClosedStorage(guard.storage.path)
            else:
                guard.cut_to_state()
            writer.close()
            self._outcome = 'closed'
            return
        except OSError as error:
            self._salvage_error = describe_os_error(error)
        storage, writer.storage = writer.storage, None
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        if storage is None or isinstance(storage, _ClosedStorage):
            self._outcome = 'no metadata'
            return
        self._outcome = 'stream'
        try:
            guard.end_at_disk()
        except OSError:                 # an I/O error: the complete chunks stay as they are
            guard.file.discard()
        self.lost_messages += sum(writer.counts.values()) - guard.disk_messages

    def failure_report(self) -> str:
        """
        Return one line on the failed write and what the bag holds ('' without a failure).

        Complete only after :meth:`close`.
        """
        if self.failure is None:
            return ''
        text = f'{self.failure}; recording stopped'
        writer, guard = self._writer, self._guard
        count = sum(writer.counts.values())
        if self._outcome == 'closed':
            end = f' up to {writer.max_timestamp * 1e-9:.4f} s' if count else ''
            text += (f'; the bag is closed and readable: {count} messages{end}, '
                     f'{self.lost_messages} messages not written')
        elif self._outcome == 'no metadata':
            text += (f'; metadata.yaml could not be written ({self._salvage_error}): the MCAP '
                     f'file is complete, {count} messages (an MCAP reader opens it)')
        elif self._outcome == 'stream':
            end = f' up to {guard.disk_end_ns * 1e-9:.4f} s' if guard.disk_messages else ''
            text += (f'; the bag could not be closed ({self._salvage_error}): its MCAP file '
                     f'holds {guard.disk_messages} messages{end} in complete chunks, readable '
                     'by an MCAP stream reader, and has no summary and no metadata.yaml; '
                     f'{self.lost_messages} messages not written')
        return text


def timeline_json(entries: Sequence[Mapping]) -> str:
    """Encode a strategy timeline (list of dicts) as the JSON stored in custom metadata."""
    return json.dumps(list(entries), sort_keys=True)
