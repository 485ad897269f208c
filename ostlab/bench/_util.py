"""Shared helpers for benchmarks: timing with repeats and a figures table."""

from __future__ import annotations

import argparse
import time
import tracemalloc
from typing import Any, Callable

from ..spec.errors import InputError

__all__ = ["BenchParser", "measure", "print_table", "PROGRESS"]

#: R2215: the bar ``ostlab bench`` shows on stderr; :func:`measure` advances it once per timed call.
PROGRESS: list = []


class BenchParser(argparse.ArgumentParser):
    """A benchmark's own options (R2213): its own ``--help``; a bad option is one line and exit 2.

    Every integer option is a count (at least 1), except ``--seed`` (at least 0).
    """

    def error(self, message: str):  # noqa: D102 - argparse's hook
        raise InputError(" ".join(message.split()), field=self.prog)

    def parse_args(self, args=None, namespace=None):  # noqa: D102
        out = super().parse_args(args, namespace)
        for action in self._actions:
            value = getattr(out, action.dest, None)
            if action.type is int and isinstance(value, int):
                least = 0 if action.dest == "seed" else 1
                if value < least:
                    self.error(f"{'/'.join(action.option_strings)} must be at least {least}, got {value}")
        return out


def measure(fn: Callable[[], Any], repeat: int = 3, memory: bool = False,
            clock: Callable[[], float] = time.perf_counter) -> dict:
    """Run ``fn`` ``repeat`` times; return the best and median time (s) by ``clock`` (wall unless
    told: ``time.process_time`` gives CPU time, steadier on a shared machine), and peak memory (MiB)."""
    times, peak, result = [], None, None
    for _ in range(repeat):
        t0 = clock()
        result = fn()
        times.append(clock() - t0)
        for bar in PROGRESS:
            bar.update(1)
    if memory:
        tracemalloc.start()
        fn()
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    times.sort()
    return {"best": times[0], "median": times[len(times) // 2], "peak_mib": peak, "result": result}


def print_table(rows: list[dict], columns: list[str]) -> None:
    """Print ``rows`` as an aligned text table with the given columns."""
    cells = [[str(c) for c in columns]] + [[_fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    for row in cells:
        print("  ".join(v.rjust(w) for v, w in zip(row, widths)))


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1000 else f"{v:.0f}"
    return "-" if v is None else str(v)
