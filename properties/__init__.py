"""Reusable properties of OST protocol runs (SPEC.md chapters 16-17).

* Hypothesis strategies: :func:`scenarios`, :func:`coordination_problems`, :func:`objects`.
* Trace predicates: ``check_*`` functions over any event stream, returning :class:`Violation` lists.
* The explicit-state model checker: :func:`explore` (chapter 17).

Only ``ostlab.spec`` and ``ostlab.traces`` are imported: the predicates read events, never a
simulator's internals, so they apply to any implementation's traces.
"""

from ._predicates import (
    END_PROPERTIES,
    PROPERTIES,
    check_all,
    check_cost_balance,
    check_deadlock_freedom,
    check_safety,
    check_schedule_consistency,
    check_termination,
    compute_cost_spread_bound,
    compute_progress_bound,
)
from ._trace import TraceView
from ._violations import Violation

__all__ = [
    "END_PROPERTIES",
    "PROPERTIES",
    "TraceView",
    "Violation",
    "check_all",
    "check_cost_balance",
    "check_deadlock_freedom",
    "check_safety",
    "check_schedule_consistency",
    "check_termination",
    "compute_cost_spread_bound",
    "compute_progress_bound",
    "coordination_problems",
    "objects",
    "scenarios",
]


def __getattr__(name: str):
    """The strategies import Hypothesis, so they load on first use (R1604)."""
    if name in ("scenarios", "coordination_problems", "objects"):
        from . import _strategies

        return getattr(_strategies, name)
    raise AttributeError(f"module 'ostlab.properties' has no attribute {name!r}")

from ._checker import (  # noqa: E402
    ENGINES,
    EXIT_CODES,
    MAX_AGENTS,
    MAX_OBJECTS,
    REDUCTIONS,
    CheckReport,
    build_instance,
    explore,
    get_model,
    get_path_json,
    parse_path_json,
    recheck_path,
    replay_path,
)
from ._model import CCPModel, ModelViolation  # noqa: E402
from ._models import MODELS  # noqa: E402

__all__ += ["ENGINES", "MAX_AGENTS", "MAX_OBJECTS", "REDUCTIONS", "EXIT_CODES", "CheckReport", "build_instance", "explore", "get_model", "replay_path", "get_path_json",
            "parse_path_json", "recheck_path", "MODELS",
            "CCPModel", "ModelViolation"]
