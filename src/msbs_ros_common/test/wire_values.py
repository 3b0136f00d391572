"""
Random messages of any type the wire layer lays out, and the same messages as other libraries'.

Test helper of the wire tests. Every function walks a type's field definitions (rosbags
``Typestore.fielddefs``), so it holds for any message: no field of a message is named here.

* :func:`random_record` (:func:`samples`: seeded from the type name): a record of the type
  (``MessageLayout.record``, nested messages as records of their own type) with random values
  of each field's type: strings of 0 to 9 characters, some of them not ASCII; sequences of 0
  to 5 elements, ``uint8[]`` of 0 to 40 bytes;
* :func:`to_rclpy` / :func:`to_rosbags`: the same message as an object of the rclpy generated
  class or of the rosbags class;
* :func:`plain`: a record, an rclpy message or a rosbags message as nested dicts and lists of
  Python values (bools marked), for comparing field by field across the three;
* :data:`KINDS`: definitions with every kind of field (:func:`kinds_set`);
* :func:`edited_definitions`: a copy of a directory of ``.msg`` files with a field line
  inserted or removed in one of them.
"""

import array
import dataclasses
import importlib
from pathlib import Path
import shutil

import zlib

from msbs_ros_common.wire import installed, MessageSet
import numpy as np
from rosbags.interfaces import Nodetype

#: Every message of the project and the clock, the one standard message the loop publishes.
TYPES = installed().project_types() + ['rosgraph_msgs/msg/Clock']
#: Random messages per type of a test.
SAMPLES = 60
#: The topic the tests name in their reads.
TOPIC = '/rig/msbs/some/topic'
#: Every kind of field the wire layer lays out, in definitions of no project message.
#: (``byte`` is left out: rosbags reads it as int8, rclpy and the IDL as an octet.)
KINDS = {
    'Kinds': '\n'.join([
        'bool flag', 'char char_value', 'int8 i8', 'uint8 u8', 'int16 i16', 'uint16 u16',
        'int32 i32', 'uint32 u32', 'int64 i64', 'uint64 u64', 'float32 f32', 'float64 f64',
        'string text', 'builtin_interfaces/Time when', 'float32[3] f32_array',
        'int16[2] i16_array', 'uint8[5] u8_array', 'bool[2] flag_array', 'string[2] text_array',
        'float64[] f64_sequence', 'int8[] i8_sequence', 'uint16[] u16_sequence',
        'bool[] flag_sequence', 'uint8[] data', 'string[] words', 'float32[<=3] bounded',
        'uint8 SOME_CONSTANT=3']),
    'Inner': 'uint8 tag\nfloat64[] samples\nstring label',
    'Nested': 'std_msgs/Header header\nInner inner\nKinds kinds\nuint8 tail',
    'Holder': 'Inner[] items',
}

#: ROS 2 primitive -> numpy dtype (the element type of a rosbags array field).
DTYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'octet': np.uint8, 'int8': np.int8,
    'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32,
    'uint32': np.uint32, 'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32,
    'float64': np.float64,
}
#: Primitives whose sequences are ``bytes`` in a record.
BYTES = {'uint8', 'byte', 'char', 'octet'}
#: Characters of the random strings: ASCII and 2-, 3- and 4-byte UTF-8.
ALPHABET = 'abcXYZ_09 /\u00e9\u00df\u03bb\u4e2d\U0001f642'
MAX_STRING = 9
MAX_SEQUENCE = 5
MAX_BYTES = 40


def value_at(record, path):
    """Return the value of a record at a field path (``('header', 'stamp', 'sec')``)."""
    for name in path:
        record = getattr(record, name)
    return record


def kinds_set(msg_dir) -> MessageSet:
    """Write :data:`KINDS` to the directory ``msg_dir``; return their MessageSet."""
    for name, text in KINDS.items():
        (Path(msg_dir) / f'{name}.msg').write_text(text + '\n', encoding='utf-8')
    return MessageSet(msg_dir)


def rng_for(name: str):
    """Return a generator seeded from ``name`` (the same values at every run)."""
    return np.random.default_rng(zlib.crc32(name.encode()))


def samples(messages, typename: str, count: int = SAMPLES):
    """Return ``count`` random records of ``typename`` (the same at every run)."""
    rng = rng_for(typename)
    return [random_record(messages, typename, rng) for _ in range(count)]


def random_string(rng) -> str:
    """Return a string of 0 to :data:`MAX_STRING` characters of :data:`ALPHABET`."""
    return ''.join(rng.choice(list(ALPHABET), size=int(rng.integers(0, MAX_STRING + 1))))


def random_primitive(primitive: str, rng):
    """Return a random value of a ROS 2 primitive type, as a Python value."""
    if primitive == 'string':
        return random_string(rng)
    if primitive == 'bool':
        return bool(rng.integers(2))
    dtype = np.dtype(DTYPES[primitive])
    if dtype.kind == 'f':
        value = rng.normal() * 10.0 ** int(rng.integers(-6, 7))
        return float(dtype.type(value))          # exactly representable in the type
    info = np.iinfo(dtype)
    return int(rng.integers(info.min, info.max, endpoint=True, dtype=dtype))


