"""Recording a run to an ``ostlab-trace/1`` MCAP file (spec/TRACE.md R1201-R1209).

:class:`TraceWriter` is an :class:`~ostlab.spec.events.EventSink`: give it to an engine and every
event becomes one MCAP message on the channel of its topic.  The file is chunked and zstd
compressed; every finished chunk is written and flushed at once, so a run killed midway leaves a
readable prefix (R1206).  Nothing in the file depends on the clock, the process or the hash seed
(R1209).
"""

from __future__ import annotations

import struct
import zlib
from typing import Any

import orjson
from mcap._chunk_builder import ChunkBuilder
from mcap.records import MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from ..spec.errors import InputError, InterpreterBug
from ..spec.events import TOPIC_FAULT, TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SCHEDULE, TOPIC_SUMMARY, TOPICS
from ..spec.scenario import parse_scenario
from .foxglove import SceneDeriver, get_log_record
from .format import (
    ALL_TOPICS,
    CHUNK_SIZE,
    LIBRARY,
    LOG_TOPIC,
    RUN_METADATA,
    SCENARIO_ATTACHMENT,
    STEP_NS,
    SUMMARY_METADATA,
    TRACE_FORMAT,
    get_schema_bytes,
    get_schema_name,
)

__all__ = ["TraceWriter", "encode_json", "encode_run_metadata"]

_SORTED = orjson.OPT_SORT_KEYS
_dumps = orjson.dumps
#: R1221: messages queued before they are handed to the chunk builder together
_BATCH = 512
#: R1208: the event topics that give a foxglove.Log message (get_log_record), and the summary
_LOGGED = frozenset((TOPIC_OBJECT, TOPIC_FSA, TOPIC_SCHEDULE, TOPIC_FAULT, TOPIC_SUMMARY))
#: R1262: the event topics that change the deriver's live state (the others only advance its step)
_SCENE_EVENTS = frozenset((TOPIC_KEYFRAME, TOPIC_FSA, TOPIC_OBJECT, TOPIC_FAULT, TOPIC_SUMMARY))


def encode_json(value: Any) -> bytes:
    """R1204: the canonical JSON bytes of a message: sorted keys, no spaces (as ``json.dumps(value,
    sort_keys=True, separators=(",", ":"))`` gives for our ASCII records; orjson only for speed)."""
    return orjson.dumps(value, option=_SORTED)


def encode_run_metadata(run_config: dict, keyframe_interval: int) -> dict[str, str]:
    """R1205: the ``ostlab.run`` metadata record: format, run configuration and its CRC-32."""
    text = encode_json(run_config).decode("ascii")
    return {"format": TRACE_FORMAT, "run_config": text, "keyframe_interval": str(keyframe_interval),
            "step_ns": str(STEP_NS), "run_config_crc32": f"{zlib.crc32(text.encode('ascii')):08x}"}


class _FlushingStream:
    """A file wrapper that flushes after every write, so each finished chunk reaches the OS (R1206)."""

    def __init__(self, fh):
        self.fh = fh

    def write(self, data) -> int:
        n = self.fh.write(data)
        self.fh.flush()
        return n

    def tell(self) -> int:
        return self.fh.tell()

    def flush(self) -> None:
        self.fh.flush()


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode 0x05, record length, channel, sequence, log/publish time


class _FastMessageIndex(MessageIndex):
    """A message index record whose ``write`` packs all entries at once (same bytes as the library's)."""

    def write(self, stream) -> None:
        flat = [v for entry in self.records for v in entry]
        stream.write(struct.pack(f"<BQHI{len(flat)}Q", 0x07, 6 + 8 * len(flat), self.channel_id, 8 * len(flat), *flat))


