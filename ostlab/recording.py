"""Recording runs to traces and re-running traces (spec/TRACE.md R1205, R1216).

The run configuration stored in a trace is everything :func:`request_from_trace` needs to
rebuild the :class:`~ostlab.runner.RunRequest` (scenario, protocol, options, engine).  It holds
no paths, clock readings or host names, so the same run gives the same bytes anywhere (R1209).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from . import __version__
from .refimpl.engine import RunOptions, RunResult
from .runner import RunRequest, execute_run
from .spec import SPEC_VERSION
from .spec.errors import InputError
from .spec.scenario import parse_scenario, scenario_to_json
from .traces import TRACE_FORMAT, TraceReader, TraceWriter
from .traces.format import SCENARIO_ATTACHMENT

__all__ = ["DEFAULT_TRACE_DIR", "build_run_config", "default_trace_path", "record_run", "request_from_trace"]

#: Where ``ostlab run`` puts traces unless told otherwise (git-ignored).
DEFAULT_TRACE_DIR = "ostlab-runs"


def build_run_config(request: RunRequest) -> dict:
    """R1205: the run configuration a trace stores (enough to re-run; no paths, no clock)."""
    return {
        "format": TRACE_FORMAT,
        "scenario": SCENARIO_ATTACHMENT,
        "protocol": request.options.protocol,
        "options": request.options.to_json(),
        "engine": request.engine,
        "seed": request.scenario.seed,
        "spec_version": SPEC_VERSION,
        "ostlab_version": __version__,
    }


def default_trace_path(scenario_path: str | None, protocol: str, extra: tuple = ()) -> str:
    """R1216, R2209: ``ostlab-runs/<scenario stem, 'stdin' or 'default'>-<protocol>[-<option>...].mcap``.

    >>> default_trace_path(None, "hcp", (("deadlock", "timeout"), ("timeout", 20)))
    'ostlab-runs/default-hcp-timeout-timeout20.mcap'
    """
    stem = "stdin" if scenario_path == "-" else Path(scenario_path).stem if scenario_path else "default"
    parts = [stem, protocol]
    for name, value in sorted(extra):
        parts.append(str(value) if isinstance(value, str) else f"{name.replace('_', '')}{value}")
    return os.path.join(DEFAULT_TRACE_DIR, "-".join(parts) + ".mcap")


def record_run(request: RunRequest, path: str, *, chunk_size: int | None = None, force: bool = False,
               progress: Any = None, fast_progress: bool = False, foxglove: bool = False,
               max_memory: str | None = None) -> RunResult:
    """R1216, R2201-R2204: run ``request`` and record every event to the trace at ``path``, atomically
    (``foxglove``: with the picture channels, R1270).

    A run whose memory need with a trace exceeds the limit is refused before anything is written (R210).
    """
    from .outputs import check_outputs, open_output
    from .runner import check_run_memory, get_memory_limit

    check_run_memory(request, True, get_memory_limit(max_memory))  # R210: before the trace file exists
    check_outputs([path], force=force)  # R2202: before the run, not after it
    parent = os.path.dirname(path)
    if parent:
        try:
            os.makedirs(parent, exist_ok=True)
        except OSError as err:
            raise InputError(f"cannot create the trace folder: {err.strerror or err}", source=path) from None
    kwargs = {"chunk_size": chunk_size} if chunk_size else {}
    with open_output(path, "wb", force=force, checked=True) as fh:
        with TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                         keyframe_interval=request.options.keyframe_interval, stream=fh, foxglove=foxglove,
                         **kwargs) as writer:
            result = execute_run(request, writer if progress is None else progress(writer), progress=fast_progress,
                                 max_memory="none")  # (checked above, with a trace)
    return result


def _faults_from_config(opts: dict, path: str):
    """R2017: the fault schedule recorded with the run options, if any (so faulty runs replay)."""
    if opts.get("faults") is None:
        return None
    from .spec.faults import parse_fault_schedule

    return parse_fault_schedule(opts["faults"], source=f"{path}: run_config.options.faults")


def request_from_trace(reader: TraceReader) -> RunRequest:
    """R1205: the run request a trace was recorded from (its scenario attachment and run config)."""
    cfg = reader.run_config
    try:
        opts = cfg["options"]
        extra = tuple(sorted((str(k), v) for k, v in (opts.get("options") or {}).items()))
        options = RunOptions(protocol=str(opts["protocol"]), keyframe_interval=int(opts["keyframe_interval"]),
                             budget=None if opts.get("budget") is None else int(opts["budget"]), extra=extra,
                             faults=_faults_from_config(opts, reader.path))
        engine = str(cfg["engine"])
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError):
        raise InputError("run configuration lacks protocol/options/engine; cannot re-run", source=reader.path,
                         field="run_config") from None
    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    return RunRequest(scenario, options, engine)