def _random_elements(primitive: str, count: int, rng):
    if primitive in BYTES:
        return bytes(rng.integers(0, 256, size=count, dtype=np.uint8).tolist())
    return tuple(random_primitive(primitive, rng) for _ in range(count))


def random_record(messages, typename: str, rng):
    """
    Return a record of ``typename`` with random values (see the module docstring).

    Parameters
    ----------
    messages : msbs_ros_common.wire.MessageSet
        Knows ``typename``.
    typename : str
        ROS 2 type name (``pkg/msg/Name``).
    rng : numpy.random.Generator
        Source of the values.

    """
    values = {}
    for name, (node, detail) in messages.typestore.fielddefs[typename][1]:
        if node == Nodetype.NAME:
            values[name] = random_record(messages, detail, rng)
        elif node == Nodetype.BASE:
            values[name] = random_primitive(detail[0], rng)
        else:
            (_, inner), count = detail
            if node == Nodetype.ARRAY:
                values[name] = tuple(random_primitive(inner[0], rng) for _ in range(count))
            else:
                longest = MAX_BYTES if inner[0] in BYTES else MAX_SEQUENCE
                if count:                                  # a bounded sequence
                    longest = min(longest, count)
                values[name] = _random_elements(inner[0], int(rng.integers(0, longest + 1)),
                                                rng)
    return messages.record(typename)(**values)


def rclpy_class(typename: str):
    """Return the rclpy generated class of ``typename`` (``pkg/msg/Name``)."""
    package, _, name = typename.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def to_rclpy(record):
    """Return ``record`` as a message of its type's rclpy class."""
    msg = rclpy_class(record.msgtype)()
    for name, value in zip(record._fields, record):
        if hasattr(value, 'msgtype'):
            value = to_rclpy(value)
        elif isinstance(value, tuple):
            value = list(value)
        setattr(msg, name, value)
    return msg


def to_rosbags(typestore, typename: str, record):
    """Return ``record`` as a message of the rosbags class of ``typename``."""
    values = {}
    for name, (node, detail) in typestore.fielddefs[typename][1]:
        value = getattr(record, name)
        if node == Nodetype.NAME:
            value = to_rosbags(typestore, detail, value)
        elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            primitive = detail[0][1][0]
            if primitive == 'string':
                value = list(value)
            elif isinstance(value, bytes):
                value = np.frombuffer(value, dtype=np.uint8).copy()
            else:
                value = np.array(value, dtype=DTYPES[primitive])
        values[name] = value
    return typestore.types[typename](**values)


def plain(value):
    """
    Return a record, an rclpy or a rosbags message as nested dicts and lists of Python values.

    Sequences of any kind (tuple, list, bytes, ``array.array``, numpy array) become lists,
    numpy scalars Python ones, and a bool ``('bool', value)`` so that it differs from 0 and 1.
    """
    if hasattr(value, 'get_fields_and_field_types'):             # rclpy
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, '_fields'):                                 # record
        return {name: plain(item) for name, item in zip(value._fields, value)}
    if dataclasses.is_dataclass(value):                           # rosbags, not constants
        return {field.name: plain(getattr(value, field.name))
                for field in dataclasses.fields(value)
                if not field.name.startswith('__') and 'ClassVar' not in str(field.type)}
    if isinstance(value, np.ndarray):
        return [plain(item) for item in value.tolist()]
    if isinstance(value, (list, tuple, bytes, bytearray, array.array)):
        return [plain(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return ('bool', value)
    return value


def field_lines(text: str):
    """Return the indices of the lines of ``.msg`` text that define a field, in order."""
    return [i for i, line in enumerate(text.splitlines())
            if line.strip() and not line.lstrip().startswith('#') and '=' not in line]


def edited_definitions(source, target, edits):
    """
    Copy the ``.msg`` files of ``source`` to ``target`` with field lines inserted or removed.

    Parameters
    ----------
    source, target : str or pathlib.Path
        Directory of ``.msg`` files; directory to create.
    edits : mapping of str to (int, str or None)
        Message name (file stem) -> (index of a field line, new line or None). A new line is
        inserted before the field line of that index (between it and the field before it);
        None removes that field line.

    Returns
    -------
    dict
        Message name -> the name of the field inserted or removed.

    """
    target = Path(target)
    shutil.copytree(source, target)
    changed = {}
    for name, (index, line) in edits.items():
        path = target / f'{name}.msg'
        lines = path.read_text(encoding='utf-8').splitlines()
        at = field_lines('\n'.join(lines))[index]
        if line is None:
            changed[name] = lines.pop(at).split()[1]
        else:
            lines.insert(at, line)
            changed[name] = line.split()[1]
        path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return changed
