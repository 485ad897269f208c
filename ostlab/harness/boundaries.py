"""Boundary coverage of the vector corpus, computed (CONFORMANCE.md R1847-R1849).

Feature coverage (``coverage.py``, R1876) says which features appear; this says which *boundary* of
each rule's parameters the corpus reaches: divisibility, the first and last cell, the bound itself,
zero and one of each count, latency above one with the defaults, and the ties of every tie-break.
Each boundary belongs to the rule whose parameter it bounds and is detected on a vector's content
and its reference run (the same run ``coverage.get_vector_features`` makes, with its spies), never
listed per vector by hand.  ``get_boundary_report`` maps every boundary to the vectors that reach it;
``tests/test_conform_coverage.py`` requires at least two for each (R1849).

>>> b = next(b for b in BOUNDARIES if b.id == "R1421:batch-of-exactly-k")
>>> b.rule, b.description[:40]
('R1421', 'a batch starts during the search with ex')
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["Boundary", "BOUNDARIES", "Observation", "get_boundaries", "get_boundary_report", "get_boundary_gaps",
           "format_boundary_report", "MINIMUM_VECTORS"]

#: R1849: every boundary is reached by at least this many vectors.
MINIMUM_VECTORS = 2


@dataclass(frozen=True)
class Boundary:
    """R1847: one boundary case of a rule's parameters."""

    rule: str
    name: str
    description: str
    levels: tuple[str, ...] = ("run", "agent")

    @property
    def id(self) -> str:
        return f"{self.rule}:{self.name}"


@dataclass
class Observation:
    """What a vector shows: its level, scenario or problem, options and its reference run's events."""

    level: str
    scenario: Any = None
    protocol: str | None = None
    given: dict = field(default_factory=dict)  # the protocol options the vector gives
    interval: int | None = None
    events: list = field(default_factory=list)
    spied: set = field(default_factory=set)  # the spies' findings (``coverage.spy_decisions``)
    problem: Any = None

    def schedule_entries(self) -> list:
        """A schedule vector's schedule (R712), computed once."""
        from ..spec.coordination import compute_schedule

        if not hasattr(self, "_entries"):
            self._entries = list(compute_schedule(self.problem).assignments)
        return self._entries

    def of(self, topic: str) -> list[dict]:
        return [r for t, _, r in self.events if t == topic]

    def rows(self, module: str | None = None, event: str | None = None) -> list[dict]:
        return [r for r in self.of("fsa") if (module is None or r["module"] == module)
                and (event is None or r["event"] == event)]

    @property
    def summary(self) -> dict:
        return next((r for t, _, r in reversed(self.events) if t == "summary"), {})

    @property
    def latency(self) -> int:
        return self.scenario.latency


BOUNDARIES: list[Boundary] = []
_DETECT: dict[str, Callable[[Observation], bool]] = {}


def _boundary(rule: str, name: str, description: str, levels: tuple[str, ...] = ("run", "agent")):
    def register(detect: Callable[[Observation], bool]) -> Callable[[Observation], bool]:
        b = Boundary(rule, name, description, levels)
        BOUNDARIES.append(b)
        _DETECT[b.id] = detect
        return detect
    return register


def _spy_boundary(rule: str, name: str, description: str, finding: str,
                  levels: tuple[str, ...] = ("run", "agent")) -> None:
    """A boundary the reference's spies report (``coverage.spy_decisions``: ties, the metric, the bound)."""
    _boundary(rule, name, description, levels)(lambda o: finding in o.spied)


def _ccp_family(o: Observation) -> bool:
    return o.protocol in ("ccp", "ccp-coordinator", "ccp-batch")


# -- the world, the scenario and the search (chapters 1-4) ----------------------------------------

def _corners(o: Observation) -> tuple[tuple[int, int], tuple[int, int]]:
    return (0, 0), (o.scenario.area.width - 1, o.scenario.area.height - 1)


