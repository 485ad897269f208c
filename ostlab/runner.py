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

__all__ = ["RunRequest", "execute_run", "ENGINES", "is_long_run", "get_progress_bar", "paused_gc"]

#: Engines by name (R1906): the reference step engine and the event-driven fast engine.
ENGINES: dict[str, Any] = {"step": run_scenario, "fast": run_scenario_fast}


@dataclass(frozen=True)
class RunRequest:
    """Everything that determines a run's outcome (and so its trace, byte for byte)."""

    scenario: Scenario
    options: RunOptions = RunOptions()
    engine: str = "step"


def execute_run(request: RunRequest, sink: EventSink | None = None, progress: bool = False) -> RunResult:
    """Run ``request`` with its engine, reporting events to ``sink``; ``progress`` shows a bar on stderr (R1955)."""
    try:
        engine = ENGINES[request.engine]
    except KeyError:
        from .spec.errors import InputError

        raise InputError(f"unknown engine {request.engine!r}; known: {', '.join(sorted(ENGINES))}",
                         field="--engine") from None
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
