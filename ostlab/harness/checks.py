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
           "LIVENESS", "KEYFRAME_AGENT_FIELDS", "KEYFRAME_OBJECT_FIELDS", "strip_free_differences",
           "compute_first_divergence", "judge_events"]


def compute_events_digest(events: Iterable[tuple[str, int, dict]]) -> str:
    """R1814: sha256 over the lines ``[topic, step, record]`` (canonical JSON, R004), one per event."""
    h = hashlib.sha256()
    for topic, step, record in events:
        h.update((dump_json([topic, step, record]) + "\n").encode("utf-8"))
    return h.hexdigest()


#: R1837, R1106: the fields of a keyframe's agent entries, per protocol (HCP has ``queue`` instead of
#: ``task_index``); any other field of an agent entry is a free difference (protocol-private state).
KEYFRAME_AGENT_FIELDS = {
    "hcp": ("id", "position", "state", "modules", "target", "queue", "waypoint"),
    None: ("id", "position", "state", "modules", "target", "task_index", "waypoint"),
}
#: R1837, R1106: the fields of a keyframe's object entries; any other is free.
KEYFRAME_OBJECT_FIELDS = ("id", "position", "status")


def strip_free_differences(events: Iterable[tuple[str, int, dict]], protocol: str) -> list[tuple[str, int, dict]]:
    """R1837: the events without what the free-differences table leaves free: keyframe agent and object
    fields beyond R1106's (every other field of every event is compared).

    >>> ev = [("keyframe", 0, {"step": 0, "agents": [{"id": 0, "battery": 9}], "objects": [{"id": 1, "tag": "x"}]})]
    >>> strip_free_differences(ev, "ccp")
    [('keyframe', 0, {'step': 0, 'agents': [{'id': 0}], 'objects': [{'id': 1}]})]
    """
    agent_fields = set(KEYFRAME_AGENT_FIELDS.get(protocol, KEYFRAME_AGENT_FIELDS[None]))
    object_fields = set(KEYFRAME_OBJECT_FIELDS)

    def keep(entries, fields):
        if not isinstance(entries, list):
            return entries
        return [{k: v for k, v in e.items() if k in fields} if isinstance(e, dict) and set(e) - fields else e
                for e in entries]

    out = []
    for topic, step, record in events:
        if topic == "keyframe" and isinstance(record, dict):
            record = dict(record, agents=keep(record.get("agents"), agent_fields),
                          objects=keep(record.get("objects"), object_fields)) \
                if "agents" in record and "objects" in record else record
        out.append((topic, step, record))
    return out


def compute_first_divergence(expected: list[tuple[str, int, Any]], got: list[tuple[str, int, Any]]) -> str | None:
    """R1864, TRACE.md R1217: where two event sequences first differ, in ``ostlab diff``'s terms (events
    compared step by step, the k-th event of a step against the k-th; within a record the first differing
    field, keys sorted, lists by index), or None when they are equal.

    >>> a = [("fsa", 3, {"agent": 1, "to": "WAITING"})]
    >>> compute_first_divergence(a, [("fsa", 3, {"agent": 1, "to": "MOVING"})])
    "event 0: step 3, channel fsa, agent 1: to: expected 'WAITING', got 'MOVING'"
    >>> compute_first_divergence(a, a + [("summary", 4, {})])
    'event 1: step 4, channel summary: <event>: expected <absent>, got summary'
    """
    from ..traces.diff import compute_first_difference

    def by_step(events):
        groups: list[tuple[int, list]] = []
        for e in events:
            if not groups or groups[-1][0] != e[1]:
                groups.append((e[1], []))
            groups[-1][1].append(e)
        return groups

    ga, gb = by_step(expected), by_step(got)
    i = j = index = 0
    while i < len(ga) or j < len(gb):
        if j >= len(gb) or (i < len(ga) and ga[i][0] < gb[j][0]):
            ea, eb, i = ga[i][1], [], i + 1
        elif i >= len(ga) or gb[j][0] < ga[i][0]:
            ea, eb, j = [], gb[j][1], j + 1
        else:
            ea, eb, i, j = ga[i][1], gb[j][1], i + 1, j + 1
        for k in range(max(len(ea), len(eb))):
            x = ea[k] if k < len(ea) else None
            y = eb[k] if k < len(eb) else None
            if x is None or y is None:
                ev = x or y
                field, a, b = "<event>", "<absent>" if x is None else x[0], "<absent>" if y is None else y[0]
            elif x[0] != y[0]:
                ev, field, a, b = x, "<channel>", x[0], y[0]
            else:
                d = compute_first_difference(x[2], y[2])
                if d is None:
                    continue
                ev, (field, a, b) = x, d
            rec = ev[2] if isinstance(ev[2], dict) else {}
            agent = next((rec[key] for key in ("agent", "from") if isinstance(rec.get(key), int)), None)
            who = f", agent {agent}" if agent is not None else ""
            show = (lambda v: v if v == "<absent>" or (field in ("<event>", "<channel>")) else quote(v, 80))
            return (f"event {index + k}: step {ev[1]}, channel {ev[0]}{who}: {field}: expected {show(a)}, "
                    f"got {show(b)}")
        index += max(len(ea), len(eb))
    return None


def judge_events(events: list[tuple[str, int, dict]], expected_digest: str, protocol: str,
                 reference: Any) -> str | None:
    """R1864, R1881: None when the events, free differences aside (R1837), are the reference's (their digest
    is ``expected_digest``); else the first divergence from the reference's events (``reference`` is the
    list, or a function returning it, called only when they differ)."""
    if compute_events_digest(strip_free_differences(events, protocol)) == expected_digest:
        return None
    ref = reference() if callable(reference) else reference
    first = compute_first_divergence(strip_free_differences(ref, protocol), strip_free_differences(events, protocol))
    return first or "the events differ from the reference's in their digest only"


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
