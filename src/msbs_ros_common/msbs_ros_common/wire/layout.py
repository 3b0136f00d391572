"""
The CDR layout of one message type, derived from its definition: record, packer, unpacker.

A :class:`MessageLayout` walks the type's field definitions (rosbags ``Typestore.fielddefs``)
once into *leaves*: the primitives, strings and arrays of the message in wire order, nested
messages flattened (``header.stamp.sec``). From the leaves it generates, as Python source
compiled once:

* :attr:`MessageLayout.record`: a named record (``collections.namedtuple``) of the type, its
  fields those of the definition, nested messages as records of their own types;
* :meth:`MessageLayout.packer`: a function that packs a message from named *sources*
  (records whose fields are looked up by name, first source first), checked against the
  definition when it is built: a field of the message that no source has raises
  :class:`LayoutMismatch` naming the field;
* :meth:`MessageLayout.unpack`: the record of a serialized message, for live readers.

The byte positions of a message depend only on the lengths of its strings and sequences
(its *shape*). Both directions compile one ``struct.Struct`` per shape met and cache it, so a
message of a shape seen before costs one dictionary look-up and one ``struct`` call.

The encoding is the one Fast DDS writes for ROS 2 (XCDR1, plain CDR): a 4-byte encapsulation
header (``00 01 00 00``: little endian), then every primitive aligned to its size counted from
the first byte after the header; a string as uint32 length (with the terminating NUL), the
bytes and the NUL; a sequence as uint32 count then the elements (aligned to their size when
there is one); a fixed array as its elements. Padding is written as zeros.

A message is read only when its bytes fill the layout exactly, every string ending in its
NUL: bytes of another definition (a field inserted, a shorter string) are refused with a
:class:`WireFormatError`, never read shifted. That includes spare bytes after the message:
``rclpy.serialization.serialize_message`` reports the size rmw estimates, up to 8 bytes more
than the message for each empty sequence of 8-byte elements (DDS carries the message's own
length); its bytes are a message once cut to that length.
"""

from collections import namedtuple
import math
import re
import struct
import typing
from typing import Dict, List, Mapping, Sequence, Tuple

from rosbags.interfaces import Nodetype

__all__ = ['ENCAPSULATION', 'Leaf', 'LayoutMismatch', 'MessageLayout', 'UnsupportedLayout',
           'WireFormatError']

#: Encapsulation header of little-endian plain CDR (what rclpy on Fast DDS publishes).
ENCAPSULATION = b'\x00\x01\x00\x00'

#: ROS 2 primitive -> struct code.
_CODES = {
    'bool': '?', 'byte': 'B', 'char': 'B', 'octet': 'B', 'int8': 'b', 'uint8': 'B',
    'int16': 'h', 'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q',
    'float32': 'f', 'float64': 'd',
}
_BYTES = {'uint8', 'byte', 'char', 'octet'}
_FLOATS = {'float32', 'float64'}
_U32 = {1: struct.Struct('<I').unpack_from, 0: struct.Struct('>I').unpack_from}


class LayoutMismatch(TypeError):
    """A record or a value does not fit the message definition (the field is named)."""


class UnsupportedLayout(ValueError):
    """The definition has a field the wire layer does not pack (a sequence of messages)."""


class WireFormatError(ValueError):
    """
    Serialized bytes that do not fit the message definition.

    Attributes
    ----------
    msgtype : str
        The type the bytes were read as.
    offset : int
        Byte offset in the message where the layout and the bytes part.
    topic : str
        The topic, when the reader knows it ('' otherwise).

    """

    def __init__(self, msgtype: str, offset: int, reason: str, topic: str = ''):
        self.msgtype, self.offset, self.reason, self.topic = msgtype, int(offset), reason, topic
        where = f'{topic}: ' if topic else ''
        super().__init__(f'{where}{msgtype} at byte {offset}: {reason}')


