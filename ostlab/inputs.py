"""Loading user inputs for the CLI and the harness: scenarios and problems, with one-line errors."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .spec.coordination import Problem, parse_problem
from .spec.errors import InputError

if TYPE_CHECKING:
    from .spec.scenario import Scenario

__all__ = ["resolve_scenario", "load_problem"]


def resolve_scenario(path: str | None) -> Scenario:
    """The scenario at ``path``, or the built-in default (R207) when no path is given."""
    from .spec.scenario import get_default_scenario, load_scenario

    if path is None:
        return get_default_scenario()
    return load_scenario(path)


def load_problem(path: str) -> Problem:
    """R711: read and validate a coordination problem file ('-' reads standard input)."""
    if path == "-":
        import json
        import sys

        try:
            data = json.loads(sys.stdin.read())
        except json.JSONDecodeError as err:
            raise InputError(f"malformed JSON at line {err.lineno} column {err.colno}: {err.msg}",
                             source="<stdin>") from None
        return parse_problem(data, source="<stdin>")
    from .spec.scenario import load_json

    return parse_problem(load_json(path), source=path)
