"""Progress on standard error for long work (SPEC.md R2215, R2280): tqdm bars that never touch results.

A bar is shown when ``--progress`` is given and hidden with ``--no-progress``; without either,
``OSTLAB_PROGRESS=1`` or ``0`` decides, else a bar is shown when standard error is a terminal.
It writes to standard error only, so standard output and every file a command writes are
byte-identical with and without it (R004). Every bar of ostlab is made here (R2280).
"""

from __future__ import annotations

import contextlib
import os
import sys
from typing import Any, Callable, Iterator

__all__ = ["is_progress_shown", "make_bar", "progress_option", "get_run_progress", "StepWatcher"]


def is_progress_shown(progress: bool | None) -> bool:
    """R2215: show a bar when asked, else as ``OSTLAB_PROGRESS`` (1 or 0) says, else when stderr is a terminal."""
    if progress is not None:
        return bool(progress)
    env = os.environ.get("OSTLAB_PROGRESS")
    if env in ("0", "1"):
        return env == "1"
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def make_bar(total: int | None, desc: str, unit: str, progress: bool | None = None, *, initial: int = 0,
             leave: bool = False) -> Any:
    """R2215, R2280: a tqdm bar on standard error, disabled unless :func:`is_progress_shown`."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, leave=leave,
                dynamic_ncols=True, disable=not is_progress_shown(progress), mininterval=0.5)


def progress_option(what: str) -> Callable[[Any], Any]:
    """R2215, R2280: the ``--progress/--no-progress`` option of a command, its help naming what is counted."""
    import click

    return click.option("--progress/--no-progress", default=None,
                        help=f"Progress bar on stderr ({what}; default: OSTLAB_PROGRESS=1/0, else when stderr "
                             "is a terminal).")


class StepWatcher:
    """An event sink in front of another (or of none) that advances a bar with the step number."""

    def __init__(self, inner: Any, bar: Any):
        self.inner = inner
        self.bar = bar
        self.last = 0

    def emit(self, topic: str, step: int, record: dict) -> None:
        if step > self.last:
            self.bar.update(step - self.last)
            self.last = step
        if self.inner is not None:
            self.inner.emit(topic, step, record)


@contextlib.contextmanager
def get_run_progress(request: Any, progress: bool | None) -> Iterator[Callable[[Any], Any]]:
    """R2215: a function wrapping a run's sink so the step engine's steps show on a bar (to the step budget)."""
    if request.engine != "step" or not is_progress_shown(progress):
        yield lambda sink: sink
        return
    from .spec.termination import compute_step_budget

    budget = request.options.budget or compute_step_budget(request.scenario)
    bar = make_bar(budget, "run (step engine; bar ends at the step budget)", "step", progress=True)
    try:
        yield lambda sink: StepWatcher(sink, bar)
    finally:
        bar.close()