class Leaf(namedtuple('Leaf', 'path kind primitive count')):
    """
    One primitive, string or array of a message, in wire order.

    ``path``: field names from the message down (``('header', 'stamp', 'sec')``); ``kind``:
    ``'scalar'``, ``'string'``, ``'array'`` (fixed, of primitives), ``'sequence'`` (of
    primitives), ``'bytes'`` (a sequence of uint8/byte/char), ``'strings'`` (a sequence of
    strings) or ``'string_array'`` (fixed); ``primitive``: the ROS 2 type of an element;
    ``count``: a fixed array's length (0 otherwise).
    """

    __slots__ = ()

    @property
    def name(self) -> str:
        """Return the dotted path (``header.stamp.sec``)."""
        return '.'.join(self.path)

    @property
    def variable(self) -> bool:
        """Return whether the leaf's length varies from message to message."""
        return self.kind in ('string', 'sequence', 'bytes', 'strings', 'string_array')


def _leaves(typename: str, fielddefs: Mapping, path=()) -> List[Leaf]:
    """Return the leaves of ``typename`` in wire order."""
    out: List[Leaf] = []
    for name, (node, detail) in fielddefs[typename][1]:
        here = path + (name,)
        if node == Nodetype.NAME:
            out.extend(_leaves(detail, fielddefs, here))
        elif node == Nodetype.BASE:
            primitive = detail[0]
            _check_primitive(typename, here, primitive)
            out.append(Leaf(here, 'string' if primitive == 'string' else 'scalar', primitive, 0))
        elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (inner_node, inner), count = detail
            if inner_node != Nodetype.BASE:
                raise UnsupportedLayout(
                    f'{typename}.{".".join(here)}: an array of messages ({inner})')
            primitive = inner[0]
            _check_primitive(typename, here, primitive)
            if node == Nodetype.ARRAY:
                kind = 'string_array' if primitive == 'string' else 'array'
                out.append(Leaf(here, kind, primitive, int(count)))
            elif primitive == 'string':
                out.append(Leaf(here, 'strings', primitive, 0))
            else:
                out.append(Leaf(here, 'bytes' if primitive in _BYTES else 'sequence',
                                primitive, 0))
        else:  # pragma: no cover - rosbags has no other node types in fielddefs
            raise UnsupportedLayout(f'{typename}.{name}: node type {node}')
    return out


def _check_primitive(typename, path, primitive):
    if primitive != 'string' and primitive not in _CODES:
        raise UnsupportedLayout(f'{typename}.{".".join(path)}: {primitive}')


def _align(offset: int, size: int, parts: list) -> int:
    pad = -offset % size
    if pad:
        parts.append(f'{pad}x')
    return offset + pad


def _struct(leaves: Sequence[Leaf], shape: tuple, order: str) -> struct.Struct:
    """
    Return the ``struct`` of a message of ``shape`` (one entry per variable leaf).

    A string's entry is its byte length without the NUL; a sequence's or a bytes leaf's, its
    count; a string array's or a string sequence's, the tuple of its strings' byte lengths.
    The format starts with the encapsulation header (``4s``).
    """
    parts = ['4s']
    offset = 0
    lengths = iter(shape)
    for leaf in leaves:
        kind = leaf.kind
        if kind == 'scalar' or kind == 'array':
            code = _CODES[leaf.primitive]
            size = struct.calcsize(code)
            offset = _align(offset, size, parts)
            count = max(leaf.count, 1)
            parts.append(f'{count}{code}' if count > 1 else code)
            offset += size * count
        elif kind == 'string':
            offset = _align(offset, 4, parts) + 4
            size = next(lengths) + 1
            parts.append(f'I{size}s')
            offset += size
        elif kind in ('strings', 'string_array'):
            sizes = next(lengths)
            if kind == 'strings':
                offset = _align(offset, 4, parts) + 4
                parts.append('I')
            for size in sizes:
                offset = _align(offset, 4, parts) + 4
                parts.append(f'I{size + 1}s')
                offset += size + 1
        else:                                       # sequence, bytes
            count = next(lengths)
            offset = _align(offset, 4, parts) + 4
            parts.append('I')
            if count:
                code = _CODES[leaf.primitive]
                size = struct.calcsize(code)
                offset = _align(offset, size, parts)
                parts.append(f'{count}{code}' if kind != 'bytes' else '')
                offset += size * count
            if kind == 'bytes':
                parts.append(f'{count}s')
    return struct.Struct(order + ''.join(parts))


