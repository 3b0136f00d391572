"""
The wire layer's records, packers and unpackers against rclpy and rosbags, for every message.

The expectations come from two independent serializers: rclpy's (the rosidl generated code
and Fast CDR, compared field by field: it leaves the CDR padding uninitialised) and rosbags'
(compared byte for byte: it writes zero padding, as the wire layer does). The messages are
random values of each field's type, generated from the type's field definitions
(``wire_values``), so that a field added to a definition is tested without a change here.
"""

import math
from pathlib import Path
import sys
import typing

from msbs_ros_common.wire import (installed, LayoutMismatch, UnsupportedLayout,
                                  WireFormatError)
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import Nodetype

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wire_values import (  # noqa: E402
    plain, random_primitive, random_record, rclpy_class, rng_for, samples, to_rclpy,
    to_rosbags, TOPIC, TYPES, value_at)

#: The types of :data:`wire_values.KINDS` that lay out.
KIND_TYPES = [f'msbs_interfaces/msg/{name}' for name in ('Kinds', 'Inner', 'Nested')]

MESSAGES = installed()
STORE = MESSAGES.typestore


def _rosbags_bytes(store, typename, record, little_endian=True):
    return bytes(store.serialize_cdr(to_rosbags(store, typename, record), typename,
                                     little_endian=little_endian))


def _top_fields(messages, typename):
    return messages.typestore.fielddefs[typename][1]


@pytest.mark.parametrize('typename', TYPES)
def test_the_random_messages_hold_every_length_case_of_every_variable_field(typename):
    layout = MESSAGES.layout(typename)
    records = samples(MESSAGES, typename)
    for leaf in layout.leaves:
        values = [value_at(record, leaf.path) for record in records]
        if leaf.kind == 'string':
            assert '' in values and any(v and not v.isascii() for v in values), leaf.name
            assert {len(v.encode()) % 4 for v in values} == {0, 1, 2, 3}, leaf.name
        elif leaf.kind in ('sequence', 'bytes', 'strings'):
            assert {len(v) for v in values} >= {0, 1, 2}, leaf.name
        if leaf.kind == 'strings':
            strings = [s for v in values for s in v]
            assert '' in strings and any(not s.isascii() for s in strings), leaf.name


@pytest.mark.parametrize('typename', TYPES)
def test_rclpy_and_the_wire_layer_read_each_others_messages_field_for_field(typename):
    layout = MESSAGES.layout(typename)
    cls = rclpy_class(typename)
    for record in samples(MESSAGES, typename):
        message = to_rclpy(record)
        assert plain(message) == plain(record)          # rclpy holds the values unchanged
        # rclpy.serialization gives rmw's size estimate as the length (over DDS the payload
        # is the serialized length): the message is the first bytes, as many as rosbags writes
        exact = len(_rosbags_bytes(STORE, typename, record))
        data = serialize_message(message)
        assert len(data) >= exact
        unpacked = layout.unpack(data[:exact])
        assert unpacked == record and type(unpacked) is layout.record
        assert plain(deserialize_message(layout.pack(record), cls)) == plain(record)


@pytest.mark.parametrize('typename', TYPES)
def test_the_wire_layer_packs_and_reads_what_rosbags_serializes_byte_for_byte(typename):
    layout = MESSAGES.layout(typename)
    for record in samples(MESSAGES, typename):
        little = _rosbags_bytes(STORE, typename, record)
        big = _rosbags_bytes(STORE, typename, record, little_endian=False)
        assert layout.pack(record) == little
        assert layout.unpack(little) == record
        assert layout.unpack(big) == record
        assert plain(STORE.deserialize_cdr(layout.pack(record), typename)) == plain(record)


@pytest.mark.parametrize('typename', KIND_TYPES)
def test_every_primitive_array_and_sequence_kind_packs_as_rosbags_serializes(kinds, typename):
    layout = kinds.layout(typename)
    for record in samples(kinds, typename, 200):
        little = _rosbags_bytes(kinds.typestore, typename, record)
        assert layout.pack(record) == little
        assert layout.unpack(little) == record
        assert layout.unpack(_rosbags_bytes(kinds.typestore, typename, record, False)) == record
        assert plain(kinds.typestore.deserialize_cdr(little, typename)) == plain(record)


