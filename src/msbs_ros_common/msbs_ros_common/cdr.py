"""
CDR bytes of the loop's messages, packed and unpacked with :mod:`struct` (no rclpy import).

``rclpy`` publishes a serialized message when ``Publisher.publish`` is given ``bytes`` and
hands a subscription callback the CDR bytes with ``create_subscription(..., raw=True)``. The
loop nodes do both for their fixed-layout messages: the topics and types stay the same, so
``ros2 topic echo``, the recorder and any other reader see the same messages. Converting a
Python message to C and back costs more than DDS itself in one process
(``benchmarks/publish_cost.py``): a ``PlantTruthBatch`` of 20 samples took about 170 us as an
object and 2 us as bytes; a Measurement hop between two nodes of one process 70 us as objects
and 24 us as bytes.

The encoding is what Fast DDS writes for ROS 2 (XCDR1 = plain CDR, little endian,
encapsulation ``00 01 00 00``): every primitive aligned to its size, counted from the first
byte after the 4-byte encapsulation; a string as uint32 length (with the terminating NUL)
then the bytes and a NUL; a sequence as uint32 count then the elements; a fixed array without
a count. Padding is written as zeros (rclpy leaves it uninitialised: compare fields, not
bytes). The tests compare every layout with ``rclpy.serialization`` field for field.

A :class:`Layout` builds the ``struct`` format of one message from its fields in ``.msg``
order; a string field takes two values when packing, its length with the NUL
(:func:`string_values`) and its bytes.
"""

import struct
from typing import Dict, Sequence, Tuple

__all__ = ['CLOCK', 'COMMAND', 'ENCAPSULATION', 'Layout', 'MEASUREMENT', 'RecordBatchError',
           'SampleBatch', 'command_layout', 'measurement_layout', 'pack_record_batch',
           'read_clock', 'read_command', 'read_measurement', 'read_record_batch',
           'record_batch_names', 'status_layout', 'string_values', 'truth_layout']

#: Encapsulation header of little-endian plain CDR (what rclpy on Fast DDS publishes).
ENCAPSULATION = b'\x00\x01\x00\x00'
_SIZES = {'?': 1, 'B': 1, 'i': 4, 'I': 4, 'q': 8, 'Q': 8, 'd': 8}


def string_values(value: str) -> Tuple[int, bytes]:
    """Return the two pack values of a CDR string: length with the NUL, UTF-8 bytes."""
    raw = value.encode()
    return len(raw) + 1, raw


class Layout:
    """
    The ``struct`` format of a CDR stream, built field by field.

    Parameters
    ----------
    offset : int
        Offset of the first field from the CDR origin (0 for a message; a batch's sample
        starts where the previous one ended).
    encapsulated : bool
        Start with the 4-byte encapsulation header (a whole message: pack it with
        :data:`ENCAPSULATION` as the first value).

    """

    def __init__(self, offset: int = 0, *, encapsulated: bool = False, byte_order: str = '<'):
        self.offset = int(offset)
        self._parts = ['4s'] if encapsulated else []
        self._byte_order = byte_order

    def fields(self, codes: str) -> 'Layout':
        """Append primitives (``struct`` codes ``? B i I q Q d``), each aligned to its size."""
        for code in codes:
            size = _SIZES[code]
            pad = -self.offset % size
            if pad:
                self._parts.append(f'{pad}x')
            self._parts.append(code)
            self.offset += pad + size
        return self

    def string(self, value: str) -> 'Layout':
        """Append a string of ``value``'s length (two pack values: :func:`string_values`)."""
        self.fields('I')
        size = len(value.encode()) + 1
        self._parts.append(f'{size}s')
        self.offset += size
        return self

    def strings(self, values: Sequence[str]) -> 'Layout':
        """Append a ``string[]`` of these lengths: count, then each string (1 + 2 values each)."""
        self.fields('I')
        for value in values:
            self.string(value)
        return self

    def doubles(self, count: int) -> 'Layout':
        """Append a ``float64[]`` of ``count`` elements: count, then the doubles."""
        return self.fields('I' + 'd' * count)

    def header(self, frame_id: str = '') -> 'Layout':
        """Append a ``std_msgs/Header``: stamp (sec, nanosec), frame_id (2 values)."""
        return self.fields('iI').string(frame_id)

    def struct(self) -> struct.Struct:
        """Return the compiled format (no implicit alignment)."""
        return struct.Struct(self._byte_order + ''.join(self._parts))