@_boundary("R101", "object-at-first-cell", "an object's location or destination is the area's first cell (0, 0)")
def _(o):
    return any(_corners(o)[0] in (x.location, x.destination) for x in o.scenario.objects)


@_boundary("R101", "object-at-last-cell", "an object's location or destination is the area's last cell (W-1, H-1)")
def _(o):
    return any(_corners(o)[1] in (x.location, x.destination) for x in o.scenario.objects)


@_boundary("R202", "no-objects", "a scenario without objects (M = 0)")
def _(o):
    return not o.scenario.objects


@_boundary("R202", "one-object", "a scenario with one object (M = 1)")
def _(o):
    return len(o.scenario.objects) == 1


@_boundary("R202", "one-agent", "a scenario with one agent (N = 1)")
def _(o):
    return o.scenario.agents == 1


@_boundary("R204", "object-needs-every-agent", "an object needs every agent (n_i = N, N >= 2)")
def _(o):
    return o.scenario.agents > 1 and any(x.agents_needed == o.scenario.agents for x in o.scenario.objects)


def _divides(o: Observation, axis: int) -> tuple[bool, bool]:
    cols, rows = o.scenario.partition_shape
    size = (o.scenario.area.width, o.scenario.area.height)[axis]
    parts = (cols, rows)[axis]
    return parts > 1 and size % parts == 0, size % parts != 0


for _axis, _parts, _side, _sizes in ((0, "columns", "width", "widths"), (1, "rows", "height", "heights")):
    _boundary("R402", f"{_parts}-divide-{_side}", f"the partition's {_parts} (more than one) divide the area's "
              f"{_side}")(lambda o, axis=_axis: _divides(o, axis)[0])
    _boundary("R402", f"{_parts}-do-not-divide-{_side}", f"the {_side} is not a multiple of the {_parts}: subareas "
              f"of two {_sizes}")(lambda o, axis=_axis: _divides(o, axis)[1])


def _lanes(o: Observation) -> list[tuple[int, int, int, bool]]:
    """Per subarea, R403's cross-lane span (lo, hi), the sensor range and whether the sides are equal."""
    r = o.scenario.sensor_range
    out = []
    for rect in o.scenario.subareas:
        along_x = rect.width >= rect.height
        if o.scenario.sweep == "short":
            along_x = not along_x
        lo, hi = (rect.y0, rect.y1) if along_x else (rect.x0, rect.x1)
        out.append((lo, hi, r, rect.width == rect.height))
    return out


@_boundary("R403", "last-lane-exact", "a subarea's last lane centre c has c + r = hi exactly (the short side is "
           "a multiple of 2r + 1)")
def _(o):
    return any((hi - lo - 2 * r) % (2 * r + 1) == 0 and hi - lo >= 2 * r for lo, hi, r, _ in _lanes(o))


@_boundary("R403", "last-lane-clipped", "a subarea's last lane centre is clipped to hi (the short side is no "
           "multiple of 2r + 1)")
def _(o):
    return any((hi - lo - 2 * r) % (2 * r + 1) != 0 and hi - lo > 2 * r for lo, hi, r, _ in _lanes(o))


@_boundary("R403", "one-lane", "a subarea one lane covers (its short side at most 2r + 1)")
def _(o):
    return any(hi - lo <= 2 * r for lo, hi, r, _ in _lanes(o))


@_boundary("R403", "square-subarea", "a square subarea: the lanes' tie-break (along x) decides")
def _(o):
    return any(square for *_, square in _lanes(o))


_spy_boundary("R404", "sensed-at-the-range", "an object is sensed at exactly distance r (r >= 1), the bound itself",
              "bound:sensed-at-range")


@_boundary("R404", "sensor-range-zero", "sensor range 0: an agent senses its own cell only")
def _(o):
    return o.scenario.sensor_range == 0


