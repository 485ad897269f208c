"""A writer of the published MCAP format of our own (spec/TRACE.md R1266-R1268).

It writes exactly the records the MCAP specification (https://mcap.dev/spec) defines, in the
layout ostlab traces use: magic, header, metadata and attachments outside chunks, schemas and
channels and messages inside zstd chunks (each with its CRC-32), optionally a message index per
channel after each chunk, the data end record with the data section's CRC-32, the summary section
(schemas, channels, statistics, chunk, attachment and metadata indexes, summary offsets) and the
footer with the summary CRC.  It uses no part of the ``mcap`` package (R1267): with the same calls
and ``indexes=True`` its bytes are those of ``mcap.writer.Writer`` (``IndexType.ALL``,
repeated schemas and channels, statistics, summary offsets, CRCs and data CRCs), which a test
checks; both independent readers (Python ``mcap``, TypeScript ``@mcap/core``) read what it writes.

Messages are appended with :meth:`McapWriter.add_messages`, a batch of ``(channel, log time,
data)`` at a time (the sequence field counts the file's messages from 0, modulo 2^32, R1203); a chunk is closed once its records pass ``chunk_size`` bytes (R1206)
and is then written and flushed at once.
"""

from __future__ import annotations

import struct
import zlib
from typing import Any, Iterable

import zstandard

__all__ = ["MAGIC", "McapWriter"]

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode 0x05, record length, channel, sequence, log/publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F


def _string(text: str) -> bytes:
    """MCAP ``String``: a uint32 byte length and the UTF-8 bytes."""
    data = text.encode("utf-8")
    return _U32.pack(len(data)) + data