def _encoded(value: str) -> Tuple[int, bytes]:
    raw = value.encode()
    return len(raw) + 1, raw


def _finite(value):
    """Return a float value, 0.0 where it is not finite (NaN, +-inf)."""
    return value if math.isfinite(value) else 0.0


def _finites(values):
    return tuple(v if math.isfinite(v) else 0.0 for v in values)


class MessageLayout:
    """
    The CDR layout of one message type, and what it gives (module docstring).

    Parameters
    ----------
    typename : str
        ROS 2 type name, e.g. ``'msbs_interfaces/msg/PlantTruth'``.
    typestore : rosbags.typesys.store.Typestore
        Knows ``typename`` and every type nested in it.
    records : dict, optional
        Type name -> record class made so far (shared between the layouts of one message
        set, so that a nested type has one record class).

    Attributes
    ----------
    typename : str
    leaves : tuple of Leaf
        The message's primitives, strings and arrays in wire order.
    record : type
        The named record of the type (``collections.namedtuple``).
    definition : str
        The ``.msg`` text of the type (rosbags ``Typestore.generate_msgdef``), with every
        nested definition in the concatenated form of a ``ros2msg`` schema.

    """

    def __init__(self, typename: str, typestore, records=None):
        self.typename = typename
        self._fielddefs = typestore.fielddefs
        if typename not in self._fielddefs:
            raise UnsupportedLayout(f'{typename}: not a known type')
        self._records = {} if records is None else records
        self.record = self._record_class(typename)
        self.leaves = tuple(_leaves(typename, self._fielddefs))
        self.definition = typestore.generate_msgdef(typename, ros_version=2)[0]
        self._unpack_shapes: Dict[tuple, tuple] = {}
        self._unpack = self._compile_unpacker()

    # ------------------------------------------------------------------ records
    def _record_class(self, typename: str):
        cls = self._records.get(typename)
        if cls is None:
            names = [name for name, _ in self._fielddefs[typename][1]]
            cls = namedtuple(typename.rsplit('/', 1)[-1], names)
            cls.__doc__ = f'A {typename} message as a named record (fields of its definition).'
            cls.msgtype = typename
            self._records[typename] = cls
            for _, (node, detail) in self._fielddefs[typename][1]:
                if node == Nodetype.NAME:
                    self._record_class(detail)
        return cls

    def record_of(self, typename: str):
        """Return the record class of ``typename`` (this type or one nested in it)."""
        return self._record_class(typename)

    @property
    def fields(self) -> Tuple[str, ...]:
        """Return the top-level field names, in the definition's order."""
        return self.record._fields

    # ------------------------------------------------------------------ packing
    def packer(self, *sources, finite: bool = False):
        """
        Return ``pack(*records) -> bytes``: the message packed from named sources.

        Parameters
        ----------
        *sources : type
            Record classes (NamedTuple, namedtuple, frozen dataclass: anything with
            ``_fields`` or ``__dataclass_fields__``), one per argument of ``pack``. Each
            top-level field of the message is taken from the first source that has a field
            of its name; a nested message field (``header``) must be a record with the nested
            type's fields (the layout's :meth:`record_of`). A source's other fields are not
            packed.
        finite : bool
            Publish a non-finite float (NaN, +-inf) as 0.0 (checked through one sum of the
            floats; a message with one is packed on a slower path).

        Raises
        ------
        LayoutMismatch
            A field of the message that no source has (the field and the sources are named),
            or a source field whose annotation is not of the field's type.

        """
        names = [_field_names(source) for source in sources]
        where: Dict[str, str] = {}
        for field, (node, detail) in self._fielddefs[self.typename][1]:
            for index, source in enumerate(sources):
                if field in names[index]:
                    # a tuple-based record (NamedTuple, namedtuple) is read by position
                    fields = getattr(source, '_fields', None)
                    where[field] = f's{index}[{fields.index(field)}]' \
                        if isinstance(source, type) and issubclass(source, tuple) and fields \
                        else f's{index}.{field}'
                    _check_annotation(self.typename, field, node, detail, source)
                    break
            else:
                raise LayoutMismatch(
                    f'{self.typename} field {field!r} has no value: none of '
                    f'{", ".join(_source_name(s) for s in sources) or "no source"} has a '
                    f'field of that name')
        expression = {}
        for leaf in self.leaves:
            # nested messages are records of their type (namedtuples): read by position
            expr, typename = where[leaf.path[0]], self.typename
            for depth, name in enumerate(leaf.path[1:]):
                node, detail = dict(self._fielddefs[typename][1])[leaf.path[depth]]
                typename = detail
                position = [n for n, _ in self._fielddefs[typename][1]].index(name)
                expr += f'[{position}]'
            expression[leaf.path] = expr
        return _compile_packer(self, expression, len(sources), finite)

    def pack(self, record) -> bytes:
        """Pack one record of :attr:`record` (a convenience over :meth:`packer`)."""
        pack = self.__dict__.get('_pack_record')
        if pack is None:
            pack = self._pack_record = self.packer(self.record)
        return pack(record)

    def stamp_reader(self):
        """
        Return ``stamp_ns(data) -> int``: the leading ``builtin_interfaces/Time`` [ns].

        For a type whose first field is a Time or starts with one (``header.stamp``,
        ``rosgraph_msgs/Clock.clock``): the stamp is read from the bytes without unpacking the
        rest. Raises :class:`WireFormatError` for bytes too short or not CDR.

        Raises
        ------
        UnsupportedLayout
            The type does not start with a Time.

        """
        first = self.leaves[:2]
        if len(first) < 2 or [leaf.path[-1] for leaf in first] != ['sec', 'nanosec'] \
                or first[0].path[:-1] != first[1].path[:-1] \
                or self._type_at(first[0].path[:-1]) != 'builtin_interfaces/msg/Time':
            raise UnsupportedLayout(f'{self.typename} does not start with a Time')
        readers = {1: struct.Struct('<iI').unpack_from, 0: struct.Struct('>iI').unpack_from}
        typename = self.typename

        def stamp_ns(data) -> int:
            if len(data) < 12 or data[1] > 1:
                raise WireFormatError(typename, 0, f'{len(data)} bytes: no CDR stamp')
            sec, nanosec = readers[data[1]](data, 4)
            return sec * 1_000_000_000 + nanosec
        return stamp_ns

    def _type_at(self, path) -> str:
        """Return the type name of the nested field at ``path`` ('' for a primitive)."""
        typename = self.typename
        for name in path:
            node, detail = dict(self._fielddefs[typename][1])[name]
            if node != Nodetype.NAME:
                return ''
            typename = detail
        return typename

    def columns(self, buffer, offsets, lengths, *, topic: str = ''):
        """
        Decode the messages at ``buffer[offsets[i]:offsets[i] + lengths[i]]`` into columns.

        The columnar bulk decoder of the analysis (:func:`.columns.decode_rows`): one numpy
        column per field, ``stamps`` [s] of the header. Raises :class:`WireFormatError`
        (naming ``topic``) for a message that does not fit the definition.
        """
        from .columns import decode_rows
        return decode_rows(buffer, offsets, lengths, self.typename, self._fielddefs,
                           topic=topic)

    def struct_of(self, shape: tuple, order: str = '<') -> struct.Struct:
        """Return the ``struct`` of a message of ``shape`` (:func:`_struct`)."""
        return _struct(self.leaves, shape, order)

    # ------------------------------------------------------------------ unpacking
    def unpack(self, data, topic: str = ''):
        """
        Return the :attr:`record` of one serialized message.

        Parameters
        ----------
        data : bytes-like
            CDR bytes with their encapsulation header, either byte order.
        topic : str, optional
            Named in a :class:`WireFormatError`.

        Raises
        ------
        WireFormatError
            Bytes shorter or longer than the definition's layout, or not CDR.

        """
        try:
            return self._unpack(data)
        except WireFormatError as error:
            if topic and not error.topic:
                raise WireFormatError(error.msgtype, error.offset, error.reason, topic) \
                    from None
            raise
        except (struct.error, IndexError, UnicodeDecodeError) as error:
            raise WireFormatError(self.typename, len(data),
                                  f'{len(data)} bytes do not hold the layout ({error})',
                                  topic) from None

    def unpacker(self):
        """
        Return ``unpack(data) -> record`` without the topic in its errors (the hot path).

        It raises :class:`WireFormatError` for bytes that do not fit the layout, and
        ``struct.error`` for bytes too short for the length prefixes they hold.
        """
        return self._unpack

    def _compile_unpacker(self):
        """Generate the walk that reads a message's shape, then unpack by its cached struct."""
        lines = ['def unpack(data):',
                 '    if len(data) < 4 or data[1] > 1:',
                 f'        raise Error({self.typename!r}, 0, "not a CDR message")',
                 '    le = data[1]',
                 '    u32 = U32[le]']
        key = ['le']
        state = {'static': 0}           # the offset while known before run time, else None
        count = [0]

        def emit(line):
            lines.append('    ' + line)

        def runtime():
            if state['static'] is not None:
                emit(f'o = {state["static"]}')
                state['static'] = None

        def align(size):
            if state['static'] is not None:
                state['static'] += -state['static'] % size
            elif size > 1:
                emit(f'o += -o % {size}')

        def skip(size):
            if state['static'] is not None:
                state['static'] += size
            else:
                emit(f'o += {size}')

        def length():
            align(4)
            name = f'n{count[0]}'
            count[0] += 1
            at = state['static'] if state['static'] is not None else 'o'
            emit(f'{name} = u32(data, 4 + {at})[0]')
            skip(4)
            return name

        for leaf in self.leaves:
            kind = leaf.kind
            if kind in ('scalar', 'array'):
                size = struct.calcsize(_CODES[leaf.primitive])
                align(size)
                skip(size * max(leaf.count, 1))
            elif kind == 'string':
                name = length()
                runtime()
                emit(f'if {name} < 1: raise Error({self.typename!r}, 4 + o, '
                     f'"string {leaf.name} without its NUL")')
                emit(f'o += {name}')
                emit(f'if len(data) > 3 + o and data[3 + o]: raise Error({self.typename!r}, '
                     f'3 + o, "string {leaf.name} without its NUL")')
                key.append(f'{name} - 1')
            elif kind in ('strings', 'string_array'):
                total = length() if kind == 'strings' else str(leaf.count)
                runtime()
                sizes = f's{count[0]}'
                count[0] += 1
                emit(f'{sizes} = []')
                emit(f'for _ in range({total}):')
                emit('    o += -o % 4')
                emit('    n = u32(data, 4 + o)[0]')
                emit(f'    if n < 1: raise Error({self.typename!r}, 8 + o, '
                     f'"a string of {leaf.name} without its NUL")')
                emit(f'    {sizes}.append(n - 1)')
                emit('    o += 4 + n')
                emit(f'    if len(data) > 3 + o and data[3 + o]: raise Error('
                     f'{self.typename!r}, 3 + o, "a string of {leaf.name} without its NUL")')
                key.append(f'tuple({sizes})')
            else:                               # sequence, bytes
                name = length()
                key.append(name)
                size = struct.calcsize(_CODES[leaf.primitive])
                runtime()
                emit(f'if {name}: o += -o % {size}; o += {size} * {name}'
                     if size > 1 else f'o += {name}')
        end = state['static'] if state['static'] is not None else 'o'
        emit(f'key = ({", ".join(key)},)')
        emit(f'if len(data) != 4 + {end}:')
        emit(f'    raise Error({self.typename!r}, min(len(data), 4 + {end}), '
             f'"%d bytes where the definition lays out %d" % (len(data), 4 + {end}))')
        emit('read = shapes.get(key)')
        emit('if read is None:')
        emit('    read = shaped(key)')
        emit('return read(data)')
        namespace = {'U32': _U32, 'Error': WireFormatError, 'shapes': self._unpack_shapes,
                     'shaped': self._unpack_shape}
        exec(compile('\n'.join(lines), f'<unpack {self.typename}>', 'exec'), namespace)
        return namespace['unpack']

    def _unpack_shape(self, key: tuple):
        """Compile and cache the reader of one shape (byte order first in ``key``)."""
        order = '<' if key[0] == 1 else '>'
        layout = self.struct_of(key[1:], order)
        index = [1]                             # value 0: the encapsulation header
        shape = iter(key[1:])

        def take():
            i = index[0]
            index[0] += 1
            return i

        classes = {}

        def build(typename, path=()):
            args = []
            for name, (node, detail) in self._fielddefs[typename][1]:
                here = path + (name,)
                if node == Nodetype.NAME:
                    args.append(build(detail, here))
                    continue
                leaf = next(leaf for leaf in self.leaves if leaf.path == here)
                args.append(self._read_expression(leaf, shape, take, index))
            name = classes.setdefault(typename, f'C{len(classes)}')
            return f'new({name}, ({", ".join(args)},))'

        body = build(self.typename)
        source = f'def read(data):\n    v = S.unpack_from(data)\n    return {body}'
        namespace = {'S': layout, 'new': tuple.__new__}
        namespace.update({name: self._records[typename] for typename, name in classes.items()})
        exec(compile(source, f'<read {self.typename}>', 'exec'), namespace)
        read = namespace['read']
        self._unpack_shapes[key] = read
        return read

    @staticmethod
    def _read_expression(leaf: Leaf, shape, take, index) -> str:
        kind = leaf.kind
        if kind == 'scalar':
            return f'v[{take()}]'
        if kind == 'array':
            start = index[0]
            index[0] += leaf.count
            return f'v[{start}:{index[0]}]'
        if kind == 'string':
            next(shape)
            take()                              # the length
            return f'v[{take()}][:-1].decode()'
        if kind in ('strings', 'string_array'):
            sizes = next(shape)
            if kind == 'strings':
                take()                          # the count
            items = []
            for _ in sizes:
                take()
                items.append(f'v[{take()}][:-1].decode()')
            return f'({", ".join(items)}{"," if len(items) == 1 else ""})'
        count = next(shape)
        take()                                  # the count
        if kind == 'bytes':
            return f'v[{take()}]'
        start = index[0]
        index[0] += count
        return f'v[{start}:{index[0]}]'