def test_a_record_has_the_fields_of_its_definition_and_nested_records_of_their_types():
    layout = MESSAGES.layout('msbs_interfaces/msg/ControllerStatus')
    assert layout.fields == tuple(name for name, _ in _top_fields(
        MESSAGES, 'msbs_interfaces/msg/ControllerStatus'))
    header = MESSAGES.record('std_msgs/msg/Header')
    time = MESSAGES.record('builtin_interfaces/msg/Time')
    assert header._fields == ('stamp', 'frame_id') and time._fields == ('sec', 'nanosec')
    assert layout.record_of('std_msgs/msg/Header') is header
    # one record class per type across the layouts of a message set
    assert MESSAGES.layout('msbs_interfaces/msg/Measurement').record_of(
        'builtin_interfaces/msg/Time') is time
    unpacked = layout.unpack(layout.pack(samples(MESSAGES, layout.typename, 1)[0]))
    assert type(unpacked.header) is header and type(unpacked.header.stamp) is time
    assert type(unpacked.last_switch_stamp) is time
    assert layout.record.msgtype == layout.typename


def test_an_array_of_messages_is_an_unsupported_layout(kinds):
    with pytest.raises(UnsupportedLayout, match='items'):
        kinds.layout('msbs_interfaces/msg/Holder')
    with pytest.raises(UnsupportedLayout, match='not a known type'):
        MESSAGES.layout('msbs_interfaces/msg/NoSuchMessage')


# ---------------------------------------------------------------------------- packers

def _source(name, fields, annotations=None):
    """Return a NamedTuple class with ``fields``, annotated from ``annotations`` (or Any)."""
    annotations = annotations or {}
    return typing.NamedTuple(name, [(f, annotations.get(f, typing.Any)) for f in fields])


@pytest.mark.parametrize('typename', TYPES)
def test_a_packer_takes_each_field_by_name_from_the_first_source_that_has_it(typename):
    layout = MESSAGES.layout(typename)
    fields = layout.fields
    half = len(fields) // 2 + 1
    first = _source('First', fields[:half] + ('not_a_field',))
    second = _source('Second', fields[half - 1:])         # the field at half - 1 in both
    pack = layout.packer(first, second)
    rng = rng_for('other ' + typename)
    differ = 0
    for record in samples(MESSAGES, typename, 10):
        other = random_record(MESSAGES, typename, rng)
        a = first(*record[:half], 'ignored')
        b = second(other[half - 1], *record[half:])        # its shared field is not packed
        assert pack(a, b) == layout.pack(record)
        differ += other[half - 1] != record[half - 1]
    assert differ                                           # the two sources' values differed


@pytest.mark.parametrize('typename', TYPES)
def test_a_packer_without_a_source_for_a_field_is_refused_naming_the_field(typename):
    layout = MESSAGES.layout(typename)
    for missing in layout.fields:
        source = _source('Partial', [f for f in layout.fields if f != missing] + ['other'])
        with pytest.raises(LayoutMismatch, match=f"'{missing}'"):
            layout.packer(source)
    with pytest.raises(LayoutMismatch, match='not a record'):
        layout.packer(int)


#: A type of each kind of scalar field, and a type that contradicts it.
_RIGHT = {'float': float, 'int': int, 'bool': bool, 'string': str}
_WRONG = {'float': (str, bool, tuple), 'int': (float, bool, str), 'bool': (int, float, str),
          'string': (bytes, float)}


def _kind(primitive):
    return ('string' if primitive == 'string' else 'bool' if primitive == 'bool'
            else 'float' if primitive.startswith('float') else 'int')


@pytest.mark.parametrize('typename', TYPES)
def test_a_source_annotated_against_a_field_type_is_refused_naming_the_field(typename):
    layout = MESSAGES.layout(typename)
    scalars = {name: _kind(detail[0]) for name, (node, detail) in _top_fields(MESSAGES, typename)
               if node == Nodetype.BASE}
    right = {name: _RIGHT[kind] for name, kind in scalars.items()}
    record = samples(MESSAGES, typename, 1)[0]
    annotated = _source('Annotated', layout.fields, right)
    assert layout.packer(annotated)(annotated(*record)) == layout.pack(record)
    for name, kind in scalars.items():
        for wrong in _WRONG[kind]:
            source = _source('Wrong', layout.fields, {**right, name: wrong})
            with pytest.raises(LayoutMismatch, match=f"'{name}'.*{wrong.__name__}"):
                layout.packer(source)
    if 'float' in scalars.values():                        # an int is a real number
        ints = {name: int for name, kind in scalars.items() if kind == 'float'}
        layout.packer(_source('Ints', layout.fields, {**right, **ints}))


