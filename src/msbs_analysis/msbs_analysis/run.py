"""
Load one recorded msbs bag into numpy arrays (:func:`load_run`).

The message definitions are taken from the bag itself (rosbags ``AnyReader`` registers them
and checks their RIHS01 hashes), so no ROS install is needed. Topics are matched by the
suffix of their name, so a bag recorded in a namespace loads the same way. The messages of a
topic are decoded together from their CDR bytes (the columnar decoder of the wire layer,
:mod:`msbs_ros_common.wire`, with the bag's own definitions), not one by one, located in the
MCAP file without rosbags' per-message iteration (:mod:`msbs_analysis.mcap_scan`); a bag that
cannot be scanned that way (several files, compressed chunks, SQLite3 storage) is read and
deserialized by rosbags message by message, as is a type the bulk decoder does not handle.
Messages whose bytes do not fit their definition (a truncated message, a bag whose schema is
not its data's) raise :class:`BagReadError` naming the topic, the type and the byte offset.
The custom metadata comes from rosbags' reading of ``metadata.yaml``.

"""

from dataclasses import dataclass, field
import json
from pathlib import Path
from typing import Dict, List, Mapping, NamedTuple, Optional, Tuple

from msbs_ros_common.wire import MessageSet, UnsupportedLayout
import numpy as np
from rosbags.highlevel import AnyReader

from .mcap_scan import McapScanError, scan_mcap
from .stamps import stamp_seconds

__all__ = [
    'BagReadError',
    'ParameterChange',
    'Run',
    'Series',
    'SwitchEvent',
    'TOPIC_SUFFIXES',
    'load_run',
]

#: Attribute of :class:`Run` -> topic name suffix.
TOPIC_SUFFIXES = {
    'truth': 'msbs/plant/truth',
    'plant_measurement': 'msbs/plant/measurement',
    'measurement': 'msbs/sensor/measurement',
    'command': 'msbs/controller/command',
    'status': 'msbs/controller/status',
}


class BagReadError(ValueError):
    """Raised for a missing or unreadable bag."""


@dataclass(frozen=True)
class Series:
    """
    One topic as arrays, one entry per message in stamp order.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        ``header.stamp`` [s] (simulated time).
    fields : dict of str to numpy.ndarray
        Field name -> values: shape (n,) float/bool/int for scalars, (n, k) for fixed-size
        arrays, object arrays for strings and variable-length sequences.

    """

    t: np.ndarray
    fields: Mapping[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        """Return the array of field ``name``."""
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f'field {name!r} not in {sorted(self.fields)}') from None

    def __len__(self) -> int:
        """Return the number of messages."""
        return int(self.t.size)

    def select(self, mask) -> 'Series':
        """Return the messages where ``mask`` is True."""
        mask = np.asarray(mask)
        return Series(self.t[mask], {k: v[mask] for k, v in self.fields.items()})


@dataclass(frozen=True)
class SwitchEvent:
    """
    A change of the active strategy seen in the controller status.

    Attributes
    ----------
    t : float
        Stamp of the first status with the new strategy [s].
    step : int
        Its control step [-].
    previous : str
        Strategy before.
    strategy : str
        Strategy after.

    """

    t: float
    step: int
    previous: str
    strategy: str


@dataclass(frozen=True)
class ParameterChange:
    """
    One changed or new parameter from ``/parameter_events``.

    Attributes
    ----------
    t : float
        Bag timestamp [s] (simulated time of the recorder).
    node : str
        Fully qualified node name.
    name : str
        Parameter name.
    value : object
        New value (bool, int, float, str or list).

    """

    t: float
    node: str
    name: str
    value: object


@dataclass(frozen=True)
class Run:
    """
    One recorded run.

    Attributes
    ----------
    path : pathlib.Path
        Bag directory.
    metadata : dict of str to str
        Custom metadata of the bag (scenario, git_commit, seed, strategy_timeline ...).
    truth, plant_measurement, measurement, command, status : Series or None
        Topics (None when not in the bag).
    clock : numpy.ndarray, shape (n,)
        ``/clock`` values [s].
    switches : tuple of SwitchEvent
        Strategy changes in the status stream.
    parameter_changes : tuple of ParameterChange
        Parameters set during the run.
    counts : dict of str to int
        Messages per topic in the bag.

    """

    path: Path
    metadata: Mapping[str, str]
    truth: Optional[Series]
    plant_measurement: Optional[Series]
    measurement: Optional[Series]
    command: Optional[Series]
    status: Optional[Series]
    clock: np.ndarray
    switches: Tuple[SwitchEvent, ...]
    parameter_changes: Tuple[ParameterChange, ...] = ()
    counts: Mapping[str, int] = field(default_factory=dict)

    @property
    def scenario(self) -> str:
        """Return the scenario name from the metadata ('' if absent)."""
        return str(self.metadata.get('scenario', ''))

    @property
    def name(self) -> str:
        """Return the scenario name, or the bag directory name."""
        return self.scenario or self.path.name

    @property
    def strategy_timeline(self) -> List[dict]:
        """Return the recorder's strategy timeline (list of dicts; empty if absent)."""
        text = self.metadata.get('strategy_timeline')
        return json.loads(text) if text else []


