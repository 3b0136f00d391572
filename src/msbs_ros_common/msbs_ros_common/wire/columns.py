"""
The columnar bulk decoder: many serialized (CDR) messages of one type at once into numpy columns.

A recorded topic holds tens of thousands of messages of one type whose byte layout repeats:
the offset of every field depends only on the lengths of the strings and sequences before it.
:func:`decode_columns` walks the layout of one message (a *template*) from the type's field
definitions (rosbags ``Typestore.fielddefs``), then decodes every message with the same total
length and the same length prefixes in one numpy operation per field; messages with another
layout (a strategy name of another length after a switch) get templates of their own.
Per message this costs a few numpy element operations instead of one Python deserialization
(docs/analysis.md, "Loading speed"; ``benchmarks/run_all.py`` section d). Messages
whose bytes do not fill their definition's layout exactly (a bag recorded with other
definitions, a truncated message) raise :class:`~.layout.WireFormatError` naming the topic, the
type and the byte offset: values are never read shifted.

Why not a library: rosbags (``Typestore.deserialize_cdr``) and mcap-ros2-support decode one
message at a time into Python objects, which for the tens of thousands of messages of a run is
most of the analysis time; neither offers a columnar (struct-of-arrays) decoder. The field
definitions, their node types (``rosbags.interfaces.Nodetype``) and the fallback for layouts
this module does not handle come from rosbags.

The columns have the shapes and dtypes that ``msbs_analysis.run`` gives the rosbags-decoded
messages: numeric scalars as float64, bools as bool, ``builtin_interfaces/Time`` fields as
seconds, fixed arrays and equal-length sequences of numbers as (n, k) arrays, strings as object
arrays of str, sequences of strings as object arrays of lists. The top-level ``header`` gives
the stamps. Types with other nested messages raise :class:`~.layout.UnsupportedLayout`
(the caller decodes those one by one).
"""

from dataclasses import dataclass
from typing import Dict, List, Mapping, Sequence, Tuple

import numpy as np
from rosbags.interfaces import Nodetype

from msbs_ros_common.stamps import time_to_seconds as time_seconds

from .layout import UnsupportedLayout, WireFormatError

__all__ = ['Columns', 'decode_columns', 'decode_rows']

_TIME = 'builtin_interfaces/msg/Time'
_HEADER = 'std_msgs/msg/Header'

#: CDR primitive -> (numpy kind, size in bytes).
_PRIMITIVES = {
    'bool': ('b1', 1), 'byte': ('u1', 1), 'char': ('u1', 1), 'octet': ('u1', 1),
    'int8': ('i1', 1), 'uint8': ('u1', 1), 'int16': ('i2', 2), 'uint16': ('u2', 2),
    'int32': ('i4', 4), 'uint32': ('u4', 4), 'int64': ('i8', 8), 'uint64': ('u8', 8),
    'float32': ('f4', 4), 'float64': ('f8', 8),
}


class Columns(dict):
    """Field name -> column, plus ``stamps`` [s] of the top-level header (empty if none)."""

    stamps: np.ndarray


@dataclass(frozen=True)
class _Leaf:
    """One top-level field of a template: where its bytes are and how to read them."""

    name: str
    kind: str               # 'num', 'bool', 'time', 'str', 'strseq', 'numarray'
    offsets: Tuple[int, ...]
    width: int              # bytes per element (numbers) or per string (without the NUL)
    dtype: str = ''
    widths: Tuple[int, ...] = ()


class _Misfit(Exception):
    """The bytes of a template message and its definition part at ``offset``."""

    def __init__(self, offset: int, reason: str):
        super().__init__(reason)
        self.offset, self.reason = offset, reason


