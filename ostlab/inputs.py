"""Loading user inputs for the CLI and the harness: scenarios and problems, with one-line errors."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .spec.coordination import Problem, parse_problem
from .spec.jsontext import parse_json_text
from .spec.scenario import Scenario, get_default_scenario, load_json, load_scenario, parse_scenario

__all__ = ["resolve_scenario", "load_problem"]


def resolve_scenario(path: str | None) -> Scenario:
    """The scenario at ``path`` ('-' reads standard input, R2208), or the built-in default (R207)."""
    if path is None:
        return get_default_scenario()
    if path == "-":
        return parse_scenario(read_stdin_json(), source="<stdin>")
    return load_scenario(path)


def load_problem(path: str) -> Problem:
    """R711: read and validate a coordination problem file ('-' reads standard input)."""
    if path == "-":
        return parse_problem(read_stdin_json(), source="<stdin>")
    return parse_problem(load_json(path), source=path)


def read_stdin_json():
    """R020: standard input decoded as one strict JSON document."""
    import sys

    return parse_json_text(sys.stdin.buffer.read() if hasattr(sys.stdin, "buffer") else sys.stdin.read(),
                           source="<stdin>")
