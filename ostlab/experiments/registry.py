"""Task kinds by name (R1920): the one piece :mod:`.sweep` and :mod:`.methods` both need.

It lives apart so that neither of them imports the other at module level (``methods`` registers
its kinds here; ``sweep`` looks them up here after importing ``methods`` once).
"""

from __future__ import annotations

from typing import Callable

__all__ = ["TASK_KINDS", "register_task"]

#: R1920: task kinds by name: ``fn(task) -> result`` (pure, JSON in and out).
TASK_KINDS: dict[str, Callable[[dict], dict]] = {}


def register_task(kind: str) -> Callable:
    """R1920: register ``fn`` as the function computing tasks of ``kind``."""
    def deco(fn: Callable[[dict], dict]) -> Callable[[dict], dict]:
        TASK_KINDS[kind] = fn
        return fn
    return deco