class _Walker:
    """Walk one serialized message, recording field offsets and length prefixes."""

    def __init__(self, data: bytes, fielddefs: Mapping, endian: str):
        self.data = data
        self.fielddefs = fielddefs
        self.endian = endian
        self.pos = 4                       # after the encapsulation header
        self.prefixes: List[int] = []      # offsets of uint32 length prefixes
        self.nuls: List[int] = []          # offsets of the strings' terminating NULs

    def align(self, size: int) -> None:
        self.pos += (-(self.pos - 4)) % size

    def length(self) -> int:
        self.align(4)
        offset = self.pos
        if offset + 4 > len(self.data):
            raise _Misfit(min(offset, len(self.data)), 'the message ends inside a length prefix')
        self.prefixes.append(offset)
        self.pos += 4
        return int.from_bytes(self.data[offset:offset + 4],
                              'little' if self.endian == '<' else 'big')

    def string(self) -> Tuple[int, int]:
        size = self.length()
        offset = self.pos
        if size < 1:
            raise _Misfit(offset, 'a string without its NUL')
        self.pos += size
        self.nuls.append(self.pos - 1)
        return offset, size - 1

    def primitive(self, name: str, count: int) -> Tuple[int, str, int]:
        kind, size = _PRIMITIVES[name]
        if count:
            self.align(size)
        offset = self.pos
        self.pos += size * count
        return offset, kind, size

    def time(self) -> int:
        self.align(4)
        offset = self.pos
        self.pos += 8
        return offset

    def skip_header(self) -> int:
        stamp = self.time()
        self.string()                      # frame_id: not a column
        return stamp

    def leaves(self, typename: str) -> Tuple[List[_Leaf], int]:
        """Return the top-level leaves of ``typename`` and the offset of its header stamp."""
        leaves: List[_Leaf] = []
        stamp = -1
        for name, (node, detail) in self.fielddefs[typename][1]:
            if node == Nodetype.NAME and detail == _HEADER and stamp < 0 and not leaves:
                stamp = self.skip_header()
            elif node == Nodetype.NAME and detail == _TIME:
                leaves.append(_Leaf(name, 'time', (self.time(),), 8, self.endian))
            elif node == Nodetype.BASE:
                leaves.append(self._base(name, detail[0]))
            elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                (inner_node, inner), count = detail
                if inner_node != Nodetype.BASE:
                    raise UnsupportedLayout(f'{typename}.{name}: array of messages')
                if node == Nodetype.SEQUENCE:
                    count = self.length()
                leaves.append(self._array(name, inner[0], count))
            else:
                raise UnsupportedLayout(f'{typename}.{name}: nested message {detail}')
        if self.pos != len(self.data):
            raise _Misfit(min(self.pos, len(self.data)),
                          f'{len(self.data)} bytes where the definition lays out {self.pos}')
        return leaves, stamp

    def _base(self, name: str, primitive: str) -> _Leaf:
        if primitive in ('string', 'wstring'):
            if primitive == 'wstring':
                raise UnsupportedLayout(f'{name}: wstring')
            offset, width = self.string()
            return _Leaf(name, 'str', (offset,), width)
        offset, kind, size = self.primitive(primitive, 1)
        return _Leaf(name, 'bool' if kind == 'b1' else 'num', (offset,), size,
                     self.endian + kind)

    def _array(self, name: str, primitive: str, count: int) -> _Leaf:
        if primitive in ('string', 'wstring'):
            if primitive == 'wstring':
                raise UnsupportedLayout(f'{name}: wstring')
            spans = [self.string() for _ in range(count)]
            return _Leaf(name, 'strseq', tuple(s[0] for s in spans), 0,
                         widths=tuple(s[1] for s in spans))
        offset, kind, size = self.primitive(primitive, count)
        return _Leaf(name, 'numarray', (offset,), size, self.endian + kind,
                     widths=(count,))


def _field(block: np.ndarray, offset: int, size: int, count: int = 1) -> np.ndarray:
    """Return the bytes [offset, offset + size * count) of every row as a contiguous copy."""
    return np.ascontiguousarray(block[:, offset:offset + size * count])