def _field_names(source) -> frozenset:
    fields = getattr(source, '_fields', None)
    if fields is None:
        fields = tuple(getattr(source, '__dataclass_fields__', {}))
    if not fields:
        raise LayoutMismatch(f'{_source_name(source)} is not a record (no named fields)')
    return frozenset(fields)


def _source_name(source) -> str:
    return getattr(source, '__qualname__', None) or type(source).__name__


#: Annotation types accepted for a field of each kind of definition.
_ANNOTATIONS = {'float': (float, int), 'int': (int,), 'bool': (bool,), 'string': (str,)}


def _annotations(source) -> Mapping:
    """Return the annotations of a source, postponed ones (``from __future__``) resolved."""
    try:
        return typing.get_type_hints(source)
    except Exception:  # an annotation that does not resolve: the unresolved ones
        return getattr(source, '__annotations__', {})


def _check_annotation(typename, field, node, detail, source):
    """Raise LayoutMismatch when a source annotates a scalar field with another type."""
    annotation = _annotations(source).get(field)
    if not isinstance(annotation, type) or annotation in (typing.Any, object) \
            or node != Nodetype.BASE:
        return
    primitive = detail[0]
    kind = ('string' if primitive == 'string' else 'bool' if primitive == 'bool'
            else 'float' if primitive in _FLOATS else 'int')
    allowed = _ANNOTATIONS[kind]
    if not issubclass(annotation, allowed) or (kind in ('int', 'float')
                                               and issubclass(annotation, bool)):
        raise LayoutMismatch(
            f'{typename} field {field!r} is {primitive}, but {_source_name(source)}.{field} '
            f'is annotated {annotation.__name__}')


