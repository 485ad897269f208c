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


def run_benchmark(name: str, argv: list[str], progress: bool | None = None) -> None:
    """Run benchmark ``name`` with its own arguments; a bar on stderr counts the timed runs (R2215)."""
    from ..progress import make_bar
    from ._util import PROGRESS

    module = importlib.import_module(f"{__name__}.{name}")
    if "-h" in argv or "--help" in argv:
        module.main(argv)  # argparse prints the benchmark's own help and exits 0
        return
    with make_bar(None, f"bench {name} (timed runs)", "run", progress) as bar:
        PROGRESS.append(bar)
        try:
            module.main(argv)
        finally:
            PROGRESS.remove(bar)
