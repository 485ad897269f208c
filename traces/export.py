"""``ostlab export foxglove``: a trace with the pictures that play in Foxglove (spec/TRACE.md R1270).

The pictures of R1208 and R1260-R1263 are derived from the events, whatever the trace's version:
the export is an ``ostlab-trace/2`` file with the input's run configuration, scenario and events
(the same decoded events, R1217) and the picture channels with chunk and message indexes, so that
Foxglove seeks in it (R1268).  It is byte-identical to what ``ostlab run --foxglove`` records for
the same run.
"""

from __future__ import annotations

from typing import Any, BinaryIO

from .reader import TraceReader
from .writer import TraceWriter

__all__ = ["export_foxglove", "get_export_path"]


def get_export_path(trace_path: str) -> str:
    """R1270: the default output: ``<trace without .mcap>-foxglove.mcap`` beside the trace.

    >>> get_export_path("ostlab-runs/default-ccp.mcap")
    'ostlab-runs/default-ccp-foxglove.mcap'
    """
    stem = trace_path[:-5] if trace_path.endswith(".mcap") else trace_path
    return stem + "-foxglove.mcap"


def export_foxglove(reader: TraceReader, stream: BinaryIO, *, progress: Any = None) -> int:
    """R1270: write ``reader``'s run with the picture channels to ``stream``; returns the events written.

    A truncated trace gives the export of its readable prefix (R1212), without a summary.
    """
    writer = TraceWriter(reader.path, run_config=reader.run_config, scenario_json=reader.scenario_json,
                         keyframe_interval=reader.keyframe_interval, stream=stream, foxglove=True)
    n = 0
    emit = writer.emit
    with writer:
        for topic, step, record in reader.events():
            emit(topic, step, record)
            n += 1
            if progress is not None and n % 4096 == 0:
                progress(4096)
    return n
