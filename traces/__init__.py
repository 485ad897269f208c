"""ostlab.traces: record runs to MCAP, replay, diff and view them (imports spec only).

The format is ``ostlab-trace/1`` (``spec/TRACE.md``, rules R1201-R1299).
"""

from .diff import DiffReport, Divergence, diff_traces
from .format import STEP_NS, TRACE_FORMAT
from .reader import TraceReader, open_trace
from .state import get_state_at, iter_states
from .writer import TraceWriter

__all__ = ["TRACE_FORMAT", "STEP_NS", "TraceWriter", "TraceReader", "open_trace", "diff_traces", "DiffReport",
           "Divergence", "get_state_at", "iter_states"]