@_boundary("R404", "several-found-in-one-step", "one agent finds several objects in one step (one row, key order)")
def _(o):
    steps = [(s, r["agents"][0]) for t, s, r in o.events if t == "object" and r["event"] == "found"]
    return len(steps) != len(set(steps))


@_boundary("R404", "agent-finds-nothing", "an agent whose subarea holds no object finds none (N >= 2)")
def _(o):
    return o.scenario.agents > 1 and len(set(o.scenario.object_owners)) < o.scenario.agents


@_boundary("R405", "base-is-first-waypoint", "an agent starts on its first waypoint: keyframe 0 has waypoint 1")
def _(o):
    first = next((r for t, s, r in o.events if t == "keyframe"), None)
    return bool(first) and any(a.get("waypoint", 0) >= 1 for a in first["agents"])


# -- the channel and the step (chapters 5-6, 8) ------------------------------------------------------

@_boundary("R503", "latency-one", "latency 1: a message is delivered in the next step")
def _(o):
    return o.latency == 1


@_boundary("R503", "latency-above-one", "latency above 1")
def _(o):
    return o.latency > 1


@_boundary("R504", "two-deliveries-to-one-agent", "one agent receives two or more messages in one step (number order)")
def _(o):
    seen = [(s, r["to"]) for t, s, r in o.events if t == "message_delivered"]
    return len(seen) != len(set(seen))


_MODULE_ORDER = {"search": 0, "motion": 1, "comm": 2}


def _phases(o: Observation) -> list[tuple[str, dict]]:
    """Every module row with its phase, ``b`` or ``settle`` (R606, R1887: a row whose (agent, module) comes
    before the previous row's in phase (b)'s order has begun the settle phase)."""
    out, step, last, settle = [], None, None, False
    for t, s, r in o.events:
        if t != "fsa" or r["module"] == "agent":
            continue
        key = (r["agent"], _MODULE_ORDER[r["module"]])
        if s != step:
            step, last, settle = s, None, False
        if last is not None and key < last:
            settle = True
        last = key
        out.append(("settle" if settle else "b", dict(r, step=s)))
    return out


@_boundary("R606", "settle-restart", "the settle phase restarts from a lower agent after a higher one fired")
def _(o):
    step, high = None, -1
    for phase, r in _phases(o):
        if phase != "settle":
            continue
        if r["step"] != step:
            step, high = r["step"], -1
        if r["agent"] < high:
            return True
        high = max(high, r["agent"])
    return False


@_boundary("R803", "lift-on-own-reach", "an agent reaching an object that n_i - 1 others have joined lifts it in "
           "its own turn (its join counted)")
def _(o):
    rows = [r for _, r in _phases(o) if r["module"] == "motion"]
    return any(b["event"] == "enough_agents" and a["event"] == "reach" and a["agent"] == b["agent"]
               and a["step"] == b["step"] for a, b in zip(rows, rows[1:]))


@_boundary("R803", "lift-in-settle", "an object lifts in the settle phase (a waiting agent, after another's turn)")
def _(o):
    return any(phase == "settle" and r["event"] == "enough_agents" for phase, r in _phases(o))


@_boundary("R804", "two-delivered-one-step-one-cell", "two objects delivered in one step at one cell")
def _(o):
    cells = [(s, tuple(r["position"])) for t, s, r in o.events if t == "object" and r["event"] == "delivered"]
    return len(cells) != len(set(cells))


# -- coordination (chapter 7) -----------------------------------------------------------------------

_spy_boundary("R704", "selection-tie", "two objects of equal reach cost: the lower id is selected",
              "tie:selection", ("schedule", "run", "agent"))


_spy_boundary("R704", "opt-tie", "two selections of equal M: the lower object id is Opt",
              "tie:opt", ("schedule", "run", "agent"))


_spy_boundary("R705", "assigned-tie", "the n-th and (n+1)-th agents of equal cost: the lower ids go",
              "tie:assigned", ("schedule", "run", "agent"))


