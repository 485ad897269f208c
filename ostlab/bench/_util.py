"""Shared helpers for benchmarks: timing with repeats and a figures table."""

from __future__ import annotations

import time
import tracemalloc
from typing import Any, Callable

__all__ = ["measure", "print_table"]


def measure(fn: Callable[[], Any], repeat: int = 3, memory: bool = False,
            clock: Callable[[], float] = time.perf_counter) -> dict:
    """Run ``fn`` ``repeat`` times; return the best and median time (s) by ``clock`` (wall unless
    told: ``time.process_time`` gives CPU time, steadier on a shared machine), and peak memory (MiB)."""
    times, peak, result = [], None, None
    for _ in range(repeat):
        t0 = clock()
        result = fn()
        times.append(clock() - t0)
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