def measurement_layout(frame_id: str = '', byte_order: str = '<') -> struct.Struct:
    """
    Return the layout of a whole ``msbs_interfaces/Measurement`` message.

    Values: encapsulation, sec, nanosec, frame_id (length, bytes), step, z_front, z_rear,
    current_front, current_rear, and the four validity flags.
    """
    return Layout(encapsulated=True, byte_order=byte_order).header(frame_id).fields(
        'Q' 'dddd' '????').struct()


def command_layout(frame_id: str = '', byte_order: str = '<') -> struct.Struct:
    """
    Return the layout of a whole ``msbs_interfaces/VoltageCommand`` message.

    Values: encapsulation, sec, nanosec, frame_id (length, bytes), step, voltage_front,
    voltage_rear.
    """
    return Layout(encapsulated=True, byte_order=byte_order).header(frame_id).fields(
        'Qdd').struct()


#: ``msbs_interfaces/Measurement`` with an empty frame_id (what the loop nodes publish).
MEASUREMENT = measurement_layout()
#: ``msbs_interfaces/VoltageCommand`` with an empty frame_id.
COMMAND = command_layout()
#: ``rosgraph_msgs/Clock``: encapsulation, sec, nanosec.
CLOCK = Layout(encapsulated=True).fields('iI').struct()
#: Offset of the Header's frame_id length in a message that starts with a Header.
FRAME_ID_LENGTH_AT = 12
_EMPTY_FRAME_ID = b'\x01\x00\x00\x00'         # length 1: the NUL of ''


#: PlantTruth's float64 fields after ``variant`` (z_cm ... dynamic_pressure), its flags, and
#: the counters that follow: commands_missed, commands_rejected, failsafe_active,
#: command_step, command_latency, late_ticks.
_TRUTH_TAIL = 'd' * 19 + '?' * 6 + 'II?QdI'


def truth_layout(offset: int, variant: str) -> struct.Struct:
    """
    Return the layout of one ``msbs_interfaces/PlantTruth`` starting at ``offset``.

    Values: sec, nanosec, frame_id (1, b''), step, variant (length, bytes), the 19 floats
    in ``.msg`` order, the 6 flags, commands_missed, commands_rejected, failsafe_active,
    command_step, command_latency, late_ticks.
    """
    return Layout(offset).header().fields('Q').string(variant).fields(_TRUTH_TAIL).struct()


def status_layout(offset: int, strategy: str, previous_strategy: str,
                  error_names: Sequence[str], errors: int,
                  error_units: Sequence[str]) -> struct.Struct:
    """
    Return the layout of one ``msbs_interfaces/ControllerStatus`` starting at ``offset``.

    Values: sec, nanosec, frame_id (1, b''), step, strategy and previous_strategy (length,
    bytes each), last_switch_stamp sec, nanosec, switch_count, error_names (count, then
    length and bytes of each), errors (count ``errors``, then the doubles), error_units (as
    error_names), current_demand_front, current_demand_rear, voltage_front,
    voltage_rear, voltage_saturated_front, voltage_saturated_rear, failsafe_active,
    measurement_valid, invalid_measurements, stale_measurements, the 6 of state_estimate,
    z_cm_estimate, pitch_estimate.
    """
    layout = Layout(offset).header().fields('Q').string(strategy).string(previous_strategy)
    layout.fields('iII').strings(error_names).doubles(errors).strings(error_units)
    return layout.fields('dddd' '????' 'II' + 'd' * 8).struct()


