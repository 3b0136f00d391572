"""
The columnar decoder (``MessageLayout.columns``) gives every field of every message in order.

The messages are rosbags' serialization (both byte orders) of random records; the expected
columns are built here from the records by the rules of ``msbs_ros_common.wire.columns``:
numeric scalars as float64, bools as bool, a ``builtin_interfaces/Time`` as
``sec + nanosec * 1e-9`` seconds, strings as objects, fixed arrays and sequences of numbers of
one length as (n, k) arrays of their type (lists otherwise), sequences of strings as lists, the
top-level header as the stamps.
"""

from pathlib import Path
import sys

from msbs_ros_common.wire import installed, UnsupportedLayout, WireFormatError
from msbs_ros_common.wire.columns import decode_columns
import numpy as np
import pytest
from rosbags.interfaces import Nodetype

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wire_values import (  # noqa: E402
    DTYPES, random_record, rng_for, samples, to_rosbags, TOPIC, TYPES, value_at)

MESSAGES = installed()
#: The types of KINDS the decoder takes (no nested message but the header and Time).
KIND_TYPES = ['msbs_interfaces/msg/Kinds', 'msbs_interfaces/msg/Inner']
_TIME = 'builtin_interfaces/msg/Time'
_HEADER = 'std_msgs/msg/Header'


def _seconds(time):
    return time.sec + time.nanosec * 1e-9


def expected_columns(messages, typename, records):
    """Return (stamps, {field: column}) of ``records`` by the rules of the module docstring."""
    fields = messages.typestore.fielddefs[typename][1]
    out = {}
    stamps = np.full(len(records), np.nan)
    for index, (name, (node, detail)) in enumerate(fields):
        values = [getattr(record, name) for record in records]
        if node == Nodetype.NAME and detail == _HEADER and index == 0:
            stamps = np.array([_seconds(v.stamp) for v in values])
        elif node == Nodetype.NAME:
            assert detail == _TIME, detail
            out[name] = np.array([_seconds(v) for v in values])
        elif node == Nodetype.BASE:
            kind = detail[0]
            out[name] = np.array(values, dtype=object if kind == 'string'
                                 else bool if kind == 'bool' else float)
        else:
            primitive = detail[0][1][0]
            lists = [list(v) for v in values]
            if primitive != 'string' and len({len(v) for v in lists}) == 1:
                out[name] = np.array(lists, dtype=DTYPES[primitive]).reshape(
                    len(lists), len(lists[0]))
            else:
                column = np.empty(len(lists), dtype=object)
                column[:] = lists
                out[name] = column
    return stamps, out


def assert_same_columns(columns, stamps, expected):
    """Assert that decoded ``columns`` are ``expected`` (dtype, shape and values)."""
    np.testing.assert_array_equal(columns.stamps, stamps)
    assert sorted(columns) == sorted(expected)
    for name, want in expected.items():
        got = columns[name]
        assert got.dtype == want.dtype and got.shape == want.shape, name
        if want.dtype == object:
            assert [list(v) if isinstance(v, (list, np.ndarray)) else v for v in got] == \
                list(want), name
        else:
            np.testing.assert_array_equal(got, want, err_msg=name)


def _buffer(raws, gap=3):
    """Return one buffer holding ``raws`` with ``gap`` bytes between them, offsets, lengths."""
    offsets, parts, at = [], [], 0
    for raw in raws:
        parts.append(b'\xee' * gap)
        at += gap
        offsets.append(at)
        parts.append(raw)
        at += len(raw)
    return b''.join(parts), np.array(offsets), np.array([len(r) for r in raws])


def _decodes_as_the_records(messages, typename, records, little_endian):
    store = messages.typestore
    raws = [bytes(store.serialize_cdr(to_rosbags(store, typename, r), typename,
                                      little_endian=little_endian)) for r in records]
    buffer, offsets, lengths = _buffer(raws)
    columns = messages.layout(typename).columns(buffer, offsets, lengths)
    assert_same_columns(columns, *expected_columns(messages, typename, records))
    return raws


@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('typename', TYPES)
def test_columns_of_every_message_are_its_fields_in_message_order(typename, little_endian):
    records = samples(MESSAGES, typename, 300)
    raws = _decodes_as_the_records(MESSAGES, typename, records, little_endian)
    variable = [leaf for leaf in MESSAGES.layout(typename).leaves if leaf.variable]
    if variable:                                          # several layouts were exercised
        shapes = {tuple(len(value_at(record, leaf.path)) for leaf in variable)
                  for record in records}
        assert len({len(r) for r in raws}) > 1 and len(shapes) > 3


@pytest.mark.parametrize('typename', KIND_TYPES)
def test_columns_of_every_field_kind_are_the_fields(kinds, typename):
    for little_endian in (True, False):
        _decodes_as_the_records(kinds, typename, samples(kinds, typename, 200), little_endian)


