"""ostlab.refimpl: the deterministic reference simulator and baselines, driven by ``ostlab.spec``.

The names below load on first use (R1950: importing ``ostlab.refimpl.fast.coord`` does not load
the engine).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Engine", "RunOptions", "RunResult", "run_scenario"]


def __getattr__(name: str) -> Any:
    """``Engine``, ``RunOptions``, ``RunResult`` and ``run_scenario`` of :mod:`.engine`, imported when asked for."""
    if name in __all__:
        from . import engine

        return getattr(engine, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
