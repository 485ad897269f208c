"""ostlab: an executable model of the Object-Sorting Task and its cooperation protocols.

The Python API (SPEC.md chapter 25): ``ostlab.run`` runs a scenario with any protocol and options
(fast engine by default) and returns a :class:`Run` of plain records; ``generate_scenario`` and
``load_scenario`` make scenarios; ``open_trace`` opens a trace whose states draw on a matplotlib
axes. The names are imported on first use (R1950: ``import ostlab`` and the CLI's start load none
of them).

>>> import ostlab
>>> r = ostlab.run(ostlab.generate_scenario(agents=4, objects=6, seed=2), protocol="ccp-batch", batch_size=2)
>>> r.verdict, len(r.agents), sorted(r.schedule[0])
('finished', 4, ['agent', 'agents_needed', 'delivered', 'found', 'object', 'pickup', 'planned_finish', 'planned_start'])
"""

from __future__ import annotations

import importlib
from typing import Any

try:
    from .spec import SPEC_VERSION
except ModuleNotFoundError as e:  # a checkout's ostlab/ folder, imported without an install (its parts are beside it)
    if e.name != f"{__name__}.spec":
        raise
    raise ImportError(f"ostlab was imported from its source folder {__path__[0]} without an install: its parts "
                      "(spec/, refimpl/, traces/, ...) are mapped in by `pip install -e .` in the checkout; "
                      "install it so, or run from another folder") from None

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
    "run": ".api",
    "Run": ".api",
    "Trace": ".api",
    "open_trace": ".api",
    "get_run_options": ".api",
    "get_examples_dir": ".paths",
    "get_vectors_dir": ".paths",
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
