"""Reading ``ostlab-trace/1`` and ``/2`` files, streaming and strictly (spec/TRACE.md R1210-R1214, R1269).

:func:`open_trace` checks the magic, the header's format version, the footer and summary section
(when present) and the run metadata; :meth:`TraceReader.events` then streams the events in log
order, one chunk in memory at a time.  A file without a footer (a killed run) is read linearly
up to its last complete chunk and reports :attr:`TraceReader.truncated_after` (R1212).  Every
other defect is an :class:`~ostlab.spec.errors.InputError` naming the file and what is wrong
(R1213); sizes are checked against limits before anything is allocated (R1211).
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass
from io import BytesIO
from typing import Any, Callable, Iterator

import orjson
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from ..spec.errors import InputError
from ..spec.jsontext import parse_json_text
from ..spec.reading import open_input_file
from ..spec.events import TOPIC_SUMMARY, TOPICS
from .format import (
    READ_TOPICS,
    READ_VERSIONS,
    MAX_CHUNK_BYTES,
    MAX_RECORD_BYTES,
    MAX_SUMMARY_BYTES,
    RUN_METADATA,
    SCENARIO_ATTACHMENT,
    STEP_NS,
    SUMMARY_METADATA,
    get_schema_id,
    get_schema_name,
    parse_format_version,
)
from .records import check_record, get_run_world

__all__ = ["TraceReader", "open_trace", "get_first_step_cut_error", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
RECORD_NAMES = {OP_HEADER: "header", OP_FOOTER: "footer", OP_SCHEMA: "schema", OP_CHANNEL: "channel",
                OP_MESSAGE: "message", OP_CHUNK: "chunk", OP_MESSAGE_INDEX: "message index",
                OP_CHUNK_INDEX: "chunk index", OP_ATTACHMENT: "attachment", OP_ATTACHMENT_INDEX: "attachment index",
                OP_STATISTICS: "statistics", OP_METADATA: "metadata", OP_METADATA_INDEX: "metadata index",
                OP_SUMMARY_OFFSET: "summary offset", OP_DATA_END: "data end"}
FOOTER_BYTES = 9 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc


class _Truncated(Exception):
    """Internal: the file ends inside a record (a killed run's last, unfinished write)."""


class _StrictStream(ReadDataStream):
    """The mcap library's record stream, but a short read is an error, never a short value."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


@dataclass
class _ChannelInfo:
    topic: str
    schema_name: str


def _parse(cls, body: bytes, what: str, offset: int, source: str):
    """Parse a record body with the mcap library's reader; any failure is a one-line InputError."""
    stream = _StrictStream(BytesIO(body))
    try:
        record = cls.read(stream, len(body)) if cls is Message else cls.read(stream)
    except (EndOfFile, struct.error, UnicodeDecodeError, ValueError, OverflowError):
        raise InputError(f"corrupt: malformed {what} record at byte {offset}", source=source) from None
    return record, stream.count


def _decompress(chunk: Chunk, offset: int, source: str) -> bytes:
    """R1211: a chunk's content, refused before allocation when it claims more than the limit."""
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise InputError(f"corrupt: chunk at byte {offset} claims {size} uncompressed bytes, more than the "
                         f"limit of {MAX_CHUNK_BYTES} (a decompression bomb?)", source=source)
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
        try:
            declared = zstandard.frame_content_size(chunk.data)
            if declared >= 0 and declared != size:
                raise InputError(f"corrupt: chunk at byte {offset} holds a zstd frame of {declared} bytes but "
                                 f"declares {size}", source=source)
            reader = zstandard.ZstdDecompressor(max_window_size=2**27).stream_reader(chunk.data)
            parts, got = [], 0
            while got <= size:
                part = reader.read(size + 1 - got)
                if not part:
                    break
                parts.append(part)
                got += len(part)
            data = b"".join(parts)
        except zstandard.ZstdError as err:
            raise InputError(f"corrupt: chunk at byte {offset} does not decompress "
                             f"({' '.join(str(err).split())[:80]})", source=source) from None
    else:
        raise InputError(f"chunk at byte {offset} uses compression {chunk.compression!r:.20}; ostlab traces "
                         "use zstd", source=source)
    if len(data) != size:
        raise InputError(f"corrupt: chunk at byte {offset} decompresses to {len(data)} bytes, not the declared "
                         f"{size}", source=source)
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise InputError(f"corrupt: CRC mismatch in chunk at byte {offset}", source=source)
    return data


def _iter_framed(buf: bytes, base: int, source: str) -> Iterator[tuple[int, int, bytes]]:
    """The records inside a decompressed chunk: (opcode, offset, body); a bad length is corruption."""
    pos, end = 0, len(buf)
    while pos < end:
        if end - pos < 9:
            raise InputError(f"corrupt: chunk at byte {base} ends inside a record header", source=source)
        opcode, length = struct.unpack_from("<BQ", buf, pos)
        if length > end - pos - 9:
            raise InputError(f"corrupt: record in chunk at byte {base} claims {length} bytes, more than the "
                             "chunk holds", source=source)
        yield opcode, pos, buf[pos + 9:pos + 9 + length]
        pos += 9 + length


class TraceReader:
    """R1210, R1269: an open ``ostlab-trace/1`` or ``/2`` file: its run configuration, scenario, summary and events.

    Use :func:`open_trace` to make one.  Attributes: ``path``, ``run_config`` (dict),
    ``scenario_json`` (dict), ``keyframe_interval`` (int), ``complete`` (whether the footer and
    summary section are present), ``truncated_after`` (None for a complete trace, else the last
    step whose events are all present, R1212) and ``summary`` (the run's summary record or None).
    """

    def __init__(self, path: str):
        self.path = str(path)
        self._fh = open_input_file(self.path)  # R028: a regular file, never a FIFO or device
        self._size = os.fstat(self._fh.fileno()).st_size
        try:
            self._open()
        except BaseException:
            self._fh.close()
            raise

    # -- helpers ---------------------------------------------------------------------------
    def _fail(self, message: str) -> InputError:
        return InputError(message, source=self.path)

    def _read_at(self, offset: int, n: int) -> bytes:
        self._fh.seek(offset)
        data = self._fh.read(n)
        if len(data) != n:
            raise _Truncated()
        return data

    def _record_at(self, fh, offset: int, limit: int = MAX_RECORD_BYTES) -> tuple[int, bytes, int]:
        """The record starting at ``offset``: (opcode, body, next offset); sizes checked first (R1211)."""
        fh.seek(offset)
        head = fh.read(9)
        if len(head) < 9:
            raise _Truncated()
        opcode, length = struct.unpack("<BQ", head)
        if length > limit:
            name = RECORD_NAMES.get(opcode, f"opcode 0x{opcode:02x}")
            raise self._fail(f"corrupt: {name} record at byte {offset} claims {length} bytes, more than the "
                             f"limit of {limit}")
        if length > self._size - offset - 9:
            raise _Truncated()
        body = fh.read(length)
        if len(body) != length:
            raise _Truncated()
        return opcode, body, offset + 9 + length

    # -- opening ---------------------------------------------------------------------------
    def _open(self) -> None:
        if self._size == 0:
            raise self._fail("is empty (not an MCAP file)")
        try:
            magic = self._read_at(0, 8)
        except _Truncated:
            raise self._fail("is not an MCAP file (too short for the magic bytes)") from None
        if magic != MAGIC:
            raise self._fail("is not an MCAP file (bad magic bytes)")
        try:
            opcode, body, pos = self._record_at(self._fh, 8)
        except _Truncated:
            raise self._fail("truncated inside the MCAP header; nothing to read") from None
        if opcode != OP_HEADER:
            raise self._fail("corrupt: the first record is not an MCAP header")
        header, _ = _parse(Header, body, "header", 8, self.path)
        self.version = parse_format_version_for(header.profile, self.path)  # R1269: /1 and /2
        self.format = header.profile
        self.library = header.library
        self.complete = False
        self._footer: Footer | None = None
        self._read_footer()
        self._channels_summary: dict[int, _ChannelInfo] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._statistics: Statistics | None = None
        if self.complete:
            self._read_summary_section()
        self.run_config, self.scenario_json, self.keyframe_interval, self._data_start = self._read_preamble(pos)
        self._world = get_run_world(self.scenario_json, self.run_config)  # R1236: what records are checked against
        self._scan: dict | None = None
        self._summary_loaded = False
        self._summary: dict | None = None

    def _read_footer(self) -> None:
        """R1207: a complete trace ends with a footer and the magic; otherwise it is truncated (R1212)."""
        if self._size < 8 + 9 + FOOTER_BYTES + 8:
            return
        tail = self._read_at(self._size - 8 - FOOTER_BYTES, FOOTER_BYTES + 8)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            return
        (length,) = struct.unpack_from("<Q", tail, 1)
        if length != 20:
            raise self._fail("corrupt: the footer record has a wrong length")
        footer, _ = _parse(Footer, tail[9:FOOTER_BYTES], "footer", self._size - 8 - FOOTER_BYTES, self.path)
        footer_pos = self._size - 8 - FOOTER_BYTES
        if footer.summary_start and not (8 < footer.summary_start <= footer_pos):
            raise self._fail("corrupt: the footer points outside the file")
        self._footer = footer
        self.complete = True

    def _read_summary_section(self) -> None:
        """R1207: the summary section: CRC-checked, then its statistics, indexes and channels."""
        footer = self._footer
        footer_pos = self._size - 8 - FOOTER_BYTES
        if not footer.summary_start:
            raise self._fail("corrupt: the trace has a footer but no summary section")
        n = footer_pos - footer.summary_start
        if n > MAX_SUMMARY_BYTES:
            raise self._fail(f"corrupt: the summary section claims {n} bytes, more than the limit of "
                             f"{MAX_SUMMARY_BYTES}")
        section = self._read_at(footer.summary_start, n)
        if footer.summary_crc:
            tail = self._read_at(footer_pos, 9 + 16)
            if zlib.crc32(section + tail) != footer.summary_crc:
                raise self._fail("corrupt: CRC mismatch in the summary section")
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for opcode, off, body in _iter_framed(section, footer.summary_start, self.path):
            at = footer.summary_start + off
            if opcode == OP_SCHEMA:
                s, _ = _parse(Schema, body, "schema", at, self.path)
                schemas[s.id] = s
            elif opcode == OP_CHANNEL:
                c, _ = _parse(Channel, body, "channel", at, self.path)
                channels[c.id] = c
            elif opcode == OP_CHUNK_INDEX:
                self._chunk_indexes.append(_parse(ChunkIndex, body, "chunk index", at, self.path)[0])
            elif opcode == OP_METADATA_INDEX:
                self._metadata_indexes.append(_parse(MetadataIndex, body, "metadata index", at, self.path)[0])
            elif opcode == OP_STATISTICS:
                self._statistics = _parse(Statistics, body, "statistics", at, self.path)[0]
        for s in schemas.values():
            self._check_schema(s, at=footer.summary_start)
        for c in channels.values():
            self._channels_summary[c.id] = self._check_channel(c, schemas, at=footer.summary_start)

    def _read_preamble(self, pos: int) -> tuple[dict, dict, int, int]:
        """R1205: the run metadata and the scenario attachment, which come before the first chunk."""
        run_meta: dict | None = None
        scenario: dict | None = None
        while run_meta is None or scenario is None:
            try:
                opcode, body, nxt = self._record_at(self._fh, pos)
            except _Truncated:
                if self.complete:
                    raise self._fail(f"corrupt: record at byte {pos} runs past the end of the file") from None
                raise self._fail("truncated before the run configuration and scenario; nothing to read") from None
            if opcode == OP_METADATA:
                m, _ = _parse(Metadata, body, "metadata", pos, self.path)
                if m.name == RUN_METADATA:
                    run_meta = m.metadata
            elif opcode == OP_ATTACHMENT:
                a, used = _parse(Attachment, body, "attachment", pos, self.path)
                (crc,) = struct.unpack_from("<I", body, used - 4)
                if crc and zlib.crc32(body[:used - 4]) != crc:
                    raise self._fail(f"corrupt: CRC mismatch in attachment {a.name!r:.40}")
                if a.name == SCENARIO_ATTACHMENT:
                    scenario = self._decode_json(a.data, f"attachment {SCENARIO_ATTACHMENT}")
            elif opcode in (OP_CHUNK, OP_MESSAGE, OP_DATA_END):
                missing = "ostlab.run metadata" if run_meta is None else "scenario.json attachment"
                raise self._fail(f"not an ostlab trace: no {missing} before the first messages")
            pos = nxt
        fmt = run_meta.get("format")
        if fmt != self.format:
            raise self._fail(f"corrupt: run metadata says format {fmt!r:.40} but the header says {self.format!r}")
        text = run_meta.get("run_config", "")
        crc = run_meta.get("run_config_crc32")
        if crc is not None and f"{zlib.crc32(text.encode('utf-8')):08x}" != crc:
            raise self._fail("corrupt: CRC mismatch in the run configuration")
        config = self._decode_json(text.encode("utf-8"), "run configuration")
        if not isinstance(config, dict) or not isinstance(scenario, dict):
            raise self._fail("corrupt: the run configuration and the scenario must be JSON objects")
        try:
            interval = int(run_meta.get("keyframe_interval", "0"))
            step_ns = int(run_meta.get("step_ns", str(STEP_NS)))
        except ValueError:
            raise self._fail("corrupt: run metadata keyframe_interval/step_ns are not integers") from None
        if step_ns != STEP_NS:
            raise self._fail(f"trace uses {step_ns} ns per step; {self.format} fixes {STEP_NS}")
        return config, scenario, interval, pos

    def _decode_json(self, data: bytes, what: str) -> Any:
        try:
            return parse_json_text(data)
        except InputError as err:  # R020
            raise self._fail(f"corrupt: {what} is not valid JSON ({err.reason})") from None

    def _check_schema(self, s: Schema, at: int) -> None:
        """R1204: a schema is ours when its name, encoding and $id are those of spec/schemas."""
        expected = {get_schema_name(t): t for t in READ_TOPICS}
        topic = expected.get(s.name)
        if topic is None or s.encoding != "jsonschema":
            raise self._fail(f"foreign schema {s.name!r:.60} (encoding {s.encoding!r:.20}); not an "
                             f"{self.format} schema")
        try:
            doc = json.loads(s.data)
            mark = doc.get("$id") or doc.get("title")
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError, RecursionError):
            mark = None
        if mark != get_schema_id(topic):
            raise self._fail(f"foreign schema: {s.name!r} is not the {self.format} schema of that name")

    def _check_channel(self, c: Channel, schemas: dict[int, Schema], at: int) -> _ChannelInfo:
        """R1204: a channel is ours when its topic, JSON encoding and schema match."""
        if c.topic not in READ_TOPICS:
            raise self._fail(f"foreign channel {c.topic!r:.60}; not an {self.format} channel")
        s = schemas.get(c.schema_id)
        if c.message_encoding != "json" or s is None or s.name != get_schema_name(c.topic):
            raise self._fail(f"channel {c.topic!r} has encoding {c.message_encoding!r:.20} or a schema that is "
                             "not ours")
        return _ChannelInfo(c.topic, s.name)

    # -- streaming -------------------------------------------------------------------------
    def _iter_raw(self, start: int | None = None, on_end: Callable[[str, int], None] | None = None
                  ) -> Iterator[tuple[str, int, bytes]]:
        """R1210: every message (topic, log_time, data) in file order; stops at truncation (R1212)."""
        from_start = start is None
        pos = self._data_start if from_start else start
        crc = None
        schemas: dict[int, Schema] = {}
        channels: dict[int, _ChannelInfo] = {} if from_start else dict(self._channels_summary)
        last_time = 0
        with open_input_file(self.path) as fh:
            if from_start:
                fh.seek(0)
                crc = zlib.crc32(fh.read(self._data_start))
            while True:
                try:
                    opcode, body, nxt = self._record_at(fh, pos)
                except _Truncated:
                    if self.complete:
                        raise self._fail(f"corrupt: record at byte {pos} runs past the end of the file") from None
                    if on_end:
                        on_end("truncated", pos)
                    return
                if opcode == OP_DATA_END:
                    if from_start:
                        d, _ = _parse(DataEnd, body, "data end", pos, self.path)
                        if d.data_section_crc and d.data_section_crc != crc:
                            raise self._fail("corrupt: CRC mismatch in the data section")
                    if on_end:
                        on_end("end", pos)
                    return
                if crc is not None:
                    fh.seek(pos)
                    crc = zlib.crc32(fh.read(9), crc)
                    crc = zlib.crc32(body, crc)
                if opcode == OP_CHUNK:
                    chunk, _ = _parse(Chunk, body, "chunk", pos, self.path)
                    data = _decompress(chunk, pos, self.path)
                    records = ((op, pos, b) for op, _, b in _iter_framed(data, pos, self.path))
                elif opcode in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                    records = iter(((opcode, pos, body),))
                elif opcode in (OP_MESSAGE_INDEX, OP_METADATA, OP_ATTACHMENT) or opcode >= 0x80:
                    records = iter(())
                else:
                    name = RECORD_NAMES.get(opcode, f"unknown opcode 0x{opcode:02x}")
                    raise self._fail(f"corrupt: unexpected {name} record at byte {pos} in the data section")
                for op, at, rec in records:
                    if op == OP_MESSAGE:
                        if len(rec) < 22:
                            raise self._fail(f"corrupt: malformed message record in chunk at byte {at}")
                        cid, _seq, log_time = struct.unpack_from("<HIQ", rec, 0)
                        info = channels.get(cid)
                        if info is None:
                            raise self._fail(f"corrupt: message on undeclared channel {cid} at byte {at}")
                        if log_time < last_time:
                            raise self._fail(f"corrupt: messages out of log order at byte {at}")
                        last_time = log_time
                        yield info.topic, log_time, rec[22:]
                    elif op == OP_SCHEMA:
                        s, _ = _parse(Schema, rec, "schema", at, self.path)
                        self._check_schema(s, at)
                        schemas[s.id] = s
                    elif op == OP_CHANNEL:
                        c, _ = _parse(Channel, rec, "channel", at, self.path)
                        channels[c.id] = self._check_channel(c, schemas, at)
                    elif op < 0x80:
                        name = RECORD_NAMES.get(op, f"unknown opcode 0x{op:02x}")
                        raise self._fail(f"corrupt: unexpected {name} record inside the chunk at byte {at}")
                pos = nxt

    def _ensure_scan(self) -> dict:
        """R1212: one streaming pass (no JSON decoding) for what a truncated file's index would say."""
        if self._scan is None:
            counts: dict[str, int] = {}
            last_step = None
            summary_data = None
            ended = {}
            for topic, log_time, data in self._iter_raw(on_end=lambda how, pos: ended.update(how=how)):
                counts[topic] = counts.get(topic, 0) + 1
                last_step = log_time // STEP_NS
                if topic == TOPIC_SUMMARY:
                    summary_data = data
            summary = self._decode_json(summary_data, "summary message") if summary_data is not None else None
            if summary is not None:
                check_record(summary, TOPIC_SUMMARY, last_step, self.path, self._world)  # R1234, R1236
            if summary is not None:
                after = last_step
            elif last_step is None:
                after = -1
            else:
                after = last_step - 1
            self._scan = {"counts": counts, "truncated_after": after, "summary": summary, "how": ended.get("how")}
        return self._scan

    @property
    def truncated_after(self) -> int | None:
        """R1212: None for a complete trace; else the last step of which a later step's event (or the
        summary) was read, i.e. the last step whose events are all present (-1: not even step 0)."""
        if self.complete:
            return None
        return self._ensure_scan()["truncated_after"]

    @property
    def summary(self) -> dict | None:
        """R1207: the run's summary record (from the ``ostlab.summary`` metadata, or the summary event)."""
        if not self._summary_loaded:
            self._summary_loaded = True
            if self.complete:
                for idx in self._metadata_indexes:
                    if idx.name == SUMMARY_METADATA:
                        try:
                            opcode, body, _ = self._record_at(self._fh, idx.offset)
                        except _Truncated:
                            raise self._fail("corrupt: the summary metadata index points past the end") from None
                        if opcode != OP_METADATA:
                            raise self._fail("corrupt: the summary metadata index points at another record")
                        m, _ = _parse(Metadata, body, "metadata", idx.offset, self.path)
                        self._summary = self._decode_json(m.metadata.get("summary", "").encode(), "summary")
                        check_record(self._summary, TOPIC_SUMMARY, None, f"{self.path}: ostlab.summary metadata",
                                     self._world)
            else:
                self._summary = self._ensure_scan()["summary"]
        return self._summary

    def channel_counts(self) -> dict[str, int]:
        """R1207: messages per channel (all channels, Foxglove ones included), from the statistics."""
        if self.complete and self._statistics is not None:
            return {info.topic: self._statistics.channel_message_counts.get(cid, 0)
                    for cid, info in sorted(self._channels_summary.items())
                    if self._statistics.channel_message_counts.get(cid, 0)}
        return dict(self._ensure_scan()["counts"])

    def _start_offset(self, step: int) -> int | None:
        """R1214: the offset of the first chunk that may hold messages of ``step`` or later (complete traces)."""
        if not self.complete or not self._chunk_indexes or step <= 0:
            return None
        t = step * STEP_NS
        best = None
        for idx in sorted(self._chunk_indexes, key=lambda i: i.chunk_start_offset):
            if idx.message_end_time >= t:
                best = idx.chunk_start_offset
                break
        return best

    def events(self, topics: tuple[str, ...] | None = None, *, from_step: int = 0
               ) -> Iterator[tuple[str, int, dict]]:
        """R1210: ``(topic, step, record)`` of the event channels in log order, from ``from_step`` on.

        A truncated trace yields only the events of steps up to :attr:`truncated_after` (R1212).
        """
        for topic, step, data in self.raw_events(topics, from_step=from_step):
            yield topic, step, self.decode(data, topic, step)

    def raw_events(self, topics: tuple[str, ...] | None = None, *, from_step: int = 0
                   ) -> Iterator[tuple[str, int, bytes]]:
        """R1210: as :meth:`events`, with each record's JSON bytes undecoded (see :meth:`decode`)."""
        limit = self.truncated_after
        wanted = set(TOPICS if topics is None else topics)
        start = self._start_offset(from_step) if from_step > 0 else None
        if from_step > 0 and start is None and self.complete and self._chunk_indexes:
            return
        lo = from_step * STEP_NS
        for topic, log_time, data in self._iter_raw(start):
            if topic not in wanted or log_time < lo:
                continue
            step = log_time // STEP_NS
            if limit is not None and step > limit:
                return
            yield topic, step, data

    def decode(self, data: bytes, topic: str, step: int) -> Any:
        """R1213, R1234: one message's JSON, checked against its channel's schema; invalid JSON or a record of
        the wrong shape is an input error naming the file, channel, step and field."""
        try:
            record = orjson.loads(data)
        except orjson.JSONDecodeError:
            raise self._fail(f"corrupt: a {topic} message at step {step} is not valid JSON") from None
        check_record(record, topic, step, self.path, self._world)  # R1234, R1236 (traces/records.py): keep this hook
        return record

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "TraceReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parse_format_version_for(profile: str, source: str) -> int:
    """R1201: the trace's format version; a newer one is refused naming both versions."""
    try:
        version = parse_format_version(profile)
    except InputError as err:
        raise err.with_source(source) from None
    if version not in READ_VERSIONS:
        newer = "a newer" if version > max(READ_VERSIONS) else "an older, unsupported"
        known = " and ".join(f"ostlab-trace/{v}" for v in READ_VERSIONS)
        raise InputError(f"written in {newer} trace format ostlab-trace/{version}; this ostlab reads "
                         f"{known}", source=source)
    return version


def get_first_step_cut_error(path: str, what: str) -> InputError:
    """R1233: the one-line refusal of a trace cut before the end of its first step (nothing to ``what``)."""
    return InputError(f"the trace is cut before the end of its first step: nothing to {what} (R1233)", source=path)


def open_trace(path: str) -> TraceReader:
    """R1210: open the trace at ``path`` (checks the format, footer, summary and run metadata).

    Examples
    --------
    >>> open_trace("/nonexistent.mcap")
    Traceback (most recent call last):
    ...
    ostlab.spec.errors.InputError: /nonexistent.mcap: cannot read: No such file or directory
    """
    return TraceReader(path)