@_boundary("R705", "every-agent-assigned", "a round assigns every agent (n_i = N >= 2)", ("schedule", "run", "agent"))
def _(o):
    if o.level == "schedule":
        n = len(o.problem.agents)
        return n > 1 and any(len(x.agents) == n for x in o.schedule_entries())
    return o.scenario.agents > 1 and any(len(r["assigned"]) == o.scenario.agents for r in o.of("decision"))


@_boundary("R706", "agent-without-a-task", "an agent the schedule assigns no task (N >= 2)",
           ("schedule", "run", "agent"))
def _(o):
    if o.level == "schedule":
        entries = o.schedule_entries()
        return bool(entries) and len({j for x in entries for j in x.agents}) < len(o.problem.agents)
    scheds = [r for r in o.of("schedule") if r["agent"] == 0]
    return bool(scheds) and o.scenario.agents > 1 and bool(scheds[-1]["schedule"]) and \
        len({j for x in scheds[-1]["schedule"] for j in x["agents"]}) < o.scenario.agents


@_boundary("R706", "empty-schedule", "nothing to schedule: an empty schedule", ("schedule", "run", "agent"))
def _(o):
    if o.level == "schedule":
        return not o.problem.objects
    return _ccp_family(o) and any(not r["schedule"] for r in o.of("schedule"))


# -- keyframes and the summary (chapter 11) ---------------------------------------------------------

@_boundary("R1106", "run-ends-on-a-keyframe-step", "the run's steps are a multiple of the keyframe interval (no "
           "keyframe at steps itself)", ("run",))
def _(o):
    return o.summary.get("steps", 1) % o.interval == 0


@_boundary("R1106", "run-ends-between-keyframes", "the run's steps are no multiple of the keyframe interval",
           ("run",))
def _(o):
    return o.summary.get("steps", 0) % o.interval != 0


@_boundary("R1110", "broadcast-to-nobody", "N = 1: a broadcast sent to nobody (to: [])")
def _(o):
    return any(not r["to"] for r in o.of("message_sent"))


# -- HCP (chapter 13) --------------------------------------------------------------------------------

def _hcp(o: Observation) -> bool:
    return o.protocol == "hcp"


def _scheme(o: Observation) -> str:
    return o.given.get("deadlock", "priority")


@_boundary("R1302", "default-scheme-latency-above-one", "HCP with no deadlock option (priority by default) and "
           "latency above 1")
def _(o):
    return _hcp(o) and "deadlock" not in o.given and o.latency > 1


def _windows(o: Observation) -> list[tuple[int, int, list[int]]]:
    """HCP: per window close (requester, close step), the partners needed and the steps at which the current
    offers of that attempt were delivered to the requester up to the close."""
    needs = {x.id: x.agents_needed - 1 for x in o.scenario.objects}
    attempt: dict[int, tuple[int, int]] = {}  # requester -> (open attempt, need)
    offers: dict[tuple[int, int], list[int]] = {}
    out = []
    sent = {r["id"]: r for r in o.of("message_sent")}
    for t, s, r in o.events:
        if t == "message_sent" and r["kind"] == "help":
            attempt[r["from"]] = (r["payload"]["attempt"], needs[r["payload"]["object"]])
        elif t == "message_delivered" and r["kind"] == "offer":
            offers.setdefault((r["to"], sent[r["id"]]["payload"]["attempt"]), []).append(s)
        elif t == "fsa" and r["module"] == "comm" and r["event"] == "window_closed":
            a, need = attempt[r["agent"]]
            out.append((need, s, list(offers.get((r["agent"], a), []))))
    return out


@_boundary("R1321", "offer-in-the-windows-last-step", "an offer arrives in the step its request's window closes "
           "(it is current, taken at the close)")
def _(o):
    return _hcp(o) and any(close in steps for _, close, steps in _windows(o))