def _map(pairs: dict[str, str]) -> bytes:
    """MCAP ``Map<string, string>``: a uint32 byte length, then key and value strings in the dict's order."""
    body = b"".join(_string(k) + _string(v) for k, v in pairs.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    """One MCAP record: opcode, uint64 body length, body."""
    return _HEAD.pack(opcode, len(body)) + body


class McapWriter:
    """R1266: an MCAP writer for ostlab traces.

    ``stream`` is a binary file object (``write``, ``flush``); nothing is read back from it.
    ``indexes`` writes a message index record per channel after each chunk and the chunk indexes in
    the summary (R1268: ``ostlab-trace/1`` and Foxglove exports do, plain ``/2`` traces do not).
    """

    def __init__(self, stream: Any, *, chunk_size: int, indexes: bool, compression: str = "zstd"):
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, not {chunk_size}")
        self._fh = stream
        self._chunk_size = chunk_size
        self._indexes = indexes
        self._pos = 0  # bytes written so far (the offset of the next record)
        self._crc = 0  # R1207: the data section's CRC-32, up to the data end record
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}  # channel -> messages, in the order of their first message
        self._messages = 0
        self._start_time = 0
        self._end_time = 0  # the last message's log time (log times do not decrease)
        self._chunks = 0
        self._attachments = 0
        self._metadata = 0
        if compression not in ("zstd", ""):
            raise ValueError(f"compression must be 'zstd' or '' (none), not {compression!r}")
        self._compression = compression
        self._compress = zstandard.ZstdCompressor(level=3).compress if compression else bytes
        self._new_chunk()

    # -- the data section ----------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._fh.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)

    def _new_chunk(self) -> None:
        self._buf = bytearray()
        self._chunk_first = self._messages  # the sequence number of the chunk's first message
        self._chunk_start = 0
        self._index: dict[int, list[int]] = {}  # channel -> flat [log time, offset, ...] of this chunk

    def start(self, profile: str, library: str) -> None:
        """The magic and the header record (profile, library)."""
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))
        self._fh.flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record (ids 1, 2, ...), written into the open chunk and repeated in the summary."""
        sid = len(self._schemas) + 1
        record = _record(OP_SCHEMA, _U16.pack(sid) + _string(name) + _string(encoding) + _U32.pack(len(data)) + data)
        self._schemas.append(record)
        self._buf += record
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        """A channel record (ids 1, 2, ...), written into the open chunk and repeated in the summary."""
        cid = len(self._channels) + 1
        record = _record(OP_CHANNEL, _U16.pack(cid) + _U16.pack(schema_id) + _string(topic)
                         + _string(message_encoding) + _map(metadata or {}))
        self._channels.append(record)
        self._buf += record
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record outside chunks, with its metadata index."""
        record = _record(OP_METADATA, _string(name) + _map(data))
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, _U64.pack(self._pos) + _U64.pack(len(record))
                                              + _string(name)))
        self._metadata += 1
        self._write(record)
        self._fh.flush()

    def add_attachment(self, *, name: str, media_type: str, data: bytes, log_time: int = 0,
                       create_time: int = 0) -> None:
        """An attachment record outside chunks (with the CRC-32 of its fields), with its attachment index."""
        body = (_U64.pack(log_time) + _U64.pack(create_time) + _string(name) + _string(media_type)
                + _U64.pack(len(data)) + data)
        record = _record(OP_ATTACHMENT, body + _U32.pack(zlib.crc32(body)))
        self._attachment_indexes.append(_record(OP_ATTACHMENT_INDEX, _U64.pack(self._pos) + _U64.pack(len(record))
                                                + _U64.pack(log_time) + _U64.pack(create_time)
                                                + _U64.pack(len(data)) + _string(name) + _string(media_type)))
        self._attachments += 1
        self._write(record)
        self._fh.flush()

    def add_message(self, channel: int, log_time: int, data: bytes) -> None:
        """One message record (publish time = log time, sequence = the messages before it, modulo 2^32);
        log times must not decrease (R1210); the open chunk is closed once its records pass
        ``chunk_size`` bytes (R1206)."""
        if log_time < self._end_time:
            raise ValueError(f"log time {log_time} before the last message's {self._end_time}")
        self._end_time = log_time
        n = self._messages
        if n == self._chunk_first:  # the chunk's first message
            self._chunk_start = log_time
            if n == 0:
                self._start_time = log_time
        counts = self._counts
        if channel in counts:
            counts[channel] += 1
        else:
            counts[channel] = 1
        buf = self._buf
        if self._indexes:
            entries = self._index.get(channel)
            if entries is None:
                entries = self._index[channel] = []
            entries += (log_time, len(buf))
        buf += _MESSAGE_HEAD.pack(OP_MESSAGE, 22 + len(data), channel, n & 0xFFFFFFFF, log_time, log_time)
        buf += data
        self._messages = n + 1
        if len(buf) > self._chunk_size:
            self._close_chunk()

    def add_messages_at(self, channel: int, log_time: int, datas: list[bytes]) -> None:
        """TRACE.md R1280: :meth:`add_message` ``(channel, log_time, data)`` for each ``data`` of ``datas``, in
        order: the same bytes, with the checks and the bookkeeping done once for them all."""
        if self._indexes or log_time < self._end_time or not datas:
            for data in datas:  # (message indexes, or the refusal)
                self.add_message(channel, log_time, data)
            return
        self._end_time = log_time
        n = self._messages
        if n == self._chunk_first:  # the chunk's first message
            self._chunk_start = log_time
            if n == 0:
                self._start_time = log_time
        counts = self._counts
        counts[channel] = counts.get(channel, 0) + len(datas)
        pack, limit, buf = _MESSAGE_HEAD.pack, self._chunk_size, self._buf
        for data in datas:
            buf += pack(OP_MESSAGE, 22 + len(data), channel, n & 0xFFFFFFFF, log_time, log_time)
            buf += data
            n += 1
            if len(buf) > limit:  # R1206, within the copies: the next one starts the next chunk
                self._messages = n
                self._close_chunk()
                buf = self._buf
                self._chunk_start = log_time
        self._messages = n

    @property
    def messages(self) -> int:
        """How many messages were added so far."""
        return self._messages

    def add_messages(self, batch: Iterable[tuple[int, int, bytes]]) -> None:
        """:meth:`add_message` for each ``(channel, log time, data)`` of ``batch``, in order."""
        add = self.add_message
        for channel, log_time, data in batch:
            add(channel, log_time, data)

    def _close_chunk(self) -> None:
        """R1206: compress the open chunk (zstd level 3), write it and its message indexes, and flush."""
        if self._messages == self._chunk_first:
            return
        data = bytes(self._buf)
        packed = self._compress(data)
        start, end = self._chunk_start, self._end_time
        chunk = _record(OP_CHUNK, struct.pack("<QQQI", start, end, len(data), zlib.crc32(data))
                        + _string(self._compression) + _U64.pack(len(packed)) + packed)
        chunk_at = self._pos
        self._write(chunk)
        offsets, indexes, at = [], [], self._pos
        for channel, entries in self._index.items():
            record = _record(OP_MESSAGE_INDEX, _U16.pack(channel) + _U32.pack(8 * len(entries))
                             + struct.pack(f"<{len(entries)}Q", *entries))
            offsets.append(_U16.pack(channel) + _U64.pack(at))
            indexes.append(record)
            at += len(record)
        index_bytes = b"".join(indexes)
        if index_bytes:
            self._write(index_bytes)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", start, end, chunk_at, len(chunk))
                                           + _U32.pack(10 * len(offsets)) + b"".join(offsets)
                                           + _U64.pack(len(index_bytes)) + _string(self._compression)
                                           + _U64.pack(len(packed)) + _U64.pack(len(data))))
        self._chunks += 1
        self._new_chunk()
        self._fh.flush()

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream."""
        self._close_chunk()
        self._fh.flush()

    # -- finishing -------------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, the data end record, the summary section and the footer (R1207)."""
        self._close_chunk()
        self._write(_record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self._pos
        parts: list[bytes] = []
        offsets: list[bytes] = []
        length = 0
        statistics = _record(OP_STATISTICS, struct.pack("<QHIIIIQQ", self._messages, len(self._schemas),
                                                        len(self._channels), self._attachments, self._metadata,
                                                        self._chunks, self._start_time, self._end_time)
                             + _U32.pack(10 * len(self._counts))
                             + b"".join(_U16.pack(c) + _U64.pack(n) for c, n in self._counts.items()))
        groups = [(OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels), (OP_STATISTICS, [statistics])]
        if self._indexes:
            groups.append((OP_CHUNK_INDEX, self._chunk_indexes))
        groups += [(OP_ATTACHMENT_INDEX, self._attachment_indexes), (OP_METADATA_INDEX, self._metadata_indexes)]
        for opcode, group in groups:
            data = b"".join(group)
            offsets.append(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, summary_start + length, len(data))))
            parts.append(data)
            length += len(data)
        summary_offset_start = summary_start + length
        summary = b"".join(parts) + b"".join(offsets)
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._fh.write(summary + footer_head + _U32.pack(crc) + MAGIC)
        self._pos += len(summary) + len(footer_head) + 4 + len(MAGIC)
        self._fh.flush()