@pytest.mark.parametrize('typename', TYPES)
def test_sequences_of_one_length_are_a_two_dimensional_column(typename):
    rng = rng_for('one length ' + typename)
    first = random_record(MESSAGES, typename, rng)
    records = [first]
    for _ in range(30):
        record = random_record(MESSAGES, typename, rng)
        same = {name: getattr(first, name) for name in record._fields
                if isinstance(getattr(record, name), (tuple, bytes))}
        records.append(record._replace(**same))
    _decodes_as_the_records(MESSAGES, typename, records, True)


def test_a_message_with_another_nested_message_is_an_unsupported_layout(kinds):
    typename = 'msbs_interfaces/msg/Nested'
    raw = kinds.layout(typename).pack(samples(kinds, typename, 1)[0])
    with pytest.raises(UnsupportedLayout):
        decode_columns([raw], typename, kinds.typestore.fielddefs)
    event = MESSAGES.typestore.types['rcl_interfaces/msg/ParameterEvent']
    stamp = MESSAGES.typestore.types[_TIME](sec=1, nanosec=2)
    raw = bytes(MESSAGES.typestore.serialize_cdr(
        event(stamp=stamp, node='/n', new_parameters=[], changed_parameters=[],
              deleted_parameters=[]), 'rcl_interfaces/msg/ParameterEvent'))
    with pytest.raises(UnsupportedLayout):
        decode_columns([raw], 'rcl_interfaces/msg/ParameterEvent', MESSAGES.typestore.fielddefs)


def test_no_messages_give_no_columns():
    columns = MESSAGES.layout('msbs_interfaces/msg/VoltageCommand').columns(
        b'', np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64))
    assert columns.stamps.size == 0 and not columns


# ---------------------------------------------------------------------------- bad input

def _assert_column_error(caught, typename, topic=TOPIC):
    error = caught.value
    assert error.msgtype == typename and error.topic == topic
    assert typename in str(error) and topic in str(error)
    assert f'at byte {error.offset}' in str(error)


@pytest.mark.parametrize('typename', TYPES)
def test_columns_of_a_truncated_message_are_a_wire_format_error_at_every_length(typename):
    layout = MESSAGES.layout(typename)
    records = samples(MESSAGES, typename, 4)
    good = [layout.pack(record) for record in records[1:]]
    data = layout.pack(records[0])
    for length in range(len(data)):
        buffer, offsets, lengths = _buffer(good + [data[:length]] + good)
        with pytest.raises(WireFormatError) as caught:
            layout.columns(buffer, offsets, lengths, topic=TOPIC)
        _assert_column_error(caught, typename)
        assert 0 <= caught.value.offset <= length


@pytest.mark.parametrize('typename', TYPES)
def test_columns_of_a_message_with_bytes_after_its_layout_are_a_wire_format_error(typename):
    layout = MESSAGES.layout(typename)
    records = samples(MESSAGES, typename)
    for record in records:
        data = layout.pack(record)
        for extra in (b'\x00', b'\x00' * 4, b'\xff' * 8, bytes(range(17))):
            buffer, offsets, lengths = _buffer([layout.pack(records[0]), data + extra])
            with pytest.raises(WireFormatError) as caught:
                layout.columns(buffer, offsets, lengths, topic=TOPIC)
            _assert_column_error(caught, typename)
            assert caught.value.offset == len(data)


def test_columns_of_bytes_that_are_not_cdr_or_outside_the_buffer_are_a_wire_format_error():
    layout = MESSAGES.layout('msbs_interfaces/msg/Measurement')
    data = layout.pack(samples(MESSAGES, layout.typename, 1)[0])
    for buffer, offsets, lengths in (_buffer([data[:1] + b'\x07' + data[2:]]),
                                     _buffer([data[:3]]),
                                     (data, np.array([8]), np.array([len(data)]))):
        with pytest.raises(WireFormatError) as caught:
            layout.columns(buffer, offsets, lengths, topic=TOPIC)
        _assert_column_error(caught, layout.typename)


def test_columns_of_a_string_without_its_terminating_nul_are_a_wire_format_error():
    layout = MESSAGES.layout('msbs_interfaces/msg/Measurement')
    records = samples(MESSAGES, layout.typename, 5)
    raws = [layout.pack(r._replace(header=r.header._replace(frame_id='abc'))) for r in records]
    broken = bytearray(raws[3])
    assert broken[16:20] == b'abc\x00'        # after the encapsulation, the stamp and the length
    broken[19] = ord('d')
    buffer, offsets, lengths = _buffer(raws[:3] + [bytes(broken)] + raws[4:])
    with pytest.raises(WireFormatError) as caught:
        layout.columns(buffer, offsets, lengths, topic=TOPIC)
    _assert_column_error(caught, layout.typename)
    assert caught.value.offset == 19 and f'at byte {offsets[3]} of the buffer' in str(
        caught.value)
