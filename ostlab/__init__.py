"""ostlab: an executable model of the Object-Sorting Task and its cooperation protocols.

The public API re-exports the most used pieces of the spec and the reference simulator.
"""

from importlib.metadata import PackageNotFoundError, version

from .spec import SPEC_VERSION
from .spec.coordination import Problem, Schedule, compute_schedule, parse_problem
from .spec.errors import InputError, InterpreterBug
from .spec.scenario import Scenario, generate_scenario, get_default_scenario, load_scenario, parse_scenario
from .refimpl.engine import RunOptions, run_scenario

try:
    __version__ = version("ostlab")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0"

__all__ = [
    "SPEC_VERSION",
    "__version__",
    "InputError",
    "InterpreterBug",
    "Problem",
    "Schedule",
    "Scenario",
    "RunOptions",
    "compute_schedule",
    "parse_problem",
    "generate_scenario",
    "get_default_scenario",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
]