def _strings(block: np.ndarray, offset: int, width: int) -> np.ndarray:
    """Decode one fixed-width string column (object array of str) through its unique values."""
    if width == 0:
        return np.full(block.shape[0], '', dtype=object)
    raw = _field(block, offset, width).view(f'S{width}').ravel()
    if np.all(raw == raw[0]):              # the usual case: one value in the whole block
        return np.full(raw.size, raw[0].decode('utf-8'), dtype=object)
    unique, inverse = np.unique(raw, return_inverse=True)
    decoded = np.array([u.decode('utf-8') for u in unique], dtype=object)
    return decoded[inverse]


def _decode_block(block: np.ndarray, leaves: Sequence[_Leaf]) -> Dict[str, np.ndarray]:
    out: Dict[str, np.ndarray] = {}
    n = block.shape[0]
    for leaf in leaves:
        offset = leaf.offsets[0] if leaf.offsets else 0
        if leaf.kind == 'num':
            out[leaf.name] = _field(block, offset, leaf.width).view(leaf.dtype).ravel() \
                .astype(float)
        elif leaf.kind == 'bool':
            out[leaf.name] = block[:, offset] != 0
        elif leaf.kind == 'time':
            sec = _field(block, offset, 4).view(leaf.dtype + 'i4').ravel()
            nanosec = _field(block, offset + 4, 4).view(leaf.dtype + 'u4').ravel()
            out[leaf.name] = time_seconds(sec, nanosec)
        elif leaf.kind == 'str':
            out[leaf.name] = _strings(block, offset, leaf.width)
        elif leaf.kind == 'strseq':
            columns = [_strings(block, o, w) for o, w in zip(leaf.offsets, leaf.widths)]
            values = np.empty(n, dtype=object)
            if all(column[0] is column[-1] and np.all(column == column[0])
                   for column in columns):
                first = [column[0] for column in columns]
                values[:] = [list(first) for _ in range(n)]
            else:
                values[:] = [list(row) for row in zip(*columns)]
            out[leaf.name] = values
        else:                               # numarray
            count = leaf.widths[0]
            values = _field(block, offset, leaf.width, count).view(leaf.dtype)
            out[leaf.name] = values.reshape(n, count).astype(leaf.dtype[1:], copy=False)
    return out


def decode_columns(raws: Sequence[bytes], typename: str, fielddefs: Mapping, *,
                   topic: str = '') -> Columns:
    """
    Decode serialized messages of one type into columns, in the order given.

    Parameters
    ----------
    raws : sequence of bytes
        CDR messages (with their 4-byte encapsulation header), all of type ``typename``.
    typename : str
        ROS 2 type name, e.g. ``'msbs_interfaces/msg/Measurement'``.
    fielddefs : mapping
        rosbags ``Typestore.fielddefs`` knowing ``typename``.
    topic : str, optional
        Named in a :class:`~.layout.WireFormatError`.

    Returns
    -------
    Columns
        Field -> array with one entry per message (see the module docstring); ``stamps`` [s].

    Raises
    ------
    UnsupportedLayout
        A field type this decoder does not handle.
    WireFormatError
        A message that does not fit the definition (:func:`decode_rows`).

    """
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    offsets = np.concatenate(([0], np.cumsum(lengths)[:-1])) if len(raws) else lengths
    return decode_rows(b''.join(raws), offsets, lengths, typename, fielddefs, topic=topic)


