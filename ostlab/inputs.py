"""Loading user inputs for the CLI and the harness: scenarios and problems, with one-line errors."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .spec.coordination import Problem, parse_problem
from .spec.errors import InputError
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
    """R020, R027: standard input, read to its end within the document bound, decoded as one strict JSON document."""
    import sys

    from .spec.reading import MAX_DOCUMENT_BYTES, read_stream

    stream = sys.stdin
    if stream is None:
        raise InputError("cannot read: standard input is closed (R2232)", source="<stdin>")
    raw = read_stream(getattr(stream, "buffer", stream), MAX_DOCUMENT_BYTES, "<stdin>", "a JSON document")
    return parse_json_text(raw, source="<stdin>")
