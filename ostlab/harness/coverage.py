"""What the vector corpus covers, computed from the vectors themselves (CONFORMANCE.md R1873-R1876).

A feature is a short string (``protocol:hcp``, ``partition:5x2``, ``tie:opt``).  Scenario features
come from the scenario; behaviour features from the reference run of the vector's scenario; tie
features from spies on the spec's decision functions during that run (or during the schedule
computation of a schedule vector): a tie-break *decides* when the candidates it chooses between
are equal on everything before it (R704, R705, R1323).

>>> from ostlab.spec.coordination import Problem, ProblemAgent, ProblemObject
>>> p = Problem.build([ProblemObject(0, (0, 4), (9, 9), 1), ProblemObject(1, (4, 0), (0, 9), 1)],
...                   [ProblemAgent(0, (0, 0), 0)])
>>> sorted(get_problem_features(p))
['tie:selection']
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

from ..spec.world import get_distance

__all__ = ["get_problem_features", "get_run_features", "get_vector_features", "get_corpus_features",
           "get_hcp_roles", "spy_decisions"]


def _cheb(a, b) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def _manhattan(a, b) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


@contextlib.contextmanager
def spy_decisions(found: set[str]) -> Iterator[None]:
    """Wrap the spec's decision functions where the reference calls them; add a ``tie:*`` or
    ``metric:*`` feature to ``found`` whenever a tie-break (or the metric) decides."""
    from ..refimpl import ccp, ccp_variants, hcp
    from ..spec import coordination as co
    from ..spec import hcp as shcp

    from ..spec import search

    orig = {"selection": co.compute_selection, "opt": co.compute_opt, "assigned": co.compute_assigned_agents,
            "partner": shcp.compute_partner_selection, "offer": shcp.compute_offer_choice, "sensed": search.is_sensed}

    def selection(state, agent_id, *args, **kwargs):
        costs = sorted(co.get_reach_cost(state, i, agent_id) for i in state.unscheduled)
        if len(costs) > 1 and costs[0] == costs[1]:
            found.add("tie:selection")
        return orig["selection"](state, agent_id, *args, **kwargs)

    def opt(state, selections, *args, **kwargs):
        ms = sorted(co.compute_threshold(state, i) for i in set(selections))
        if len(ms) > 1 and ms[0] == ms[1]:
            found.add("tie:opt")
        return orig["opt"](state, selections, *args, **kwargs)

    def assigned(state, object_id, *args, **kwargs):
        need = state.objects[object_id].agents_needed
        ranked = sorted(co.get_reach_cost(state, object_id, j) for j in state.cost)
        if len(ranked) > need and ranked[need - 1] == ranked[need]:
            found.add("tie:assigned")
        return orig["assigned"](state, object_id, *args, **kwargs)

    def partner(offers, location, need, moves=8):
        if len(offers) > need:
            dist = sorted(get_distance(pos, location, moves) for _, pos in offers)
            if dist[need - 1] == dist[need]:
                found.add("tie:partner")
            by = {name: sorted(a for _, a in sorted((f(pos, location), a) for a, pos in offers)[:need])
                  for name, f in (("chebyshev", _cheb), ("manhattan", _manhattan))}
            if moves == 8 and by["chebyshev"] != by["manhattan"]:
                found.add("metric:partner")
        return orig["partner"](offers, location, need, moves)

    def offer(held, *args, **kwargs):
        if len(held) > 1:
            found.add("choice:offer")
            steps = [stamp[0] for stamp, _ in held.values()]
            if len(steps) != len(set(steps)):
                found.add("tie:offer-stamp-step")  # R1322: equal found steps, the finder's id decides
        return orig["offer"](held, *args, **kwargs)

    def sensed(position, location, r):
        out = orig["sensed"](position, location, r)
        if out and r >= 1 and _cheb(position, location) == r:
            found.add("bound:sensed-at-range")  # R404: the bound itself
        return out

    patches = [(co, "compute_selection", selection), (ccp, "compute_selection", selection),
               (co, "compute_opt", opt), (ccp, "compute_opt", opt), (ccp_variants, "compute_opt", opt),
               (co, "compute_assigned_agents", assigned),
               (shcp, "compute_partner_selection", partner), (hcp, "compute_partner_selection", partner),
               (shcp, "compute_offer_choice", offer), (hcp, "compute_offer_choice", offer),
               (ccp, "is_sensed", sensed), (hcp, "is_sensed", sensed)]
    saved = [(m, name, getattr(m, name)) for m, name, _ in patches if hasattr(m, name)]
    try:
        for m, name, f in patches:
            if hasattr(m, name):
                setattr(m, name, f)
        yield
    finally:
        for m, name, f in saved:
            setattr(m, name, f)


def get_problem_features(problem) -> set[str]:
    """The tie-breaks that decide in the schedule of ``problem`` (R704, R705)."""
    from ..spec import coordination as co

    found: set[str] = set()
    with spy_decisions(found):
        schedule = co.compute_schedule(problem)
    if problem.moves != 8:  # R1835: the metric decides when the 8-connected schedule differs
        found.add(f"moves:{problem.moves}")
        if co.compute_schedule(co.Problem.build(problem.objects, problem.agents)) != schedule:
            found.add("metric:decides")
    return found


def get_hcp_roles(events, played) -> set[str]:
    """R1856: the HCP roles the ``played`` agents take in a run's events: ``requester`` (sends ``help``),
    ``offerer`` (sends ``offer``), ``partner`` (is sent an ``accept``), ``outranked`` and ``timed_out``
    (abandons by that comm row), ``backoff`` (enters motion BACKOFF), ``dismissed`` (comm row).

    >>> ev = [("message_sent", 3, {"kind": "help", "from": 1, "to": [0], "payload": {}}),
    ...       ("message_sent", 5, {"kind": "accept", "from": 1, "to": [0], "payload": {}})]
    >>> sorted(get_hcp_roles(ev, [0])), sorted(get_hcp_roles(ev, [1]))
    (['partner'], ['requester'])
    """
    out: set[str] = set()
    for topic, _, r in events:
        if topic == "message_sent":
            if r["from"] in played and r["kind"] in ("help", "offer"):
                out.add("requester" if r["kind"] == "help" else "offerer")
            elif r["kind"] == "accept" and r["to"] and r["to"][0] in played:
                out.add("partner")
        elif topic == "fsa" and r["agent"] in played:
            if r["module"] == "comm" and r["event"] in ("outranked", "timed_out", "dismissed"):
                out.add(r["event"])
            elif r["module"] == "motion" and r["to"] == "BACKOFF":
                out.add("backoff")
    return out


def get_run_features(scenario, options, played=None, events_out: list | None = None) -> set[str]:
    """What the reference run of ``scenario`` under ``options`` exercises (with ``played``, an agent
    vector's played agents: the HCP roles they take, R1856); ``events_out`` receives the run's events."""
    from ..refimpl.engine import run_scenario
    from ..spec.events import ListSink

    found: set[str] = set()
    sink = ListSink()
    with spy_decisions(found):
        result = run_scenario(scenario, options, sink)
    if events_out is not None:
        events_out.extend(sink.events)
    found.add(f"verdict:{result.verdict}")
    per_step_finder: dict[tuple[int, int], int] = {}
    delivered: dict[int, list] = {}
    for topic, step, r in sink.events:
        if topic == "object" and r["event"] == "found":
            k = (step, r["agents"][0])
            per_step_finder[k] = per_step_finder.get(k, 0) + 1
        elif topic == "object" and r["event"] == "delivered":
            delivered.setdefault(step, []).append(tuple(r["position"]))
        elif topic == "fsa" and r["module"] == "motion" and r["to"] == "BACKOFF":
            found.add("hcp:backoff")
        elif topic == "fsa" and r["module"] == "comm" and r["event"] in ("outranked", "timed_out", "late_offer",
                                                                            "dismissed"):
            found.add(f"hcp:{r['event']}")
    if any(n > 1 for n in per_step_finder.values()):
        found.add("found:several-one-step")
    if any(len(v) > 1 for v in delivered.values()):
        found.add("delivered:same-step")
    if any(len(v) != len(set(v)) for v in delivered.values()):
        found.add("delivered:same-step-same-cell")
    if any(len(r["to"]) > 1 for t, _, r in sink.events if t == "message_sent"):
        found.add("messages:broadcast")
    if played is not None and options.protocol == "hcp":
        scheme = options.option("deadlock", "priority")
        found |= {f"agent:hcp-role:{scheme}:{role}" for role in get_hcp_roles(sink.events, played)}
        found.add(f"agent:hcp-verdict:{scheme}:{result.verdict}")
    return found


def _scenario_features(s) -> set[str]:
    cols, rows = s.partition_shape
    out = {f"agents:{s.agents}", f"partition:{cols}x{rows}", f"sensor_range:{s.sensor_range}",
           f"latency:{s.latency}", f"base:{s.base[0]},{s.base[1]}",
           f"moves:{s.moves}", f"start:{s.start}", f"sweep:{s.sweep}"}  # R1835
    if s.partition is not None:
        out.add("partition:explicit")
    keys = [o.key for o in s.objects]
    if len(keys) != len(set(keys)):
        out.add("objects:same-attributes")
    return out


def get_vector_features(data: dict) -> set[str]:
    """Every feature of one vector (its level and kind included), computed from its content."""
    from ..spec.coordination import parse_problem
    from ..spec.errors import InputError
    from ..spec.scenario import parse_scenario

    from .boundaries import Observation, get_boundaries

    level, kind = data["level"], data["kind"]
    out = {f"{level}:{kind}"}
    if level == "schedule" and kind == "positive":
        problem = parse_problem(data["request"]["problem"])
        found = get_problem_features(problem)
        reached = get_boundaries(Observation("schedule", spied=found, problem=problem))  # R1847
        return out | found | {f"boundary:{b}" for b in reached}
    if kind == "invalid":
        return out | {f"invalid:{data['expect']['rule']}"}
    if kind == "negative":
        req = data["request"]
        if level == "run":
            raw = req.get("scenario")
            objs = raw.get("objects") if isinstance(raw, dict) else None
            if isinstance(objs, list):
                keys = [(tuple(o.get("location", ())), tuple(o.get("destination", ())), o.get("agents_needed"))
                        for o in objs if isinstance(o, dict)]
                if len(keys) != len(set(keys)):
                    out.add("run-negative:same-attributes")
            out.add(f"run-negative:{data['expect']['error']}")
        return out
    if level == "run":
        from .run_level import get_run_options

        scenario = parse_scenario(data["request"]["scenario"])
        options = get_run_options(data["request"]["options"])
    else:
        from .run_level import get_run_options

        scenario = parse_scenario(data["scenario"])
        options = get_run_options({"protocol": data["protocol"], "keyframe_interval": 100,
                                   "protocol_options": data.get("protocol_options") or {}})
        out.add(f"agent:plays-{len(data['agents'])}-of-{scenario.agents}")
    out |= _scenario_features(scenario)
    out.add(f"{level}:protocol:{options.protocol}")
    out |= {f"{level}:option:{name}" for name, _ in options.extra}
    if options.protocol == "hcp":
        out.add(f"{level}:hcp-deadlock:{options.option('deadlock', 'priority')}")
    events: list = []
    try:
        found = get_run_features(scenario, options, data.get("agents") if level == "agent" else None, events)
    except InputError:
        return out | {"run:unrunnable"}
    out |= found
    given = data["request"]["options"].get("protocol_options") if level == "run" else data.get("protocol_options")
    interval = data["request"]["options"]["keyframe_interval"] if level == "run" else None
    o = Observation(level, scenario=scenario, protocol=options.protocol, given=dict(given or {}), interval=interval,
                    events=events, spied=found)
    return out | {f"boundary:{b}" for b in get_boundaries(o)}  # R1847


def get_corpus_features(corpus) -> dict[str, set[str]]:
    """Each feature -> the ids of the vectors that have it."""
    index: dict[str, set[str]] = {}
    vectors: list[Any] = list(corpus.vectors) + list(getattr(corpus, "invalid", ()))
    for v in vectors:
        for f in get_vector_features(v.data):
            index.setdefault(f, set()).add(v.id)
    return index
