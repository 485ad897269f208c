"""Benchmarks: ``ostlab bench NAME`` runs ``ostlab/bench/NAME.py``'s ``main(argv)``.

Each benchmark prints its figures and the ratios to their targets, measured side by side in one
run (speed targets are shown here, never asserted in timed tests).
"""

from __future__ import annotations

import importlib
import pkgutil

__all__ = ["list_benchmarks", "run_benchmark"]


def list_benchmarks() -> list[str]:
    """The names of the benchmark modules in this package, sorted."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def run_benchmark(name: str, argv: list[str]) -> None:
    """Run benchmark ``name`` with its own arguments."""
    importlib.import_module(f"{__name__}.{name}").main(argv)