def decode_rows(buffer: np.ndarray, offsets, lengths, typename: str,
                fielddefs: Mapping, *, topic: str = '') -> Columns:
    """
    Decode the messages at ``buffer[offsets[i]:offsets[i] + lengths[i]]`` into columns.

    Parameters
    ----------
    buffer : bytes-like
        Bytes holding the messages (e.g. a whole MCAP file, :mod:`msbs_analysis.mcap_scan`).
    offsets, lengths : array_like of int, shape (n,)
        Start and length [bytes] of each CDR message in ``buffer``.
    typename, fielddefs, topic
        As for :func:`decode_columns`.

    Returns
    -------
    Columns
        One entry per message, in the order of ``offsets``.

    Raises
    ------
    UnsupportedLayout
        A field type this decoder does not handle.
    WireFormatError
        A message whose bytes do not fill the definition's layout exactly; the error names
        the topic, the type, the message's offset in ``buffer`` and the byte where they part.

    """
    offsets = np.asarray(offsets, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    n = offsets.size
    pieces: List[Tuple[np.ndarray, Dict[str, np.ndarray], np.ndarray]] = []
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        block = _gather(buffer, offsets[rows], int(length), typename, topic)
        remaining = np.arange(rows.size)
        while remaining.size:
            template = block[remaining[0]].tobytes()
            at = int(offsets[rows[remaining[0]]])
            if len(template) < 4 or template[1] not in (0x00, 0x01):
                raise WireFormatError(typename, 0, f'message at byte {at} of the buffer is not '
                                      'CDR (encapsulation header)', topic)
            endian = '<' if template[1] == 0x01 else '>'
            walker = _Walker(template, fielddefs, endian)
            try:
                leaves, stamp = walker.leaves(typename)
            except _Misfit as misfit:
                raise WireFormatError(
                    typename, misfit.offset, f'message at byte {at} of the buffer does not '
                    f'fit the definition: {misfit.reason}', topic) from None
            sub = block if remaining.size == rows.size else block[remaining]
            match = np.ones(remaining.size, dtype=bool)
            for offset in walker.prefixes + [1]:        # prefixes and the endianness byte
                width = 4 if offset != 1 else 1
                match &= np.all(sub[:, offset:offset + width]
                                == sub[0, offset:offset + width], axis=1)
            chosen = sub if match.all() else sub[match]
            nuls = walker.nuls
            if nuls and np.any(chosen[:, nuls]):
                row, column = np.argwhere(chosen[:, nuls])[0]
                at = int(offsets[rows[remaining[match]][row]])
                raise WireFormatError(typename, nuls[column], f'message at byte {at} of the '
                                      'buffer: a string without its NUL', topic)
            columns = _decode_block(chosen, leaves)
            if stamp >= 0:
                sec = _field(chosen, stamp, 4).view(endian + 'i4').ravel()
                nanosec = _field(chosen, stamp + 4, 4).view(endian + 'u4').ravel()
                stamps = time_seconds(sec, nanosec)
            else:
                stamps = np.full(chosen.shape[0], np.nan)
            pieces.append((rows[remaining[match]], columns, stamps))
            remaining = remaining[~match]
    return _assemble(n, pieces)


def _gather(buffer, starts: np.ndarray, length: int, typename: str, topic: str) -> np.ndarray:
    """Return the ``length`` bytes at each start as an (n, length) uint8 array."""
    data = np.frombuffer(buffer, dtype=np.uint8)
    if starts.size:
        first, last = int(starts.min()), int(starts.max())
        if first < 0 or last + length > data.size:
            at = first if first < 0 else last
            raise WireFormatError(typename, 0, f'the message of {length} bytes at byte {at} '
                                  f'of the buffer lies outside its {data.size} bytes', topic)
    if length == 0:
        return np.empty((starts.size, 0), dtype=np.uint8)
    # a strided view of every length-byte window; indexing it copies only the chosen rows
    return np.lib.stride_tricks.sliding_window_view(data, length)[starts]


def _assemble(n: int, pieces) -> Columns:
    out = Columns()
    out.stamps = np.empty(n)
    if not pieces:
        out.stamps = np.empty(0)
        return out
    for index, _, stamps in pieces:
        out.stamps[index] = stamps
    for name in pieces[0][1]:
        parts = [(index, columns[name]) for index, columns, _ in pieces]
        first = parts[0][1]
        same = all(p.dtype == first.dtype and p.shape[1:] == first.shape[1:]
                   for _, p in parts)
        if same and first.dtype != object:
            column = np.empty((n,) + first.shape[1:], dtype=first.dtype)
            for index, values in parts:
                column[index] = values
        else:
            column = np.empty(n, dtype=object)
            for index, values in parts:
                if values.dtype == object:
                    column[index] = values
                else:                       # rows of numbers of another length: lists
                    column[index] = [list(v) for v in values]
        out[name] = column
    return out