@_boundary("R1323", "late-offer", "an offer arrives after its request's window closed")
def _(o):
    return bool(o.rows("comm", "late_offer"))


@_boundary("R1323", "more-offers-than-needed", "a window closes on more current offers than partners needed (some "
           "released)")
def _(o):
    return _hcp(o) and any(len(steps) > need for need, _, steps in _windows(o))


@_boundary("R1323", "no-offer-at-the-close", "a window closes on no current offer at all")
def _(o):
    return _hcp(o) and any(not steps for _, _, steps in _windows(o))


_spy_boundary("R1323", "partner-tie", "the need-th and (need+1)-th offers at equal distance: the smaller id goes",
              "tie:partner")


_spy_boundary("R1323", "partner-metric-decides", "Chebyshev and Manhattan distance choose different partners",
              "metric:partner")


@_boundary("R1323", "release-of-an-older-attempt", "an offer of an older attempt is released while a newer "
           "attempt is open")
def _(o):
    latest: dict[int, int] = {}
    for r in o.of("message_sent"):
        if r["kind"] == "help":
            latest[r["from"]] = r["payload"]["attempt"]
        elif r["kind"] == "release" and r["payload"]["attempt"] < latest.get(r["from"], -1):
            return True
    return False


_spy_boundary("R1322", "two-requests-held", "a free agent offers while holding two or more requests",
              "choice:offer")


@_boundary("R1305", "pause-while-returning", "an agent returning to its sweep pauses to offer (it keeps its resume "
           "point)")
def _(o):
    return any(r["from"] == "RETURNING" and r["event"] == "offer_sent" for r in o.rows("motion"))


@_boundary("R1331", "outranked", "under priority, a requester short of partners is outranked and abandons")
def _(o):
    return bool(o.rows("comm", "outranked"))


@_boundary("R1332", "timed-out", "under timeout, a request times out in the step sent + timeout")
def _(o):
    return bool(o.rows("comm", "timed_out"))


@_boundary("R1332", "timed-out-twice", "requests for one object time out twice (the back-off grows, k = 2)")
def _(o):
    requesters = [r["agent"] for r in o.rows("comm", "timed_out")]
    return len(requesters) != len(set(requesters))


@_boundary("R1332", "default-timeout-latency-above-one", "deadlock timeout with the default timeout and back-off "
           "(2D + 4 latency, 4 latency) and latency above 1, and a request times out")
def _(o):
    return _hcp(o) and _scheme(o) == "timeout" and not {"timeout", "backoff"} & set(o.given) and o.latency > 1 \
        and bool(o.rows("comm", "timed_out"))


@_boundary("R1335", "deadlock-of-two", "a deadlock of exactly two requesters")
def _(o):
    detail = o.summary.get("detail") or {}
    return o.summary.get("verdict") == "deadlock" and len({u for u, _ in detail.get("wait_for", [])}) == 2


@_boundary("R1335", "deadlock-of-three-or-more", "a deadlock of three or more requesters")
def _(o):
    detail = o.summary.get("detail") or {}
    return o.summary.get("verdict") == "deadlock" and len({u for u, _ in detail.get("wait_for", [])}) >= 3


@_boundary("R1335", "cycle-by-group-order", "the deadlock cycle's depth-first search meets a requester by its "
           "group's smallest agent, not by its id")
def _(o):
    detail = o.summary.get("detail") or {}
    requesters = sorted({u for u, _ in detail.get("wait_for", [])})
    return o.summary.get("verdict") == "deadlock" and len(requesters) >= 3 and detail.get("cycle") != requesters[:2]


_spy_boundary("R1322", "stamp-step-tie", "a free agent holds two requests whose objects were found in one step: the "
              "finders' ids rank the stamps", "tie:offer-stamp-step")


@_boundary("R1340", "nothing-to-deliver", "HCP without objects: every found count is 0, so every agent knows the task "
           "is done from the search_done messages alone")
