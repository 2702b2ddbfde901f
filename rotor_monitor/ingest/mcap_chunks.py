"""
The messages of an indexed MCAP file, read chunk by chunk straight from the bytes.

rosbags' MCAP storage reads each message record through a few file-like
reads and wraps it twice before a replay sees it; for a bag of 100 Hz speed
samples that is most of what is left of reading it. :func:`chunk_messages`
yields the same messages in the same order as ``rosbags.rosbag2.Reader.messages``
(each chunk's messages by log time, chunks merged by time, then by position
in the file; a message outside its chunk's indexed time range, or a chunk
whose message index lists none of the topics read, is left out as rosbags
does), for the common case only: one file, a summary with chunk indexes,
chunks stored uncompressed. :func:`mcap_index` returns None for any other
file, and :func:`chunk_messages` raises :class:`ChunkError` at the first
byte it does not vouch for, so the caller can let rosbags read on from there
and say what is wrong (see ``BagSource``).

MCAP (https://mcap.dev/spec): magic, records of (opcode u8, length u64,
content), a summary section of Schema, Channel and ChunkIndex records, the
footer (summary offset) and magic; integers little-endian.
"""
from __future__ import annotations

import bisect
from collections.abc import Generator, Sequence
import io
import operator
from pathlib import Path
import struct
from typing import Any, BinaryIO, NamedTuple
import zlib

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import parse_qos

__all__ = ['ChunkError', 'McapIndex', 'channel_connections', 'chunk_messages', 'mcap_index']

MAGIC = b'\x89MCAP0\r\n'
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK_INDEX, _FOOTER, _SUMMARY_OFFSET = \
    0x03, 0x04, 0x05, 0x08, 0x02, 0x0E
_FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary start, summary offset start, crc
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_OP_LEN = struct.Struct('<BQ')
_U16X2 = struct.Struct('<HH')
_U64X4 = struct.Struct('<QQQQ')
_U64X2 = struct.Struct('<QQ')
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_INDEX_ENTRY = 16  # a message index entry: log time u64, offset u64
_LOG_TIME, _ORDER = operator.itemgetter(0), operator.itemgetter(0, 1)  # of a chunk item


class ChunkError(Exception):
    """Bytes of an MCAP file the fast reader does not vouch for (rosbags reads them)."""


class _Chunk(NamedTuple):
    """A chunk's index entry: its log-time range, where it is, what it holds."""

    start_ns: int
    end_ns: int
    offset: int  # of the chunk record in the file
    compression: str
    compressed_size: int
    uncompressed_size: int
    channels: frozenset[int]  # channels its message index lists at least one message of


class _Channel(NamedTuple):
    """A Channel record: topic, its schema's name (the ROS type), encoding, metadata."""

    topic: str
    msgtype: str
    encoding: str
    metadata: bytes  # the map's content: (key, value) strings


class McapIndex(NamedTuple):
    """The summary of an indexed MCAP file: its file, channels and chunks in file order."""

    path: Path
    channels: dict[int, _Channel]
    chunks: list[_Chunk]


def _bytes(buf: bytes, pos: int) -> tuple[bytes, int]:
    """Return (the u32-length-prefixed bytes at ``pos``, the offset after them)."""
    (size,) = _U32.unpack_from(buf, pos)
    if pos + 4 + size > len(buf):
        raise ValueError(f'a field of {size} bytes at {pos} runs past its record')
    return buf[pos + 4:pos + 4 + size], pos + 4 + size


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    """Return (the MCAP string at ``pos``, the offset after it)."""
    value, pos = _bytes(buf, pos)
    return value.decode(), pos


