"""Wiring a run together: scenario + protocol options + engine + (optional) trace recording.

This is the one place the root package connects ``refimpl`` (which emits events) to ``traces``
(which records them).  Keeping it here keeps ``refimpl`` free of file I/O.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from .refimpl.engine import RunOptions, RunResult, run_scenario
from .refimpl.fast.engine import run_scenario_fast
from .spec.events import EventSink
from .spec.scenario import Scenario

__all__ = ["RunRequest", "execute_run", "ENGINES", "is_long_run", "get_progress_bar", "paused_gc",
           "check_run_memory", "get_memory_limit", "parse_memory_size", "DEFAULT_MEMORY_LIMIT"]

#: Engines by name (R1906): the reference step engine and the event-driven fast engine.
ENGINES: dict[str, Any] = {"step": run_scenario, "fast": run_scenario_fast}


@dataclass(frozen=True)
class RunRequest:
    """Everything that determines a run's outcome (and so its trace, byte for byte)."""

    scenario: Scenario
    options: RunOptions = RunOptions()
    engine: str = "step"


def execute_run(request: RunRequest, sink: EventSink | None = None, progress: bool = False,
                recording: bool = False, max_memory: str | None = None) -> RunResult:
    """Run ``request`` with its engine, reporting events to ``sink``; ``progress`` shows a bar on stderr (R1955).

    Before it starts, a run whose memory need exceeds the limit is refused (R210): ``recording`` says
    whether ``sink`` records a trace, ``max_memory`` is the ``--max-memory`` text (else R210's default).
    """
    try:
        engine = ENGINES[request.engine]
    except KeyError:
        from .spec.errors import InputError

        raise InputError(f"unknown engine {request.engine!r}; known: {', '.join(sorted(ENGINES))}",
                         field="--engine") from None
    check_run_memory(request, recording, get_memory_limit(max_memory))
    with paused_gc():
        if progress and request.engine == "fast":
            with get_progress_bar(request.scenario) as tick:
                result = engine(request.scenario, request.options, sink, progress=tick)
                tick(result.engine)  # the final count
                return result
        return engine(request.scenario, request.options, sink)


@contextmanager
def paused_gc():
    """R1956: Python's cyclic garbage collector is paused during a run and resumed after it.

    The engines' per-step garbage is acyclic (reference counting frees it), so the collector's
    passes over the run's many live records only cost time (a third of a recorded fast run).
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


#: R1955: ``ostlab run`` shows progress by default when N * M is at least this (and stderr is a terminal)
PROGRESS_WORK = 200_000


def is_long_run(scenario: Scenario) -> bool:
    """R1955: a run big enough to deserve a progress bar."""
    return scenario.agents * len(scenario.objects) >= PROGRESS_WORK


@contextmanager
def get_progress_bar(scenario: Scenario):
    """R1955: a tqdm bar on stderr counting the objects delivered, updated with the step reached."""
    from .progress import make_bar

    with make_bar(len(scenario.objects), "ostlab run", "object", True, leave=True) as bar:  # (shown: R1955 decided)
        def tick(engine) -> None:
            bar.set_postfix_str(f"step {engine.step_no}", refresh=False)
            bar.update(sum(o.delivered for o in engine.objects) - bar.n)
        yield tick


#: R210: the memory a run may need unless told otherwise (``--max-memory``, ``OSTLAB_MAX_MEMORY``)
DEFAULT_MEMORY_LIMIT = 2 << 30
MEMORY_LIMIT_ENV = "OSTLAB_MAX_MEMORY"


def parse_memory_size(text: str, field: str = "--max-memory") -> int | None:
    """R210-R211: a memory limit: a size (``spec.validate.parse_size``: 2G, 512MiB, bytes, ...) or
    ``none`` for no limit.

    >>> parse_memory_size("2GiB"), parse_memory_size("512m"), parse_memory_size("none")
    (2147483648, 536870912, None)
    """
    from .spec.validate import parse_size

    if str(text).strip().lower() == "none":
        return None
    return parse_size(text, field)


def get_memory_limit(given: str | None = None) -> int | None:
    """R210: the limit: ``--max-memory``'s text if given, else ``OSTLAB_MAX_MEMORY``, else 2 GiB (None: no limit)."""
    import os

    if given is not None:
        return parse_memory_size(given)
    env = os.environ.get(MEMORY_LIMIT_ENV)
    if env is not None:
        return parse_memory_size(env, field=MEMORY_LIMIT_ENV)
    return DEFAULT_MEMORY_LIMIT


def check_run_memory(request: RunRequest, recording: bool, limit: int | None) -> None:
    """R210, R1995: refuse, before it starts, a run whose memory need exceeds ``limit``, naming the need,
    the limit and what would make the run fit."""
    if limit is None:
        return
    from .refimpl.memory import compute_memory_need, format_bytes
    from .spec.errors import InputError

    s, o = request.scenario, request.options
    need = compute_memory_need(s, o, request.engine, recording)
    if need.total <= limit:
        return
    ways = []
    if request.engine != "fast" and compute_memory_need(s, o, "fast", recording).total <= limit:
        ways.append("the fast engine (--engine fast) runs it within the limit")
    if recording and compute_memory_need(s, o, request.engine, False).total <= limit:
        ways.append("without a trace (--no-trace) it fits")
    ways.append(f"a larger limit: --max-memory SIZE or {MEMORY_LIMIT_ENV}")
    raise InputError(f"this run would need {need.describe()} on the {request.engine} engine"
                     f"{' with a trace' if recording else ''}, more than the limit of {format_bytes(limit)} "
                     f"(R210); {'; '.join(ways)}", field="memory")
