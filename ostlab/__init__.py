"""ostlab: an executable model of the Object-Sorting Task and its cooperation protocols.

The public API re-exports the most used pieces of the spec and the reference simulator; they are
imported on first use (R1950: ``import ostlab`` and the CLI's start load none of them).
"""

from __future__ import annotations

import importlib
from typing import Any

from .spec import SPEC_VERSION

#: public name -> the module (relative to this package) that defines it
_EXPORTS = {
    "Problem": ".spec.coordination",
    "Schedule": ".spec.coordination",
    "compute_schedule": ".spec.coordination",
    "parse_problem": ".spec.coordination",
    "InputError": ".spec.errors",
    "InterpreterBug": ".spec.errors",
    "Scenario": ".spec.scenario",
    "generate_scenario": ".spec.scenario",
    "get_default_scenario": ".spec.scenario",
    "load_scenario": ".spec.scenario",
    "parse_scenario": ".spec.scenario",
    "RunOptions": ".refimpl.engine",
    "run_scenario": ".refimpl.engine",
}

__all__ = ["SPEC_VERSION", "__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    """The public API and ``__version__``, imported when first asked for."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("ostlab")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
            value = "0.0.0"
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
