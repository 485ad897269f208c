"""ostlab.traces: record runs to MCAP, replay, diff and view them (imports spec only).

The format is ``ostlab-trace/2`` (``spec/TRACE.md``, rules R1201-R1299; ``/1`` traces are read too).
The names below load on first use (R1950), so a command that only writes a trace does not load the reader or the differ.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the submodule that defines it
_EXPORTS = {
    "DiffReport": "diff", "Divergence": "diff", "diff_traces": "diff",
    "STEP_NS": "format", "TRACE_FORMAT": "format",
    "TraceReader": "reader", "open_trace": "reader",
    "get_state_at": "state", "iter_states": "state",
    "TraceWriter": "writer",
}

__all__ = ["TRACE_FORMAT", "STEP_NS", "TraceWriter", "TraceReader", "open_trace", "diff_traces", "DiffReport",
           "Divergence", "get_state_at", "iter_states"]


def __getattr__(name: str) -> Any:
    """A public name of a submodule, imported when first asked for."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