def _compile_packer(layout: MessageLayout, expression: Mapping, arity: int, finite: bool):
    """Generate ``pack(s0, s1, ...)`` for the leaves' source expressions."""
    key_parts, plain, sanitised, floats = [], [], [], []
    extra = 0
    for leaf in layout.leaves:
        expr = expression[leaf.path]
        kind = leaf.kind
        is_float = leaf.primitive in _FLOATS
        if kind == 'scalar':
            plain.append(expr)
            sanitised.append(f'F({expr})' if is_float else expr)
            if is_float:
                floats.append(expr)
        elif kind in ('string', 'strings', 'string_array'):
            key_parts.append(expr if kind == 'string' else f'tuple({expr})')
            extra += 1
            plain.append(f'*c[{extra}]')
            sanitised.append(f'*c[{extra}]')
        else:                                   # array, sequence, bytes
            key_parts.append(f'len({expr})')
            if kind != 'array':
                plain.append(f'len({expr})')
                sanitised.append(f'len({expr})')
            if kind == 'bytes':
                plain.append(f'bytes({expr})')
                sanitised.append(f'bytes({expr})')
            else:
                plain.append(f'*{expr}')
                sanitised.append(f'*FS({expr})' if is_float else f'*{expr}')
                if is_float:
                    floats.append(f'sum({expr})')
    args = ', '.join(f's{i}' for i in range(arity))
    key = f'({", ".join(key_parts)},)' if key_parts else '()'

    def body(name, values, check=()):
        return [f'def {name}({args}):', *check,
                f'    k = {key}',
                '    c = cache.get(k)',
                '    if c is None:',
                '        c = shaped(k)',
                f'    return c[0].pack(ENC, {", ".join(values)})']

    plain = _merged(plain)
    lines = []
    check = ()
    if finite and floats:
        lines = body('pack_finite', sanitised)
        check = (f'    t = {" + ".join(floats)}',
                 f'    if t - t != 0.0: return pack_finite({args})')
    lines += body('pack', plain, check)
    cache: Dict[tuple, tuple] = {}
    namespace = {'ENC': ENCAPSULATION, 'cache': cache, 'F': _finite, 'FS': _finites,
                 'shaped': lambda key: _pack_shape(layout, cache, key)}
    exec(compile('\n'.join(lines), f'<pack {layout.typename}>', 'exec'), namespace)
    return namespace['pack']


