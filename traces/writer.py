"""Recording a run to an ``ostlab-trace/2`` MCAP file (spec/TRACE.md R1201-R1209, R1266-R1270).

:class:`TraceWriter` is an :class:`~ostlab.spec.events.EventSink`: give it to an engine and every
event becomes one MCAP message on the channel of its topic.  The file is chunked and zstd
compressed by our own MCAP writer (:mod:`.mcapio`, R1267); every finished chunk is written and
flushed at once, so a run killed midway leaves a readable prefix (R1206).  Nothing in the file
depends on the clock, the process or the hash seed (R1209).

A ``/2`` trace records the events only (R1266); ``foxglove=True`` (``ostlab run --foxglove``,
``ostlab export foxglove``) adds the picture channels of R1208 derived in the same pass, and
``version=1`` writes the ``ostlab-trace/1`` file of before (events and pictures), kept for
comparison (``ostlab bench traces``).
"""

from __future__ import annotations

import functools
import zlib
from collections.abc import Sequence
from itertools import compress
from operator import is_, is_not
from typing import Any

import orjson

from ..spec.errors import InputError, InterpreterBug
from ..spec.events import TOPIC_DELIVERED, TOPIC_FAULT, TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SCHEDULE, TOPIC_SUMMARY, TOPICS
from ..spec.scenario import parse_scenario
from .foxglove import SceneDeriver, get_log_record
from .format import (
    ALL_TOPICS,
    CHUNK_SIZE,
    LOG_TOPIC,
    RUN_METADATA,
    SCENARIO_ATTACHMENT,
    STEP_NS,
    SUMMARY_METADATA,
    FORMAT_VERSION,
    READ_VERSIONS,
    get_profile,
    get_schema_bytes,
    get_schema_name,
)
from .mcapio import McapWriter

__all__ = ["TraceWriter", "encode_json", "encode_run_metadata"]

_SORTED = orjson.OPT_SORT_KEYS
_dumps = orjson.dumps
#: R1204, R1282: a record's canonical JSON bytes, as a callable of one argument (for map)
_encode_sorted = functools.partial(orjson.dumps, option=_SORTED)
#: R1208: the event topics that give a foxglove.Log message (get_log_record), and the summary
_LOGGED = frozenset((TOPIC_OBJECT, TOPIC_FSA, TOPIC_SCHEDULE, TOPIC_FAULT, TOPIC_SUMMARY))
#: R1262: the event topics that change the deriver's live state (the others only advance its step)
_SCENE_EVENTS = frozenset((TOPIC_KEYFRAME, TOPIC_FSA, TOPIC_OBJECT, TOPIC_FAULT, TOPIC_SUMMARY))


def encode_json(value: Any) -> bytes:
    """R1204: the canonical JSON bytes of a message: sorted keys, no spaces (as ``json.dumps(value,
    sort_keys=True, separators=(",", ":"))`` gives for our ASCII records; orjson only for speed)."""
    return orjson.dumps(value, option=_SORTED)


def encode_run_metadata(run_config: dict, keyframe_interval: int, profile: str = get_profile(FORMAT_VERSION)
                        ) -> dict[str, str]:
    """R1205: the ``ostlab.run`` metadata record: format, run configuration and its CRC-32."""
    text = encode_json(run_config).decode("ascii")
    return {"format": profile, "run_config": text, "keyframe_interval": str(keyframe_interval),
            "step_ns": str(STEP_NS), "run_config_crc32": f"{zlib.crc32(text.encode('ascii')):08x}"}