_READERS: Dict[tuple, struct.Struct] = {}


def _read(data, layout_of) -> tuple:
    """Unpack a Header-first message with the layout for its byte order and frame_id."""
    order = '<' if data[1] == 1 else '>'
    length = struct.unpack_from(order + 'I', data, FRAME_ID_LENGTH_AT)[0]
    key = (layout_of, order, length)
    layout = _READERS.get(key)
    if layout is None:
        layout = _READERS[key] = layout_of('x' * (length - 1), order)
    return layout.unpack_from(data)


def read_measurement(data) -> tuple:
    """
    Return the fields of a serialized Measurement, in :data:`MEASUREMENT`'s order.

    (encapsulation, sec, nanosec, frame_id length, frame_id bytes, step, z_front, z_rear,
    current_front, current_rear, z_front_valid, z_rear_valid, current_front_valid,
    current_rear_valid); any frame_id and either byte order.
    """
    if data[1] == 1 and data[FRAME_ID_LENGTH_AT:FRAME_ID_LENGTH_AT + 4] == _EMPTY_FRAME_ID:
        return MEASUREMENT.unpack_from(data)        # the loop's own: little endian, no frame
    return _read(data, measurement_layout)


def read_command(data) -> tuple:
    """Return the fields of a serialized VoltageCommand, in :data:`COMMAND`'s order."""
    if data[1] == 1 and data[FRAME_ID_LENGTH_AT:FRAME_ID_LENGTH_AT + 4] == _EMPTY_FRAME_ID:
        return COMMAND.unpack_from(data)
    return _read(data, command_layout)


def read_clock(data) -> Tuple[int, int]:
    """Return (sec, nanosec) of a serialized ``rosgraph_msgs/Clock``."""
    return struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)


class SampleBatch:
    """
    The CDR of a ``samples`` sequence message (PlantTruthBatch, ControllerStatusBatch).

    Samples are packed one at a time (:meth:`add`) with the layout for the offset where each
    one starts (a layout function ``layout(offset, *strings)`` as :func:`truth_layout`,
    cached by offset modulo 8 and the strings); :meth:`payload` returns the whole message.
    With ``single`` the samples are whole messages (a batch of one: the per-step topic).
    """

    def __init__(self, layout, *, single: bool = False):
        self._layout = layout
        self._cache: Dict[tuple, struct.Struct] = {}
        self.single = single
        self.clear()

    def clear(self):
        """Forget the samples packed so far."""
        self._parts = []
        self._offset = 0 if self.single else 4      # after the sequence count
        self.count = 0

    def _layout_at(self, offset: int, strings: tuple) -> struct.Struct:
        """Return the layout of a sample of ``strings`` starting at ``offset`` (cached)."""
        key = (offset % 8,) + strings
        layout = self._cache.get(key)
        if layout is None:
            layout = self._cache[key] = self._layout(offset, *strings)
        return layout

    def add(self, strings: tuple, *values):
        """Pack one sample with the layout of ``strings`` (the layout function's arguments)."""
        part = self._layout_at(self._offset, strings).pack(*values)
        self._parts.append(part)
        self._offset += len(part)
        self.count += 1

    def message(self, strings: tuple, *values) -> bytes:
        """
        Return one sample as a whole per-step message, without packing it into the batch.

        The bytes are those of a ``single`` batch of that sample alone (the layout at offset
        0 after the encapsulation), from the same cache of layouts.
        """
        return ENCAPSULATION + self._layout_at(0, strings).pack(*values)

    def payload(self) -> bytes:
        """Return the message: encapsulation, count (not ``single``), the samples."""
        if self.single:
            return ENCAPSULATION + b''.join(self._parts)
        return ENCAPSULATION + struct.pack('<I', self.count) + b''.join(self._parts)