def _series(messages: List[object]) -> Series:
    t = np.array([stamp_seconds(m.header.stamp) if hasattr(m, 'header') else np.nan
                  for m in messages], dtype=float)
    order = np.argsort(t, kind='stable')
    fields: Dict[str, np.ndarray] = {}
    if messages:
        names = [n for n in messages[0].__dataclass_fields__
                 if n != 'header' and not n.startswith('__')]
        for name in names:
            values = [getattr(m, name) for m in messages]
            first = values[0]
            if isinstance(first, np.ndarray):
                if all(v.shape == first.shape for v in values) and first.dtype != object:
                    arr = np.stack(values)
                else:
                    arr = np.empty(len(values), dtype=object)
                    arr[:] = [list(v) for v in values]
            elif isinstance(first, (bool, np.bool_)):
                arr = np.array(values, dtype=bool)
            elif isinstance(first, (int, float, np.integer, np.floating)):
                arr = np.array(values, dtype=float)
            elif isinstance(first, str):
                arr = np.array(values, dtype=object)
            elif hasattr(first, 'sec'):
                arr = np.array([stamp_seconds(v) for v in values], dtype=float)
            else:
                arr = np.empty(len(values), dtype=object)
                arr[:] = [list(v) if isinstance(v, (list, tuple)) else v for v in values]
            fields[name] = arr[order]
    return Series(t[order], fields)


class _Messages(NamedTuple):
    """The serialized messages of one topic: ``buffer[offsets[i]:offsets[i] + lengths[i]]``."""

    topic: str
    msgtype: str
    buffer: bytes
    offsets: np.ndarray
    lengths: np.ndarray
    log_times: np.ndarray

    def raw(self, i: int) -> bytes:
        start = int(self.offsets[i])
        return bytes(self.buffer[start:start + int(self.lengths[i])])


def _series_of(messages: _Messages, layouts: MessageSet) -> Series:
    """Decode one topic's messages together; rosbags one by one if the layout is unsupported."""
    try:
        columns = layouts.layout(messages.msgtype).columns(
            messages.buffer, messages.offsets, messages.lengths, topic=messages.topic)
    except UnsupportedLayout:
        deserialize = layouts.typestore.deserialize_cdr
        return _series([deserialize(messages.raw(i), messages.msgtype)
                        for i in range(messages.offsets.size)])
    order = np.argsort(columns.stamps, kind='stable')
    return Series(columns.stamps[order], {k: v[order] for k, v in columns.items()})


def _scanned(path: Path, wanted) -> Dict[str, _Messages]:
    """Locate the wanted topics' messages in the bag's single MCAP file (McapScanError if not)."""
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise McapScanError(f'{path}: {len(files)} MCAP files')
    scan = scan_mcap(files[0])
    out = {}
    for channel in scan.channels.values():
        if channel.topic in wanted:
            out[channel.topic] = _Messages(channel.topic, wanted[channel.topic], scan.buffer,
                                           channel.offsets, channel.lengths, channel.log_times)
    return out


def _switches(status: Optional[Series]) -> Tuple[SwitchEvent, ...]:
    if status is None or len(status) == 0:
        return ()
    strategy = status['strategy']
    step = status['step']
    changes = np.flatnonzero(strategy[1:] != strategy[:-1]) + 1
    return tuple(SwitchEvent(float(status.t[i]), int(step[i]), str(strategy[i - 1]),
                             str(strategy[i])) for i in changes)


_PARAMETER_VALUE = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                    5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                    8: 'double_array_value', 9: 'string_array_value'}


