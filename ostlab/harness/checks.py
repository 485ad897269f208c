"""The checks several conformance levels share (SPEC.md chapter 18): the events digest, the property
predicates on a run's events, the schedule comparison, the check of a rejection.

They live apart so that the levels (``agent_level``, ``run_level``), the suite runner (``runner``)
and the corpus builder (``vectors``) can use them without importing one another (no import cycles).
"""

from __future__ import annotations

import hashlib
from typing import Any, Iterable

from ..cli import dump_json
from ..spec.errors import InputError
from .wire import quote

__all__ = ["compute_events_digest", "check_properties", "compare_schedules", "check_rejection"]


def compute_events_digest(events: Iterable[tuple[str, int, dict]]) -> str:
    """R1814: sha256 over the lines ``[topic, step, record]`` (canonical JSON, R004), one per event."""
    h = hashlib.sha256()
    for topic, step, record in events:
        h.update((dump_json([topic, step, record]) + "\n").encode("utf-8"))
    return h.hexdigest()


def check_properties(events: list[tuple[str, int, dict]], scenario) -> list[str]:
    """R1815, R1827: every property predicate of ``ostlab.properties`` (SPEC.md chapter 16) on the events."""
    from ..properties import check_all

    try:
        found = check_all(events, scenario)
    except InputError as err:
        return [f"the events cannot be checked for the properties: {err.one_line()}"]
    return [str(v) for name in sorted(found) for v in found[name]]


def compare_schedules(expected: dict, got: dict) -> str | None:
    """R1811: ``None`` when the schedules are equal, else the first differing entry and field."""
    exp, act = expected["schedule"], got["schedule"]
    for i in range(max(len(exp), len(act))):
        if i >= len(act):
            return f"schedule has {len(act)} entries, expected {len(exp)}: schedule[{i}] missing ({quote(exp[i])})"
        if i >= len(exp):
            return f"schedule has {len(act)} entries, expected {len(exp)}: extra schedule[{i}] {quote(act[i])}"
        for key in ("object", "agents", "start", "finish"):
            if exp[i][key] != act[i][key]:
                return (f"schedule[{i}].{key}: expected {quote(exp[i][key])}, got {quote(act[i][key])} "
                        f"(expected entry {quote(exp[i])}, got {quote(act[i])})")
    if expected["makespan"] != got["makespan"]:
        return f"makespan: expected {expected['makespan']}, got {got['makespan']}"
    return None


def check_rejection(vector: Any, reply: dict) -> tuple[str, str]:
    """R1812: a negative vector passes when the reply is an error with the expected code."""
    want = vector.data["expect"]["error"]
    if reply["type"] != "error":
        return "fail", f"accepted input that must be rejected with {want}; got a {reply['type']} reply"
    if reply["code"] != want:
        return "fail", f"rejected with code {reply['code']} ({quote(reply['message'], 120)}), expected {want}"
    return "pass", ""