class RecordBatchError(ValueError):
    """Raised for a ``msbs_interfaces/RecordBatch`` buffer that is not one."""


def _pad(offset: int, size: int) -> bytes:
    return b'\0' * (-offset % size)


def record_batch_names(topic_names: Sequence[str]) -> bytes:
    """
    Return the leading ``string[] topic_names`` of a ``RecordBatch`` (after the encapsulation).

    A node's topics do not change: :func:`pack_record_batch` takes this block made once.
    """
    parts = [struct.pack('<I', len(topic_names))]
    offset = 4
    for name in topic_names:
        raw = name.encode()
        part = _pad(offset, 4) + struct.pack('<I', len(raw) + 1) + raw + b'\0'
        parts.append(part)
        offset += len(part)
    return b''.join(parts)


def pack_record_batch(names: bytes, topic_index: bytes, ends: Sequence[int],
                      data: bytes) -> bytes:
    """
    Return a whole serialized ``msbs_interfaces/RecordBatch``.

    Parameters
    ----------
    names : bytes
        :func:`record_batch_names` of the node's topics.
    topic_index : bytes
        One byte per message: the index of its topic in the names.
    ends : sequence of int
        Per message, the offset one past its last byte in ``data``.
    data : bytes
        The messages' serialized bytes, one after the other.

    """
    count = len(topic_index)
    offset = len(names)
    head = _pad(offset, 4) + struct.pack('<I', count) + bytes(topic_index)
    offset += len(head)
    middle = _pad(offset, 4) + struct.pack(f'<I{count}I', count, *ends) \
        + struct.pack('<I', len(data))
    return b''.join((ENCAPSULATION, names, head, middle, data))


def read_record_batch(data) -> Tuple[Tuple[str, ...], list]:
    """
    Return the topic names of a serialized ``RecordBatch`` and its messages.

    Returns
    -------
    names : tuple of str
        ``topic_names``.
    messages : list of (int, memoryview)
        Per message in order, the index of its topic in ``names`` and its bytes.

    Raises
    ------
    RecordBatchError
        A buffer too short, of an unknown encapsulation, or whose offsets do not fit.

    """
    buf = memoryview(data)
    if len(buf) < 8 or buf[1] not in (0, 1):
        raise RecordBatchError(f'not a RecordBatch ({len(buf)} bytes)')
    order = '<' if buf[1] == 1 else '>'
    body = buf[4:]
    try:
        (count,) = struct.unpack_from(order + 'I', body, 0)
        pos, names = 4, []
        for _ in range(count):
            pos += -pos % 4
            (size,) = struct.unpack_from(order + 'I', body, pos)
            names.append(bytes(body[pos + 4:pos + 3 + size]).decode())
            pos += 4 + size
        pos += -pos % 4
        (count,) = struct.unpack_from(order + 'I', body, pos)
        index = bytes(body[pos + 4:pos + 4 + count])
        pos += 4 + count
        pos += -pos % 4
        (ends_count,) = struct.unpack_from(order + 'I', body, pos)
        ends = struct.unpack_from(f'{order}{ends_count}I', body, pos + 4)
        pos += 4 + 4 * ends_count
        (size,) = struct.unpack_from(order + 'I', body, pos)
    except struct.error as error:
        raise RecordBatchError(f'RecordBatch of {len(buf)} bytes too short') from error
    payload = body[pos + 4:pos + 4 + size]
    if ends_count != count or len(payload) != size or (ends and ends[-1] > size) \
            or any(i >= len(names) for i in index):
        raise RecordBatchError('RecordBatch offsets or topic indices do not fit its data')
    messages, start = [], 0
    for topic, end in zip(index, ends):
        if end < start:
            raise RecordBatchError('RecordBatch ends are not increasing')
        messages.append((topic, payload[start:end]))
        start = end
    return tuple(names), messages