def _parameter_changes(events) -> Tuple[ParameterChange, ...]:
    changes = []
    for t, msg in events:
        for param in list(msg.new_parameters) + list(msg.changed_parameters):
            attr = _PARAMETER_VALUE.get(param.value.type)
            value = getattr(param.value, attr) if attr else None
            if isinstance(value, np.ndarray):
                value = value.tolist()
            changes.append(ParameterChange(t, msg.node, param.name, value))
    return tuple(changes)


def bag_custom_data(reader) -> Dict[str, str]:
    """
    Return the ``custom_data`` of an open rosbags ``AnyReader`` over one rosbag2 directory.

    rosbags parses ``metadata.yaml`` when the reader opens and keeps ``custom_data`` in the
    metadata of the directory storage (``Reader.storage.metadata.custom``); it has no accessor
    of its own. This function is the one place that reaches for it
    (``test_load_run_reads_every_topic_and_the_custom_metadata`` fails if rosbags moves it).

    Raises
    ------
    BagReadError
        The reader does not expose the metadata where this function looks.

    """
    try:
        custom = reader.readers[0].storage.metadata.custom
    except (AttributeError, IndexError) as exc:
        raise BagReadError(f'rosbags does not expose the bag metadata as expected ({exc})') \
            from exc
    return {str(k): str(v) for k, v in (custom or {}).items()}


def _topic_attribute(topic: str) -> Optional[str]:
    for attr, suffix in TOPIC_SUFFIXES.items():
        if topic == suffix or topic.endswith('/' + suffix):
            return attr
    return None


def load_run(bag_path) -> Run:
    """
    Read one bag directory into a :class:`Run`.

    Parameters
    ----------
    bag_path : str or pathlib.Path
        rosbag2 bag directory (with metadata.yaml).

    Returns
    -------
    Run

    Raises
    ------
    BagReadError
        The path does not exist or the bag cannot be read or deserialized.

    """
    path = Path(bag_path)
    if not path.is_dir() or not (path / 'metadata.yaml').is_file():
        raise BagReadError(f'{path}: not a rosbag2 bag directory (no metadata.yaml)')
    counts: Dict[str, int] = {}
    series: Dict[str, Optional[Series]] = {attr: None for attr in TOPIC_SUFFIXES}
    clock = np.empty(0)
    events = []
    try:
        with AnyReader([path]) as reader:
            metadata = bag_custom_data(reader)
            wanted = [c for c in reader.connections
                      if _topic_attribute(c.topic) is not None or c.msgtype in (
                          'rosgraph_msgs/msg/Clock', 'rcl_interfaces/msg/ParameterEvent')]
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            try:
                topics = _scanned(path, {c.topic: c.msgtype for c in wanted})
            except McapScanError:
                topics = None
            if topics is None:
                # not one plain MCAP file: rosbags reads and deserializes message by message
                decoded: Dict[str, Tuple[str, List[Tuple[int, object]]]] = {}
                for conn, stamp, data in reader.messages(connections=wanted):
                    decoded.setdefault(conn.topic, (conn.msgtype, []))[1].append(
                        (stamp, reader.deserialize(data, conn.msgtype)))
                for topic, (msgtype, items) in decoded.items():
                    attr = _topic_attribute(topic)
                    if attr is not None:
                        series[attr] = _series([m for _, m in items])
                    elif msgtype == 'rosgraph_msgs/msg/Clock':
                        clock = _series([m for _, m in items])['clock']
                    else:
                        events.extend((stamp * 1e-9, msg) for stamp, msg in items)
            layouts = MessageSet(typestore=reader.typestore)     # the bag's own definitions
            for topic, messages in (topics or {}).items():
                attr = _topic_attribute(topic)
                if attr is not None:
                    series[attr] = _series_of(messages, layouts) if messages.offsets.size \
                        else None
                elif messages.msgtype == 'rosgraph_msgs/msg/Clock':
                    clock = _series_of(messages, layouts)['clock'] if messages.offsets.size \
                        else clock
                else:
                    events.extend((int(messages.log_times[i]) * 1e-9,
                                   reader.deserialize(messages.raw(i), messages.msgtype))
                                  for i in range(messages.offsets.size))
    except BagReadError:
        raise
    except Exception as exc:  # rosbags raises several unrelated types for broken bags
        raise BagReadError(f'{path}: cannot read bag ({type(exc).__name__}: {exc})') from exc
    return Run(path=path, metadata=metadata, clock=np.sort(np.asarray(clock, dtype=float)),
               switches=_switches(series['status']),
               parameter_changes=_parameter_changes(events), counts=counts, **series)