def _(o):
    return _hcp(o) and not o.scenario.objects


def _raw_cycle(o: Observation) -> list[int] | None:
    """R1335: the cycle the depth-first search meets, before its rotation, rebuilt from the deadlock detail
    (a requester's group: the agents whose target is its object, itself first)."""
    import networkx as nx

    detail = o.summary.get("detail") or {}
    if o.summary.get("verdict") != "deadlock" or not detail.get("wait_for"):
        return None
    target = {w["agent"]: w["target"] for w in detail["waiting"]}
    nodes = sorted({u for e in detail["wait_for"] for u in e})
    low = {z: min(j for j, t in target.items() if t == target.get(z) and t is not None) if target.get(z) is not None
           else z for z in nodes}
    g = nx.DiGraph()
    g.add_nodes_from(nodes)
    for u in nodes:
        g.add_edges_from(sorted(((u, v) for x, v in detail["wait_for"] if x == u), key=lambda e: (low[e[1]], e[1])))
    for start in nodes:
        try:
            return [u for u, _ in nx.find_cycle(g, source=start)]
        except nx.NetworkXNoCycle:
            continue
    return None


@_boundary("R1335", "cycle-needs-rotation", "the cycle the depth-first search meets does not start at its smallest "
           "agent, so the rotation decides what is reported")
def _(o):
    raw = _raw_cycle(o)
    return bool(raw) and raw[0] != min(raw)


@_boundary("R1340", "agent-found-nothing", "an HCP agent announces search_done with found 0")
def _(o):
    return _hcp(o) and any(r["kind"] == "search_done" and r["payload"]["found"] == 0 for r in o.of("message_sent"))


@_boundary("R1350", "budget-ends-the-run", "the step budget ends the run (did_not_terminate)")
def _(o):
    return o.summary.get("verdict") == "did_not_terminate"


# -- the variants (chapter 14) -----------------------------------------------------------------------

def _batches(o: Observation) -> list[tuple[int, int, int]]:
    """ccp-batch: agent 0's batches as (index, start step, size)."""
    out = {}
    for r in o.of("decision"):
        if r["agent"] == 0 and "batch" in r:
            b = r["batch"]
            out[b["index"]] = (b["index"], b["start"], len(b["objects"]))
    return [out[k] for k in sorted(out)]


def _during_search(o: Observation) -> list[tuple[int, int, int]]:
    """The batches started before S (R702: max T_j + latency), when the search was not over (R1421)."""
    from ..spec.termination import get_coordination_start

    s = get_coordination_start(o.scenario)
    return [b for b in _batches(o) if b[1] < s]


def _final(o: Observation) -> list[tuple[int, int, int]]:
    """The final batch (R1423), started once the search is over, if there is one."""
    return [b for b in _batches(o) if b not in _during_search(o)]


def _batch_size(o: Observation) -> int:
    return o.given.get("batch_size", 4)


def _batch(o: Observation) -> bool:
    return o.protocol == "ccp-batch"


@_boundary("R1420", "default-size-latency-above-one", "ccp-batch with the default batch size (K = 4) and latency "
           "above 1")
def _(o):
    return _batch(o) and "batch_size" not in o.given and o.latency > 1


@_boundary("R1420", "batch-size-one", "ccp-batch with K = 1: a batch per announced object")
def _(o):
    return _batch(o) and _batch_size(o) == 1


@_boundary("R1420", "k-divides-m", "ccp-batch with K dividing M (every batch can be full)")
def _(o):
    return _batch(o) and len(o.scenario.objects) > 0 and len(o.scenario.objects) % _batch_size(o) == 0


@_boundary("R1426", "k-above-m", "ccp-batch with K greater than M: one batch, at S (R1426)")
def _(o):
    return _batch(o) and _batch_size(o) > len(o.scenario.objects) > 0


@_boundary("R1421", "batch-of-exactly-k", "a batch starts during the search with exactly K announced objects")
def _(o):
    return _batch(o) and any(size == _batch_size(o) for *_, size in _during_search(o))