class _FastWriter(Writer):
    """The mcap library's writer with a faster path for one message (the library's is ~30 us per call).

    ``add_message_fast`` writes exactly the bytes ``Writer.add_message`` would (a test compares the
    files); if the library's internals ever change shape it falls back to ``add_message``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        try:
            self._stats = self._Writer__statistics
            self._cb = self._Writer__chunk_builder
            self._limit = self._Writer__chunk_size
            self._finalize = self._Writer__finalize_chunk
            self._buf = self._cb.record_writer._buffer
            self._fast = type(self._cb) is ChunkBuilder and hasattr(self._buf, "tell")
        except AttributeError:  # pragma: no cover - a future mcap
            self._fast = False

    def add_messages_fast(self, batch: list[tuple[int, int, bytes, int]]) -> None:
        """R1221: ``add_message_fast`` for each ``(channel, log time, data, sequence)`` of ``batch``, in order
        (the same bytes: the same statistics, indices and chunk boundaries), with the lookups done once."""
        if not self._fast:
            for channel_id, log_time, data, sequence in batch:
                self.add_message(channel_id, log_time, data, log_time, sequence)
            return
        stats, cb, limit = self._stats, self._cb, self._limit
        counts, indices = stats.channel_message_counts, cb.message_indices
        head = _MESSAGE_HEAD.pack
        buf = cb.record_writer._buffer
        write, tell = buf.write, buf.tell
        for channel_id, log_time, data, sequence in batch:
            if stats.message_count == 0 or log_time < stats.message_start_time:
                stats.message_start_time = log_time
            if log_time > stats.message_end_time:
                stats.message_end_time = log_time
            counts[channel_id] += 1
            stats.message_count += 1
            if cb.num_messages == 0 or log_time < cb.message_start_time:
                cb.message_start_time = log_time
            if log_time > cb.message_end_time:
                cb.message_end_time = log_time
            index = indices.get(channel_id)
            if not index:
                index = indices[channel_id] = _FastMessageIndex(channel_id=channel_id, records=[])
            offset = tell()
            index.records.append((log_time, offset))
            cb.num_messages += 1
            write(head(5, 22 + len(data), channel_id, sequence, log_time, log_time))
            write(data)
            if offset + 31 + len(data) > limit:
                self._finalize()
                indices = cb.message_indices
                buf = cb.record_writer._buffer
                write, tell = buf.write, buf.tell

    def add_message_fast(self, channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        if not self._fast:
            self.add_message(channel_id, log_time, data, log_time, sequence)
            return
        stats, cb = self._stats, self._cb
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        if cb.num_messages == 0 or log_time < cb.message_start_time:
            cb.message_start_time = log_time
        if log_time > cb.message_end_time:
            cb.message_end_time = log_time
        buf = cb.record_writer._buffer
        index = cb.message_indices.get(channel_id)
        if not index:
            index = cb.message_indices[channel_id] = _FastMessageIndex(channel_id=channel_id, records=[])
        index.records.append((log_time, buf.tell()))
        cb.num_messages += 1
        buf.write(_MESSAGE_HEAD.pack(5, 22 + len(data), channel_id, sequence, log_time, log_time))
        buf.write(data)
        if buf.tell() > self._limit:
            self._finalize()


class TraceWriter:
    """R1201-R1209: an EventSink that records every event of a run to an MCAP file at ``path``.

    Parameters
    ----------
    path : str
        Where to write the trace (overwritten), or its name when ``stream`` is given.
    run_config : dict
        Everything needed to re-run (R1205); stored as JSON in the ``ostlab.run`` metadata record.
    scenario_json : dict
        The scenario (``ostlab-scenario/1``); stored as the ``scenario.json`` attachment.
    keyframe_interval : int
        The engine's keyframe interval K (recorded so readers know where keyframes are).
    chunk_size : int
        Bytes of uncompressed messages per chunk (R1206).
    stream : binary file, optional
        Write here instead of opening ``path`` (the caller opens and closes it, e.g. atomically, R2203).

    Examples
    --------
    >>> import os, tempfile
    >>> from ostlab.spec.scenario import generate_scenario, scenario_to_json
    >>> from ostlab.spec.world import Area
    >>> s = scenario_to_json(generate_scenario(2, 1, seed=0, area=Area(8, 4)))
    >>> path = os.path.join(tempfile.mkdtemp(), "t.mcap")
    >>> with TraceWriter(path, run_config={"protocol": "ccp"}, scenario_json=s, keyframe_interval=10) as w:
    ...     w.emit("fsa", 0, {"step": 0, "agent": 0, "module": "search", "from": "A", "event": "e", "to": "B"})
    >>> open(path, "rb").read(8)
    b'\\x89MCAP0\\r\\n'
    """

    def __init__(self, path: str, *, run_config: dict, scenario_json: dict, keyframe_interval: int,
                 chunk_size: int = CHUNK_SIZE, stream: Any = None):
        self.path = str(path)
        self._owns = stream is None
        if stream is not None:
            self._fh = stream
        else:
            try:
                self._fh = open(self.path, "wb")
            except OSError as err:
                raise InputError(f"cannot write trace: {err.strerror or err}", source=self.path) from None
        self._writer = _FastWriter(_FlushingStream(self._fh), chunk_size=chunk_size, compression=CompressionType.ZSTD,
                              index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile=TRACE_FORMAT, library=LIBRARY)
        self._writer.add_metadata(RUN_METADATA, encode_run_metadata(run_config, keyframe_interval))
        self._writer.add_attachment(create_time=0, log_time=0, name=SCENARIO_ATTACHMENT,
                                    media_type="application/json", data=encode_json(scenario_json))
        self._channels: dict[str, int] = {}
        for topic in ALL_TOPICS:
            schema_id = self._writer.register_schema(get_schema_name(topic), "jsonschema", get_schema_bytes(topic))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id, {})
        self._scene = SceneDeriver(parse_scenario(scenario_json), run_config, scenario_json)
        self._event_channels = {t: c for t, c in self._channels.items() if t in TOPICS}
        self._batch: list[tuple[int, int, bytes, int]] = []
        self._sequence = 0
        self._flushed = 0
        self._summary: dict | None = None
        self._closed = False
        self._log_channel = self._channels[LOG_TOPIC]

    @property
    def messages(self) -> int:
        """How many messages were written or queued so far."""
        return self._flushed + len(self._batch)

    # -- the EventSink protocol ----------------------------------------------------------
    def emit(self, topic: str, step: int, record: dict) -> None:
        """R1204: one event becomes one message on its topic's channel, at log time ``step * STEP_NS``."""
        channel = self._event_channels.get(topic)
        if channel is None or self._closed:
            if self._closed:
                raise InterpreterBug(f"event {topic} emitted after the trace {self.path} was closed")
            raise InterpreterBug(f"no trace channel for event topic {topic!r}")
        scene = self._scene
        # R1260-R1262: the pictures of the steps up to this one come first (log times never decrease);
        # an event the live state ignores, in the step the deriver is at, gives none (R1262)
        if step > scene.at or topic in _SCENE_EVENTS:
            derived = scene.process(topic, step, record)
            if topic == TOPIC_SUMMARY:
                derived += scene.finish(step)
            for t, s, message in derived:  # (scene pictures come as canonical JSON bytes already)
                self._add(self._channels[t], s, message if isinstance(message, bytes) else encode_json(message))
        batch, seq, at = self._batch, self._sequence, step * STEP_NS
        batch.append((channel, at, _dumps(record, option=_SORTED), seq))
        seq = (seq + 1) & 0xFFFFFFFF
        if topic in _LOGGED:
            log = get_log_record(topic, step, record)
            if log is not None:
                batch.append((self._log_channel, at, _dumps(log, option=_SORTED), seq))
                seq = (seq + 1) & 0xFFFFFFFF
            if topic == TOPIC_SUMMARY:
                self._summary = record
        self._sequence = seq
        if len(batch) >= _BATCH:
            self._flush_batch()

    def _add(self, channel: int, step: int, data: bytes) -> None:
        """R1221: queue one message; queued messages reach the chunk builder in order, a batch at a time."""
        self._batch.append((channel, step * STEP_NS, data, self._sequence))
        self._sequence = (self._sequence + 1) & 0xFFFFFFFF
        if len(self._batch) >= _BATCH:
            self._flush_batch()

    def _flush_batch(self) -> None:
        if self._batch:
            batch, self._batch = self._batch, []
            self._flushed += len(batch)
            self._writer.add_messages_fast(batch)

    # -- finishing -----------------------------------------------------------------------
    def close(self) -> None:
        """R1207: close the last chunk, add the summary metadata, write the summary section and footer."""
        if self._closed:
            return
        self._closed = True
        try:
            self._flush_batch()
            self._writer.flush()
            if self._summary is not None:
                self._writer.add_metadata(SUMMARY_METADATA, {"summary": encode_json(self._summary).decode("ascii")})
            self._writer.finish()
        finally:
            if self._owns:
                self._fh.close()

    def abort(self) -> None:
        """Stop recording without a summary section (the file stays a readable truncated prefix)."""
        if not self._closed:
            self._closed = True
            try:
                self._flush_batch()
                self._writer.flush()
            finally:
                if self._owns:
                    self._fh.close()

    def __enter__(self) -> "TraceWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