class TraceWriter:
    """R1201-R1209, R1266: an EventSink that records every event of a run to an MCAP file at ``path``.

    Parameters
    ----------
    path : str
        Where to write the trace (overwritten), or its name when ``stream`` is given.
    run_config : dict
        Everything needed to re-run (R1205); stored as JSON in the ``ostlab.run`` metadata record
        (its ``format`` is set to the profile written).
    scenario_json : dict
        The scenario (``ostlab-scenario/1``); stored as the ``scenario.json`` attachment.
    keyframe_interval : int
        The engine's keyframe interval K (recorded so readers know where keyframes are).
    chunk_size : int
        Bytes of uncompressed messages per chunk (R1206).
    stream : binary file, optional
        Write here instead of opening ``path`` (the caller opens and closes it, e.g. atomically, R2203).
    foxglove : bool
        R1270: also write the picture channels of R1208, derived in the same pass, and message indexes.
    version : int
        The format version written: 2 (the default), or 1 (R1271: the ``/1`` file of before, with pictures).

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

    #: R1202: the header's library string; None: the profile itself (a test vector patches it, R1870)
    library: str | None = None
    #: R1280: a trace without pictures takes a message's delivered records in one call (else None)
    emit_delivered = None
    #: R1281: a trace without pictures takes an fsa record's fields in one call (else None)
    emit_fsa = None

    def __init__(self, path: str, *, run_config: dict, scenario_json: dict, keyframe_interval: int,
                 chunk_size: int = CHUNK_SIZE, stream: Any = None, foxglove: bool = False,
                 version: int = FORMAT_VERSION):
        if version not in READ_VERSIONS:
            raise ValueError(f"no ostlab-trace/{version} writer; versions {READ_VERSIONS}")
        self.path = str(path)
        self.version = version
        self.pictures = foxglove or version == 1  # R1208: /1 always has them (R1271)
        profile = get_profile(version)
        self._owns = stream is None
        if stream is not None:
            self._fh = stream
        else:
            try:
                self._fh = open(self.path, "wb")
            except OSError as err:
                raise InputError(f"cannot write trace: {err.strerror or err}", source=self.path) from None
        run_config = dict(run_config, format=profile) if "format" in run_config else run_config
        self._writer = McapWriter(self._fh, chunk_size=chunk_size, indexes=self.pictures)
        self._writer.start(profile=profile, library=self.library or profile)
        self._writer.add_metadata(RUN_METADATA, encode_run_metadata(run_config, keyframe_interval, profile))
        self._writer.add_attachment(name=SCENARIO_ATTACHMENT, media_type="application/json",
                                    data=encode_json(scenario_json))
        self._channels: dict[str, int] = {}
        for topic in (ALL_TOPICS if self.pictures else TOPICS):
            schema_id = self._writer.register_schema(get_schema_name(topic), "jsonschema", get_schema_bytes(topic))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id, {})
        self._event_channels = {t: c for t, c in self._channels.items() if t in TOPICS}
        self._summary_channel = self._channels[TOPIC_SUMMARY]
        self._add = self._writer.add_message
        self._summary: dict | None = None
        self._closed = False
        if self.pictures:
            self._scene = SceneDeriver(parse_scenario(scenario_json), run_config, scenario_json)
            self._log_channel = self._channels[LOG_TOPIC]
            self.emit = self._emit_with_pictures  # type: ignore[method-assign]
        else:  # R1280: a message's delivered records in one call, from the message's head bytes
            self._delivered_channel = self._channels[TOPIC_DELIVERED]
            self._add_at = self._writer.add_messages_at
            self._kinds: dict[str, bytes] = {}
            self.emit_delivered = self._emit_delivered  # type: ignore[assignment]
            self._fsa_channel = self._channels[TOPIC_FSA]
            self._fsa_parts: dict[tuple[str, str, str, str], tuple[bytes, bytes]] = {}
            self.emit_fsa = self._emit_fsa  # type: ignore[assignment]
            self._kf_objects: list = []  # R1282: the last keyframe's object entries,
            self._kf_parts: list[bytes] | None = None  # their canonical JSON (None: not kept)
            self._kf_joined = b""  # and those joined

    @property
    def messages(self) -> int:
        """How many messages were written so far (R1221: each goes to the open chunk when emitted)."""
        return self._writer.messages

    def _refuse(self, topic: str) -> InterpreterBug:
        if self._closed:
            return InterpreterBug(f"event {topic} emitted after the trace {self.path} was closed")
        return InterpreterBug(f"no trace channel for event topic {topic!r}")

    # -- the EventSink protocol ----------------------------------------------------------
    def emit(self, topic: str, step: int, record: dict) -> None:
        """R1204: one event becomes one message on its topic's channel, at log time ``step * STEP_NS``
        (R1282: a keyframe by :meth:`_encode_keyframe`; with pictures, :meth:`_emit_with_pictures` instead)."""
        channel = self._event_channels.get(topic)
        if channel is None:
            raise self._refuse(topic)
        self._add(channel, step * STEP_NS, self._encode_keyframe(record) if topic == TOPIC_KEYFRAME
                  else _dumps(record, option=_SORTED))
        if channel == self._summary_channel:
            self._summary = record

    def _encode_keyframe(self, record: dict) -> bytes:
        """R1282: a keyframe's canonical JSON (R1204); the entries of ``objects`` that are the last keyframe's
        (the same dicts, R1272) keep their bytes.  A keyframe sharing fewer than half its entries with the
        last one (the step engine's: new dicts every time) is encoded in one call."""
        objects = record.get("objects")
        if type(objects) is not list or len(record) != 3 or "agents" not in record or "step" not in record:
            return _dumps(record, option=_SORTED)
        last, parts, n = self._kf_objects, self._kf_parts, len(objects)
        self._kf_objects = objects  # (kept alive, so a shared entry is the same dict as before)
        if len(last) != n:
            parts = None
        elif parts is None:
            if 2 * sum(map(is_, objects, last)) >= n:
                parts = list(map(_encode_sorted, objects))
                self._kf_joined = b",".join(parts)
        else:
            fresh = list(compress(range(n), map(is_not, objects, last)))
            if 2 * len(fresh) > n:
                parts = None
            elif fresh:
                for i in fresh:
                    parts[i] = _dumps(objects[i], option=_SORTED)
                self._kf_joined = b",".join(parts)
        self._kf_parts = parts
        if parts is None:
            return _dumps(record, option=_SORTED)
        return b'{"agents":%b,"objects":[%b],"step":%b}' % (_dumps(record["agents"], option=_SORTED),
                                                            self._kf_joined, _dumps(record["step"]))

    def _emit_delivered(self, step: int, msg_id: int, kind: str, sender: int, recipients: Sequence[int]) -> None:
        """R1280: the messages of the records ``{step, id, kind, from, to: r}`` for each ``r`` of ``recipients``,
        in order: each record's canonical JSON (R1204) is the message's head bytes and ``r``."""
        if self._closed:
            raise self._refuse(TOPIC_DELIVERED)
        name = self._kinds.get(kind)
        if name is None:
            name = self._kinds[kind] = _dumps(kind)
        head = b'{"from":%d,"id":%d,"kind":%b,"step":%d,"to":' % (sender, msg_id, name, step)
        self._add_at(self._delivered_channel, step * STEP_NS, [head + b"%d}" % r for r in recipients])

    def _emit_fsa(self, step: int, agent: int, module: str, source: str, event: str, to: str,
                  target: int | None) -> None:
        """R1281: the message of the fsa record ``{step, agent, module, from, event, to}`` (``target`` too for a
        motion record): its canonical JSON (R1204) from the bytes of its row, kept per (module, from, event, to)."""
        if self._closed:
            raise self._refuse(TOPIC_FSA)
        key = (module, source, event, to)
        parts = self._fsa_parts.get(key)
        if parts is None:
            parts = self._fsa_parts[key] = (
                b',"event":%b,"from":%b,"module":%b,"step":' % (_dumps(event), _dumps(source), _dumps(module)),
                b',"to":%b}' % _dumps(to))
        middle, tail = parts
        if module == "motion":  # R1215: the target sorts between step and to
            data = b'{"agent":%d%b%d,"target":%b%b' % (agent, middle, step,
                                                       b"null" if target is None else b"%d" % target, tail)
        else:
            data = b'{"agent":%d%b%d%b' % (agent, middle, step, tail)
        self._add(self._fsa_channel, step * STEP_NS, data)

    def _emit_with_pictures(self, topic: str, step: int, record: dict) -> None:
        """R1204, R1208: as :meth:`emit`, with the derived picture and log messages before and after it."""
        channel = self._event_channels.get(topic)
        if channel is None:
            raise self._refuse(topic)
        scene = self._scene
        # R1260-R1262: the pictures of the steps up to this one come first (log times never decrease);
        # an event the live state ignores, in the step the deriver is at, gives none (R1262)
        if step > scene.at or topic in _SCENE_EVENTS:
            derived = scene.process(topic, step, record)
            if topic == TOPIC_SUMMARY:
                derived += scene.finish(step)
            channels, add = self._channels, self._add
            for t, s, message in derived:  # (scene pictures come as canonical JSON bytes already)
                add(channels[t], s * STEP_NS, message if isinstance(message, bytes) else encode_json(message))
        at = step * STEP_NS
        self._add(channel, at, _dumps(record, option=_SORTED))
        if topic in _LOGGED:
            log = get_log_record(topic, step, record)
            if log is not None:
                self._add(self._log_channel, at, _dumps(log, option=_SORTED))
            if topic == TOPIC_SUMMARY:
                self._summary = record

    # -- finishing -----------------------------------------------------------------------
    def _stop(self) -> None:
        self._closed = True
        self._event_channels = {}

    def close(self) -> None:
        """R1207: close the last chunk, add the summary metadata, write the summary section and footer."""
        if self._closed:
            return
        self._stop()
        try:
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
            self._stop()
            try:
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