@_boundary("R1421", "batch-of-more-than-k", "a batch starts during the search with more than K announced objects "
           "(several announced in one step)")
def _(o):
    return _batch(o) and any(size > _batch_size(o) for *_, size in _during_search(o))


@_boundary("R1423", "final-batch-smaller-than-k", "a batch ran during the search and the final batch, once it is "
           "over, holds fewer than K objects")
def _(o):
    return _batch(o) and bool(_during_search(o)) and any(size < _batch_size(o) for *_, size in _final(o))


@_boundary("R1423", "no-final-batch", "every object is in a batch before the search is over: coordination ends "
           "without a final batch")
def _(o):
    return _batch(o) and bool(o.scenario.objects) and bool(_batches(o)) and not _final(o)


@_boundary("R1423", "two-schedules-in-one-step", "an agent adopts its last batch and finishes coordinating in one step")
def _(o):
    steps = [(r["step"], r["agent"]) for r in o.of("schedule")]
    return _batch(o) and len(steps) != len(set(steps))


@_boundary("R1423", "no-batch-at-all", "ccp-batch without objects: no batch starts, S is the step coordination is "
           "over (R1113's coordination_start)")
def _(o):
    return _batch(o) and not o.scenario.objects


@_boundary("R1428", "second-batch", "a second batch (index 1): batches are numbered from 0")
def _(o):
    return _batch(o) and len(_batches(o)) >= 2


@_boundary("R1412", "coordinator-latency-above-one", "ccp-coordinator with latency above 1 (rounds of 2 latencies)")
def _(o):
    return o.protocol == "ccp-coordinator" and o.latency > 1


# -- computing the report ----------------------------------------------------------------------------

def get_boundaries(o: Observation) -> set[str]:
    """R1847: the ids of the boundaries observation ``o`` reaches."""
    return {b.id for b in BOUNDARIES if o.level in b.levels and _DETECT[b.id](o)}


def get_boundary_report(features: dict[str, set[str]]) -> dict[str, list[str]]:
    """R1848: every boundary -> the sorted ids of the vectors that reach it, from ``coverage``'s index of
    features (the boundaries are its ``boundary:`` features)."""
    return {b.id: sorted(features.get(f"boundary:{b.id}", ())) for b in BOUNDARIES}


def get_boundary_gaps(report: dict[str, list[str]], minimum: int = MINIMUM_VECTORS) -> list[tuple[str, int]]:
    """R1849: the boundaries fewer than ``minimum`` vectors reach, with their counts."""
    return [(bid, len(v)) for bid, v in report.items() if len(v) < minimum]


def format_boundary_report(report: dict[str, list[str]], *, show: int = 3, minimum: int = MINIMUM_VECTORS) -> str:
    """R1848: the report as text: a line per boundary, its rule, how many vectors reach it and which."""
    by_id = {b.id: b for b in BOUNDARIES}
    width = max(len(b) for b in report)
    lines = [f"{'boundary':<{width}}  vectors  reached by (first {show})"]
    for bid, vectors in report.items():
        mark = "" if len(vectors) >= minimum else "  <- below the minimum"
        lines.append(f"{bid:<{width}}  {len(vectors):>7}  {', '.join(vectors[:show]) or '-'}{mark}")
        lines.append(f"{'':<{width}}           {by_id[bid].description}")
    gaps = get_boundary_gaps(report, minimum)
    rules = len({by_id[b].rule for b in report})
    counts = sorted(len(v) for v in report.values())
    lines.append(f"{len(report)} boundaries of {rules} rules; {len(report) - len(gaps)} reached by at least "
                 f"{minimum} vectors, {len(gaps)} below; vectors per boundary: min {counts[0]}, median "
                 f"{counts[len(counts) // 2]}, max {counts[-1]}")
    return "\n".join(lines)

