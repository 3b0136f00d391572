"""
Locate every message of an MCAP file without building a Python object per message.

:func:`scan_mcap` reads the file once into memory, takes the channels and chunk positions
from the MCAP summary (``mcap`` package), and walks the records of each uncompressed chunk
with one ``struct`` call per record, collecting per channel the offset and length of every
message's serialized data in the file buffer. The wire layer's columnar decoder
(:mod:`msbs_ros_common.wire`) then decodes the messages of a channel together. The recorder
writes uncompressed chunks (rosbags' default); a compressed chunk or a file without summary
raises :class:`McapScanError` and the caller
falls back to rosbags' reader (``msbs_analysis.run``).

MCAP layout used (https://mcap.dev/spec): a Chunk record is opcode 0x06, u64 length,
u64 message_start_time, u64 message_end_time, u64 uncompressed_size, u32 uncompressed_crc,
string compression (u32 length + bytes), u64 records length, records. A Message record is
opcode 0x05, u64 length, u16 channel_id, u32 sequence, u64 log_time, u64 publish_time, data.
"""

from dataclasses import dataclass
from pathlib import Path
import struct
from typing import Dict, List

import numpy as np

__all__ = ['ChannelMessages', 'McapScan', 'McapScanError', 'scan_mcap']

_CHUNK = 0x06
_MESSAGE = 0x05
_RECORD = struct.Struct('<BQ')             # opcode, length of a record
_CHUNK_FIXED = 1 + 8 + 8 + 8 + 8 + 4       # up to the compression string
_MESSAGE_HEADER = 2 + 4 + 8 + 8             # channel_id .. publish_time


class McapScanError(ValueError):
    """The file cannot be scanned this way (no summary, compressed chunk, bad record)."""


@dataclass(frozen=True)
class ChannelMessages:
    """Where the messages of one channel are in :attr:`McapScan.buffer`."""

    topic: str
    schema: str
    #: Offset of each message's data in the buffer, shape (n,), file order.
    offsets: np.ndarray
    #: Length of each message's data [bytes], shape (n,).
    lengths: np.ndarray
    #: Log time of each message [ns], shape (n,).
    log_times: np.ndarray


@dataclass(frozen=True)
class McapScan:
    """The file's bytes and the messages of every channel in it."""

    buffer: bytes
    channels: Dict[int, ChannelMessages]


def scan_mcap(path) -> McapScan:
    """
    Locate the messages of every channel of an MCAP file.

    Parameters
    ----------
    path : str or pathlib.Path
        ``.mcap`` file with a summary section (a closed recording).

    Returns
    -------
    McapScan

    Raises
    ------
    McapScanError
        No summary, a compressed chunk, or a record running past its chunk.

    """
    from mcap.reader import make_reader

    path = Path(path)
    with path.open('rb') as stream:
        try:
            summary = make_reader(stream).get_summary()
        except Exception as exc:  # mcap raises several types for a truncated file
            raise McapScanError(f'{path}: no readable summary ({exc})') from exc
    if summary is None:
        raise McapScanError(f'{path}: no summary section')
    raw = path.read_bytes()
    starts: List[int] = []
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if index.compression:
            raise McapScanError(f'{path}: chunk compressed with {index.compression!r}')
        start = index.chunk_start_offset
        (clen,) = struct.unpack_from('<I', raw, start + _CHUNK_FIXED)
        records_start = start + _CHUNK_FIXED + 4 + clen + 8
        (records_len,) = struct.unpack_from('<Q', raw, records_start - 8)
        _walk_records(raw, records_start, records_start + records_len, starts, path)
    record = np.asarray(starts, dtype=np.int64)
    as_array = np.frombuffer(raw, dtype=np.uint8)
    length = _read(as_array, record + 1, '<u8').astype(np.int64)
    channel_of = _read(as_array, record + 9, '<u2')
    log_time = _read(as_array, record + 15, '<u8').astype(np.int64)
    unknown = np.setdiff1d(np.unique(channel_of), list(summary.channels))
    if unknown.size:
        raise McapScanError(f'{path}: messages of unknown channels {unknown.tolist()}')
    channels = {}
    for cid, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        mine = channel_of == cid
        channels[cid] = ChannelMessages(
            topic=channel.topic, schema=schema.name if schema else '',
            offsets=record[mine] + 9 + _MESSAGE_HEADER,
            lengths=length[mine] - _MESSAGE_HEADER, log_times=log_time[mine])
    return McapScan(buffer=raw, channels=channels)


def _read(buffer: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    """Return the little-endian values of ``dtype`` at byte offsets ``at``."""
    size = np.dtype(dtype).itemsize
    windows = np.lib.stride_tricks.sliding_window_view(buffer, size)
    return np.ascontiguousarray(windows[at]).view(dtype).ravel()


def _walk_records(raw: bytes, pos: int, end: int, starts: List[int], path) -> None:
    """Append the start of every Message record in ``raw[pos:end]`` to ``starts``."""
    unpack = _RECORD.unpack_from
    append = starts.append
    while pos < end:
        opcode, length = unpack(raw, pos)
        if opcode == _MESSAGE:
            append(pos)
        pos += 9 + length
    if pos != end:
        raise McapScanError(f'{path}: a record runs past the end of its chunk')