#: A value read by position from a source: ``s0[3]``, ``s1[0][0][1]``.
_INDEXED = re.compile(r'^(s\d+(?:\[\d+\])*)\[(\d+)\]$')


def _merged(values: List[str]) -> List[str]:
    """Return pack values with runs ``x[i], x[i + 1], ...`` as one ``*x[i:j]``."""
    out: List[str] = []
    run = None                                  # (base, first index, next index)
    for value in values + ['']:
        match = _INDEXED.match(value)
        if run and match and match.group(1) == run[0] and int(match.group(2)) == run[2]:
            run = (run[0], run[1], run[2] + 1)
            continue
        if run:
            base, first, end = run
            out.append(f'{base}[{first}]' if end - first == 1 else f'*{base}[{first}:{end}]')
            run = None
        if match:
            run = (match.group(1), int(match.group(2)), int(match.group(2)) + 1)
        elif value:
            out.append(value)
    return out


def _pack_shape(layout: MessageLayout, cache: dict, key: tuple) -> tuple:
    """Compile and cache the struct and string values of one packing key."""
    parts = iter(key)
    shape, extras = [], []
    for leaf in layout.leaves:
        kind = leaf.kind
        if kind == 'scalar':
            continue
        part = next(parts)
        if kind == 'array':
            if part != leaf.count:
                raise LayoutMismatch(f'{layout.typename} field {leaf.name!r} holds '
                                     f'{leaf.count} values, not {part}')
        elif kind == 'string':
            length, raw = _encoded(part)
            shape.append(length - 1)
            extras.append((length, raw))
        elif kind in ('strings', 'string_array'):
            if kind == 'string_array' and len(part) != leaf.count:
                raise LayoutMismatch(f'{layout.typename} field {leaf.name!r} holds '
                                     f'{leaf.count} strings, not {len(part)}')
            encoded = [_encoded(value) for value in part]
            shape.append(tuple(length - 1 for length, _ in encoded))
            flat = tuple(v for pair in encoded for v in pair)
            extras.append(((len(part),) + flat) if kind == 'strings' else flat)
        else:
            shape.append(part)
    entry = (layout.struct_of(tuple(shape)),) + tuple(extras)
    if len(cache) > 4096:                       # strings of ever new values: start again
        cache.clear()
    cache[key] = entry
    return entry
