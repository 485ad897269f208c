"""Wiring a run together: scenario + protocol options + engine + (optional) trace recording.

This is the one place the root package connects ``refimpl`` (which emits events) to ``traces``
(which records them).  Keeping it here keeps ``refimpl`` free of file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .refimpl.engine import RunOptions, RunResult, run_scenario
from .refimpl.fastengine import run_scenario_fast
from .spec.events import EventSink
from .spec.scenario import Scenario

__all__ = ["RunRequest", "execute_run", "ENGINES"]

#: Engines by name (R1906): the reference step engine and the event-driven fast engine.
ENGINES: dict[str, Any] = {"step": run_scenario, "fast": run_scenario_fast}


@dataclass(frozen=True)
class RunRequest:
    """Everything that determines a run's outcome (and so its trace, byte for byte)."""

    scenario: Scenario
    options: RunOptions = RunOptions()
    engine: str = "step"


def execute_run(request: RunRequest, sink: EventSink | None = None) -> RunResult:
    """Run ``request`` with its engine, reporting events to ``sink``."""
    try:
        engine = ENGINES[request.engine]
    except KeyError:
        from .spec.errors import InputError

        raise InputError(f"unknown engine {request.engine!r}; known: {', '.join(sorted(ENGINES))}",
                         field="--engine") from None
    return engine(request.scenario, request.options, sink)