def test_a_source_with_postponed_annotations_is_checked_too():
    namespace = {}
    exec(compile('from __future__ import annotations\n'
                 'from typing import NamedTuple\n'
                 'class Late(NamedTuple):\n'
                 '    sec: str\n'
                 '    nanosec: int\n', '<postponed>', 'exec'), namespace)
    layout = MESSAGES.layout('builtin_interfaces/msg/Time')
    with pytest.raises(LayoutMismatch, match="'sec'.*str"):
        layout.packer(namespace['Late'])


def _float_fields(messages, typename):
    """Return the top-level float fields: name -> 'scalar' or 'elements'."""
    out = {}
    for name, (node, detail) in _top_fields(messages, typename):
        if node == Nodetype.BASE and detail[0] in ('float32', 'float64'):
            out[name] = 'scalar'
        elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE) and detail[0][0] == Nodetype.BASE \
                and detail[0][1][0] in ('float32', 'float64'):
            out[name] = 'elements'
    return out


_NON_FINITE = (math.nan, math.inf, -math.inf)


@pytest.mark.parametrize('typename', [t for t in TYPES if _float_fields(MESSAGES, t)])
def test_a_finite_packer_publishes_nan_and_inf_as_zero_and_nothing_else_changed(typename):
    layout = MESSAGES.layout(typename)
    floats = _float_fields(MESSAGES, typename)
    strict, finite = layout.packer(layout.record), layout.packer(layout.record, finite=True)
    for i, record in enumerate(samples(MESSAGES, typename, 12)):
        assert finite(record) == strict(record)            # finite values: the same bytes
        bad, zeroed = {}, {}
        for j, (name, kind) in enumerate(floats.items()):
            value = _NON_FINITE[(i + j) % 3]
            if kind == 'scalar':
                bad[name], zeroed[name] = value, 0.0
            else:
                items = getattr(record, name)
                bad[name] = tuple(value if k % 2 == 0 else v for k, v in enumerate(items))
                zeroed[name] = tuple(0.0 if k % 2 == 0 else v for k, v in enumerate(items))
        assert layout.unpack(finite(record._replace(**bad))) == record._replace(**zeroed)
        kept = layout.unpack(strict(record._replace(**bad)))     # NaN and inf pass unchanged
        for name in layout.fields:
            if name in bad:
                assert np.array_equal(np.asarray(getattr(kept, name), dtype=float),
                                      np.asarray(bad[name], dtype=float), equal_nan=True), name
            else:
                assert getattr(kept, name) == getattr(record, name), name


def _array_fields(messages, typename):
    return {name: (detail[1], detail[0][1][0]) for name, (node, detail)
            in _top_fields(messages, typename) if node == Nodetype.ARRAY}


def _assert_fixed_arrays_refuse_other_lengths(messages, typename):
    layout = messages.layout(typename)
    record = samples(messages, typename, 1)[0]
    rng = rng_for('arrays')
    arrays = _array_fields(messages, typename)
    assert arrays
    for name, (count, primitive) in arrays.items():
        for length in (0, count - 1, count + 1):
            value = tuple(random_primitive(primitive, rng) for _ in range(length))
            with pytest.raises(LayoutMismatch, match=f"'{name}' holds {count}"):
                layout.pack(record._replace(**{name: value}))
    assert layout.unpack(layout.pack(record)) == record   # refusals leave the packer working


@pytest.mark.parametrize('typename', [t for t in TYPES if _array_fields(MESSAGES, t)])
def test_a_fixed_array_of_another_length_is_refused_naming_the_field(typename):
    _assert_fixed_arrays_refuse_other_lengths(MESSAGES, typename)


def test_a_fixed_array_of_any_kind_of_another_length_is_refused_naming_the_field(kinds):
    _assert_fixed_arrays_refuse_other_lengths(kinds, 'msbs_interfaces/msg/Kinds')


# ---------------------------------------------------------------------------- stamps

def _starts_with_a_time(typename):
    node, detail = _top_fields(MESSAGES, typename)[0][1]
    return node == Nodetype.NAME and detail in ('std_msgs/msg/Header',
                                                'builtin_interfaces/msg/Time')


@pytest.mark.parametrize('typename', [t for t in TYPES if _starts_with_a_time(t)])
def test_the_stamp_reader_gives_the_leading_time_in_nanoseconds(typename):
    stamp_ns = MESSAGES.layout(typename).stamp_reader()
    for record in samples(MESSAGES, typename, 20):
        time = record[0].stamp if hasattr(record[0], 'stamp') else record[0]
        for little in (True, False):
            data = _rosbags_bytes(STORE, typename, record, little)
            assert stamp_ns(data) == time.sec * 1_000_000_000 + time.nanosec
    with pytest.raises(WireFormatError, match=typename):
        stamp_ns(b'\x00\x01\x00\x00\x01')