def _chunk_index(record: bytes) -> _Chunk:
    """Return a ChunkIndex record's content as a _Chunk (channels as rosbags counts them)."""
    start_ns, end_ns, offset, length = _U64X4.unpack_from(record, 0)
    (size,) = _U32.unpack_from(record, 32)
    index_offsets = dict(struct.iter_unpack('<HQ', record[36:36 + size]))
    (index_length,) = _U64.unpack_from(record, 36 + size)
    compression, pos = _string(record, 44 + size)
    compressed, uncompressed = _U64X2.unpack_from(record, pos)
    # A channel's message index record: 15 bytes of head, then 16 bytes per message; the
    # next one (or the end of the chunk's indexes) bounds it. rosbags counts them so.
    by_offset = sorted((at, channel) for channel, at in index_offsets.items())
    ends = [at for at, _ in by_offset[1:]] + [offset + length + index_length]
    listed = frozenset(channel for (at, channel), end in zip(by_offset, ends)
                       if (end - at - 15) // _INDEX_ENTRY)
    return _Chunk(start_ns, end_ns, offset, compression, compressed, uncompressed, listed)


def mcap_index(path: Path) -> McapIndex | None:
    """
    Return the summary of the MCAP file ``path``, or None if the fast reader leaves it to rosbags.

    None for a file without a summary, schemas (rosbags then scans the file
    for them) or chunk index, with compressed chunks, or with a summary this
    reader cannot parse.
    """
    try:
        with open(path, 'rb') as stream:
            stream.seek(-(_FOOTER_SIZE + len(MAGIC)), io.SEEK_END)
            footer_at = stream.tell()
            footer = stream.read()
            if footer[-len(MAGIC):] != MAGIC or footer[0] != _FOOTER:
                return None
            (summary_at,) = _U64.unpack_from(footer, 9)
            if not 0 < summary_at < footer_at:
                return None
            stream.seek(summary_at)
            summary = stream.read(footer_at - summary_at)
        schemas: dict[int, str] = {}
        index = McapIndex(Path(path), {}, [])
        pos = 0
        while pos < len(summary):
            opcode, size = _OP_LEN.unpack_from(summary, pos)
            if opcode in (_FOOTER, _SUMMARY_OFFSET):  # where rosbags stops reading it too
                break
            record = summary[pos + 9:pos + 9 + size]
            pos += 9 + size
            if opcode == _SCHEMA:
                schemas[_U16.unpack_from(record)[0]] = _string(record, 2)[0]
            elif opcode == _CHANNEL:
                channel, schema = _U16X2.unpack_from(record)
                topic, at = _string(record, 4)
                encoding, at = _string(record, at)
                index.channels[channel] = _Channel(topic, schemas.get(schema, '__schemaless__'),
                                                   encoding, _bytes(record, at)[0])
            elif opcode == _CHUNK_INDEX:
                index.chunks.append(_chunk_index(record))
    except (OSError, struct.error, UnicodeDecodeError, ValueError):
        return None
    if not schemas or not index.chunks or any(c.compression for c in index.chunks):
        return None
    return index


def _offered_qos(metadata: bytes) -> list[Any]:
    """Return the ``offered_qos_profiles`` of a channel's metadata (rosbags' Qos), or []."""
    pos = 0
    while pos < len(metadata):
        key, pos = _string(metadata, pos)
        value, pos = _string(metadata, pos)
        if key == 'offered_qos_profiles':
            return parse_qos(value)
    return []


def channel_connections(index: McapIndex, connections: Sequence[Connection],
                        by_id: bool) -> dict[int, Connection] | None:
    """
    Return {channel id: connection} of the channels of ``connections``, paired as rosbags does.

    ``by_id``: the connections are the file's own (a bare .mcap file), else a
    rosbag2 directory's, which a channel matches by topic, type, encoding and
    offered QoS (the first that does). None if a channel's metadata cannot be read.
    """
    if by_id:
        return {c.id: c for c in connections if c.id in index.channels}
    pairs = {}
    try:
        for cid, channel in index.channels.items():
            ext = ConnectionExtRosbag2(channel.encoding, _offered_qos(channel.metadata))
            match = next((c for c in connections if c.topic == channel.topic
                          and c.msgtype == channel.msgtype and c.ext == ext), None)
            if match is not None:
                pairs[cid] = match
    except (ReaderError, struct.error, UnicodeDecodeError, ValueError):
        return None
    return pairs


def _chunk_records(stream: BinaryIO, chunk: _Chunk) -> bytes:
    """Return the (uncompressed) records of ``chunk``, checked as rosbags checks them."""
    try:
        stream.seek(chunk.offset + 9 + 24)
        head = stream.read(4 + 4 + len(chunk.compression) + 8)
        data = stream.read(chunk.compressed_size)
    except OSError as err:
        raise ChunkError(f'chunk at byte {chunk.offset}: {err}') from None
    if len(head) < 4 or len(data) != chunk.compressed_size \
            or chunk.compressed_size != chunk.uncompressed_size:
        raise ChunkError(f'chunk at byte {chunk.offset}: cut short or sizes disagree')
    (crc,) = _U32.unpack_from(head)
    if crc and zlib.crc32(data) != crc:
        raise ChunkError(f'chunk at byte {chunk.offset}: checksum mismatch')
    return data


def _chunk_items(stream: BinaryIO, chunk: _Chunk, wanted: dict[int, Any]) -> list[tuple]:
    """Return (log time ns, chunk offset, wanted[channel], data) of ``chunk``'s messages."""
    data = _chunk_records(stream, chunk)
    items = []
    pos, end = 0, len(data)
    unpack_record, unpack_message = _OP_LEN.unpack_from, _MESSAGE_HEAD.unpack_from
    start_ns, stop_ns, offset = chunk.start_ns, chunk.end_ns + 1, chunk.offset
    try:
        while pos < end:
            opcode, size = unpack_record(data, pos)
            if pos + 9 + size > end:
                raise ChunkError(f'chunk at byte {offset}: a record runs past its end')
            if opcode == _MESSAGE:
                if size < _MESSAGE_HEAD.size:
                    raise ChunkError(f'chunk at byte {offset}: a message record of {size} bytes')
                channel, _, log_ns, _ = unpack_message(data, pos + 9)
                topic = wanted.get(channel)
                if topic is not None and start_ns <= log_ns < stop_ns:
                    items.append((log_ns, offset, topic, data[pos + 31:pos + 9 + size]))
            pos += 9 + size
    except struct.error:
        raise ChunkError(f'chunk at byte {offset}: a record head is cut') from None
    return items


def chunk_messages(index: McapIndex,
                   wanted: dict[int, Any]) -> Generator[tuple[Any, int, bytes], None, None]:
    """
    Yield (``wanted[channel id]``, log time ns, data) of ``wanted`` channels in rosbags' order.

    rosbags merges the chunks' time-sorted messages by (log time, chunk
    offset), reading a chunk when the merge reaches its start time: the same
    order comes of reading the chunks by start time and, before each, yielding
    what was read and is earlier. Raises ChunkError at the first chunk bytes
    not vouched for (nothing of that chunk yielded).
    """
    chunks = sorted((c for c in index.chunks if c.channels & wanted.keys()),
                    key=lambda c: c.start_ns)  # stable: file order for one start time
    try:
        stream = open(index.path, 'rb')
    except OSError as err:
        raise ChunkError(f'{index.path}: {err}') from None
    with stream:
        pending: list[tuple] = []  # read, not yet yielded; by (log time, chunk offset)
        for chunk in chunks:
            due = bisect.bisect_left(pending, chunk.start_ns, key=_LOG_TIME)
            for log_ns, _, topic, data in pending[:due]:
                yield topic, log_ns, data
            pending = pending[due:] + _chunk_items(stream, chunk, wanted)
            pending.sort(key=_ORDER)  # stable: a chunk's messages of one time in file order
        for log_ns, _, topic, data in pending:
            yield topic, log_ns, data
