"""The ``ostlab-trace/2`` format's constants and schemas (spec/TRACE.md, R1201-R1212, R1266-R1270).

Everything a writer and a reader must agree on lives here: the format tag, the library string,
how a step maps to nanoseconds, the channel names, the schema files, and the size limits a
reader enforces before it allocates anything.

>>> get_log_time(3)
300000000
>>> get_step_of_log_time(get_log_time(41895))
41895
>>> parse_format_version("ostlab-trace/1")
1
>>> get_profile(1), get_profile(2)
('ostlab-trace/1', 'ostlab-trace/2')
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import spec as _spec
from ..spec.errors import InputError
from ..spec.events import TOPICS

__all__ = [
    "TRACE_FORMAT",
    "FORMAT_VERSION",
    "READ_VERSIONS",
    "get_profile",
    "LIBRARY",
    "STEP_NS",
    "RUN_METADATA",
    "SUMMARY_METADATA",
    "SCENARIO_ATTACHMENT",
    "AREA_TOPIC",
    "OBJECTS_TOPIC",
    "AGENTS_TOPIC",
    "SCENE_TOPICS",
    "PROGRESS_TOPIC",
    "LEGACY_SCENE_TOPIC",
    "LOG_TOPIC",
    "FOXGLOVE_TOPICS",
    "READ_TOPICS",
    "CHUNK_SIZE",
    "MAX_RECORD_BYTES",
    "MAX_CHUNK_BYTES",
    "MAX_SUMMARY_BYTES",
    "SCHEMA_DIR",
    "get_log_time",
    "get_step_of_log_time",
    "get_schema_name",
    "get_schema_bytes",
    "get_schema_id",
    "parse_format_version",
]

#: R1201, R1266: the format tag written (the MCAP header's profile and the run metadata's format).
TRACE_FORMAT = "ostlab-trace/2"
FORMAT_VERSION = 2
#: R1201, R1269: the versions a reader accepts (``/1`` traces stay first-class).
READ_VERSIONS = (1, 2)

#: R1202 (Choice): the MCAP header's library string names the format, never a library version,
#: so that upgrading ``mcap`` or ostlab does not change the bytes of a trace by itself.
LIBRARY = TRACE_FORMAT

#: R1203: one step is 100 ms of log time (a viewer playing at 1x shows 10 steps per second).
STEP_NS = 100_000_000

#: R1205: the metadata record holding the run configuration (and, at the end, the summary).
RUN_METADATA = "ostlab.run"
SUMMARY_METADATA = "ostlab.summary"
#: R1205: the attachment holding the scenario file.
SCENARIO_ATTACHMENT = "scenario.json"

#: R1208: the channels in Foxglove's well-known schemas.
#: R1260: one topic per picture (each message is its topic's whole picture, for seeking).
AREA_TOPIC = "/foxglove/area"
OBJECTS_TOPIC = "/foxglove/objects"
AGENTS_TOPIC = "/foxglove/agents"
SCENE_TOPICS = (AREA_TOPIC, OBJECTS_TOPIC, AGENTS_TOPIC)
LOG_TOPIC = "/foxglove/log"
#: R1263: the object counts over time, for a plot.
PROGRESS_TOPIC = "/ostlab/progress"
FOXGLOVE_TOPICS = SCENE_TOPICS + (LOG_TOPIC, PROGRESS_TOPIC)
FOXGLOVE_SCHEMAS = {AREA_TOPIC: "foxglove.SceneUpdate", OBJECTS_TOPIC: "foxglove.SceneUpdate",
                    AGENTS_TOPIC: "foxglove.SceneUpdate", LOG_TOPIC: "foxglove.Log",
                    PROGRESS_TOPIC: "ostlab.progress", "/foxglove/scene": "foxglove.SceneUpdate"}
#: R1264: the single scene topic of traces written before R1260 (still read; its messages are skipped).
LEGACY_SCENE_TOPIC = "/foxglove/scene"

#: R1206: a chunk is closed (compressed, written and flushed) once it holds this many bytes.
CHUNK_SIZE = 256 * 1024

#: R1211: limits a reader checks before it allocates: one record outside chunks, one chunk's
#: uncompressed content, the summary section.  Our writer stays far below them.
MAX_RECORD_BYTES = 64 * 2**20
MAX_CHUNK_BYTES = 64 * 2**20
MAX_SUMMARY_BYTES = 64 * 2**20

SCHEMA_DIR = Path(_spec.__file__).resolve().parent / "schemas"

_SCHEMA_CACHE: dict[str, bytes] = {}


def get_log_time(step: int) -> int:
    """R1203: the log time (ns) of every message of ``step``."""
    return step * STEP_NS


def get_step_of_log_time(log_time: int) -> int:
    """R1203: the step a log time belongs to."""
    return log_time // STEP_NS


def get_schema_name(topic: str) -> str:
    """R1204: the schema name of an event topic's channel (``ostlab.<topic>``) or a Foxglove channel."""
    if topic in FOXGLOVE_SCHEMAS:
        return FOXGLOVE_SCHEMAS[topic]
    return f"ostlab.{topic}"


def get_schema_bytes(topic: str) -> bytes:
    """R1204: the JSON Schema registered for ``topic``: the file ``spec/schemas/<name>.json``, verbatim."""
    if topic not in _SCHEMA_CACHE:
        name = FOXGLOVE_SCHEMAS.get(topic, topic)
        _SCHEMA_CACHE[topic] = (SCHEMA_DIR / f"{name}.json").read_bytes()
    return _SCHEMA_CACHE[topic]


def get_schema_id(topic: str) -> str:
    """R1204: the ``$id`` (event channels) or ``title`` (Foxglove channels) that marks a schema as ours."""
    doc = json.loads(get_schema_bytes(topic))
    return doc.get("$id") or doc["title"]


def get_profile(version: int) -> str:
    """R1201: the profile (and library string, R1202) of format version ``version``."""
    return f"ostlab-trace/{version}"


def parse_format_version(tag: str) -> int:
    """R1201: the version number of an ``ostlab-trace/<n>`` tag; anything else is not a trace of ours."""
    prefix = "ostlab-trace/"
    if not isinstance(tag, str) or not tag.startswith(prefix) or not tag[len(prefix):].isdigit():
        raise InputError(f"not an ostlab trace (MCAP profile {tag!r:.60}, expected {TRACE_FORMAT!r})")
    return int(tag[len(prefix):])


#: R1204, R1208: every channel a trace with pictures has (``/1``, a Foxglove export), in registration order;
#: a ``/2`` trace without pictures has the event channels ``TOPICS`` only (R1266).
ALL_TOPICS = tuple(TOPICS) + FOXGLOVE_TOPICS
#: R1264: every channel a reader accepts: ALL_TOPICS and the scene topic of earlier traces.
READ_TOPICS = ALL_TOPICS + (LEGACY_SCENE_TOPIC,)