def test_a_type_that_does_not_start_with_a_time_has_no_stamp_reader():
    for typename in ('msbs_interfaces/msg/RecordBatch', 'msbs_interfaces/msg/MatchedWriters',
                     'std_msgs/msg/String'):
        with pytest.raises(UnsupportedLayout):
            MESSAGES.layout(typename).stamp_reader()


# ---------------------------------------------------------------------------- bad input

def _assert_wire_error(error, typename, data, topic=''):
    """Assert that ``error`` names the type, a byte offset within ``data`` and the topic."""
    assert error.msgtype == typename and error.topic == topic
    assert 0 <= error.offset <= len(data)
    assert typename in str(error) and f'at byte {error.offset}' in str(error)
    if topic:
        assert topic in str(error)


@pytest.mark.parametrize('typename', TYPES)
def test_a_truncated_message_is_a_wire_format_error_at_every_length(typename):
    layout = MESSAGES.layout(typename)
    for record in samples(MESSAGES, typename, 3):
        data = layout.pack(record)
        for length in range(len(data)):
            with pytest.raises(WireFormatError) as caught:
                layout.unpack(data[:length], topic=TOPIC)
            _assert_wire_error(caught.value, typename, data[:length], TOPIC)
            with pytest.raises(WireFormatError) as caught:
                layout.unpack(data[:length])
            _assert_wire_error(caught.value, typename, data[:length])


@pytest.mark.parametrize('typename', TYPES)
def test_a_message_with_bytes_after_its_layout_is_a_wire_format_error(typename):
    layout = MESSAGES.layout(typename)
    for record in samples(MESSAGES, typename):
        data = layout.pack(record)
        for extra in (b'\x00', b'\x00' * 3, b'\x00' * 4, b'\xff' * 8, bytes(range(17))):
            with pytest.raises(WireFormatError) as caught:
                layout.unpack(data + extra, topic=TOPIC)
            _assert_wire_error(caught.value, typename, data + extra, TOPIC)
            assert caught.value.offset == len(data)


def test_bytes_that_are_not_cdr_are_a_wire_format_error():
    layout = MESSAGES.layout('msbs_interfaces/msg/Measurement')
    data = layout.pack(samples(MESSAGES, layout.typename, 1)[0])
    for bad in (b'', b'\x00', data[:1] + b'\x07' + data[2:]):
        with pytest.raises(WireFormatError) as caught:
            layout.unpack(bad, topic=TOPIC)
        _assert_wire_error(caught.value, layout.typename, bad, TOPIC)


def _with_frame_id(frame_id):
    """Return a Measurement packed with ``frame_id`` (its string starts at byte 16)."""
    layout = MESSAGES.layout('msbs_interfaces/msg/Measurement')
    record = samples(MESSAGES, layout.typename, 1)[0]
    record = record._replace(header=record.header._replace(frame_id=frame_id))
    return layout, bytearray(layout.pack(record))


def test_a_string_without_its_terminating_nul_is_a_wire_format_error():
    # 4 bytes of encapsulation, the stamp (8), the length prefix of frame_id (4): its first
    # byte is byte 16, its NUL byte 16 + len(frame_id)
    layout, data = _with_frame_id('abc')
    assert data[16:20] == b'abc\x00'
    data[19] = ord('d')
    with pytest.raises(WireFormatError) as caught:
        layout.unpack(bytes(data), topic=TOPIC)
    _assert_wire_error(caught.value, layout.typename, data, TOPIC)
    assert caught.value.offset == 19 and 'header.frame_id' in str(caught.value)
    layout, data = _with_frame_id('')
    data[12:16] = (0).to_bytes(4, 'little')            # a length without the NUL
    with pytest.raises(WireFormatError) as caught:
        layout.unpack(bytes(data))
    assert caught.value.offset == 16


def test_a_string_of_a_sequence_without_its_nul_is_a_wire_format_error():
    layout = MESSAGES.layout('msbs_interfaces/msg/MatchedWriters')
    data = bytearray(layout.pack(layout.record(gids=('ab', 'cd'))))
    # count at byte 4, 'ab' (length at 8, bytes 12-14), 'cd' (length at 16, bytes 20-22)
    assert data[20:23] == b'cd\x00'
    data[22] = ord('e')
    with pytest.raises(WireFormatError) as caught:
        layout.unpack(bytes(data), topic=TOPIC)
    assert caught.value.offset == 22 and 'gids' in str(caught.value)
