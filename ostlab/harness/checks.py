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

__all__ = ["compute_events_digest", "check_properties", "compare_schedules", "check_rejection", "explain_content",
           "LIVENESS"]


def compute_events_digest(events: Iterable[tuple[str, int, dict]]) -> str:
    """R1814: sha256 over the lines ``[topic, step, record]`` (canonical JSON, R004), one per event."""
    h = hashlib.sha256()
    for topic, step, record in events:
        h.update((dump_json([topic, step, record]) + "\n").encode("utf-8"))
    return h.hexdigest()


#: R1864: the liveness properties, which a run whose expected verdict is not ``finished`` cannot have.
LIVENESS = ("deadlock-freedom", "termination")


def check_properties(events: list[tuple[str, int, dict]], scenario, finished: bool = True) -> list[str]:
    """R1815, R1827, R1864: every property predicate of ``ostlab.properties`` (SPEC.md chapter 16) on the
    events; for a vector whose expected verdict is not ``finished`` (an HCP deadlock) the liveness
    properties give way to that verdict."""
    from ..properties import check_all

    try:
        found = check_all(events, scenario)
    except InputError as err:
        return [f"the events cannot be checked for the properties: {err.one_line()}"]
    return [str(v) for name in sorted(found) if finished or name not in LIVENESS for v in found[name]]


def explain_content(what: str, request: dict | None, expected: str | None = None, got: Any = None) -> str:
    """R1807, R1862: a content failure on one line: what went wrong; what was sent; what was expected;
    what came back.

    >>> explain_content("makespan: expected 3, got 4", {"id": 2, "type": "schedule"}, "makespan 3", {"makespan": 4})
    'makespan: expected 3, got 4; sent schedule request 2: {"id":2,"type":"schedule"}; expected makespan 3; got {"makespan":4}'
    """
    parts = [what]
    if request is not None:
        parts.append(f"sent {request.get('type')} request {request.get('id')}: {quote(request)}")
    if expected is not None:
        parts.append(f"expected {expected}")
    if got is not None:
        parts.append(f"got {quote(got)}")
    return "; ".join(parts)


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


def check_rejection(vector: Any, reply: dict, request: dict | None = None) -> tuple[str, str]:
    """R1812, R1862: a negative vector passes when the reply is an error with the expected code."""
    want = vector.data["expect"]["error"]
    if reply["type"] != "error":
        return "fail", explain_content("accepted input that must be rejected", request,
                                       f"an error reply with code {want}", reply)
    if reply["code"] != want:
        return "fail", explain_content(f"rejected with code {reply['code']}, expected {want}", request,
                                       f"an error reply with code {want}", reply)
    return "pass", ""
