"""Trace predicates: the properties of SPEC.md chapter 16, checked on any event stream.

Each ``check_*`` function takes an event stream (an iterable of ``(topic, step, record)``, or a
:class:`TraceView` of one) and the run's :class:`~ostlab.spec.scenario.Scenario`, and returns
the list of :class:`Violation` it finds; an empty list means the property holds.  Nothing here
looks inside a simulator: a predicate only reads events.
"""

from __future__ import annotations

from typing import Callable, Iterable

import networkx as nx

from ..spec.scenario import Scenario
from ..spec.termination import compute_step_budget, get_search_end
from ..spec.world import get_diameter, get_distance
from ._trace import PROGRESS_TOPICS, TraceView, as_int_tuple
from ._violations import Violation

__all__ = [
    "PROPERTIES",
    "END_PROPERTIES",
    "compute_progress_bound",
    "compute_cost_spread_bound",
    "check_deadlock_freedom",
    "check_termination",
    "check_schedule_consistency",
    "check_cost_balance",
    "check_safety",
    "check_all",
]

WAITING, MOVING, HELPING = "WAITING", "MOVING", "HELPING"


def compute_progress_bound(scenario: Scenario, protocol: str = "ccp", options: dict | None = None) -> int:
    """R1612: B = max_j T_j + diameter + latency (plus HCP's timeout waiting), the longest quiet stretch."""
    ends = [get_search_end(scenario, j) for j in range(scenario.agents)]
    bound = max(ends) + get_diameter(scenario.area, scenario.moves) + scenario.latency
    options = options or {}
    if protocol == "hcp" and options.get("deadlock") == "timeout":
        from ..spec.hcp import get_default_backoff, get_default_timeout

        timeout = options.get("timeout", get_default_timeout(scenario))
        backoff = options.get("backoff", get_default_backoff(scenario))
        bound += timeout + backoff * (scenario.agents + len(scenario.objects))
    return bound


def compute_cost_spread_bound(scenario: Scenario) -> int:
    """R1646: a replica's final costs differ by at most diameter + the longest carry."""
    carry = max((get_distance(o.location, o.destination, scenario.moves) for o in scenario.objects), default=0)
    return get_diameter(scenario.area, scenario.moves) + carry


# -- deadlock-freedom (R1611-R1613) -----------------------------------------------------------

def _wait_for_graph(state: dict, target: dict, assigned_of: dict) -> nx.DiGraph:
    """R1611: edge a -> b when a waits at object o and b, assigned to o in a's replica, is not there."""
    g = nx.DiGraph()
    for a in sorted(state):
        if state[a] != WAITING or target.get(a) is None:
            continue
        o = target[a]
        for b in assigned_of.get(a, {}).get(o, ()):
            if b != a and not (state.get(b) in (WAITING, MOVING) and target.get(b) == o):
                g.add_edge(a, b, object=o)
    return g


def check_deadlock_freedom(events: Iterable | TraceView, scenario: Scenario, *, bound: int | None = None,
                           options: dict | None = None, complete: bool = True) -> list[Violation]:
    """R1613: no wait-for cycle that lasts to the end or past B steps, no silent stretch past B.

    ``complete=False`` (a cut trace, TRACE.md R1231): a cycle that lasts to the cut is not judged.

    >>> from ostlab.spec.scenario import generate_scenario
    >>> from ostlab.spec.world import Area
    >>> s = generate_scenario(agents=2, objects=0, seed=0, area=Area(4, 3))
    >>> check_deadlock_freedom([("summary", 3, {"verdict": "finished"})], s)
    []
    """
    view = TraceView.build(events)
    if options is None and view.summary and view.summary.get("deadlock_scheme"):
        options = {"deadlock": view.summary["deadlock_scheme"]}
    bound = compute_progress_bound(scenario, view.protocol_name, options) if bound is None else bound
    out: list[Violation] = []
    name, rule = "deadlock-freedom", "R1613"
    # (1) the implementation itself said so
    if view.summary and view.summary.get("verdict") == "deadlock":
        out.append(Violation(name, rule, view.end_step, (), "the run ended with verdict deadlock",
                             {"detail": view.summary.get("detail")}))
    # (2) wait-for cycles (R1611)
    tasks: dict[int, list[int]] = {}
    assigned_of: dict[int, dict[int, tuple[int, ...]]] = {}
    taken: dict[int, int] = {}
    state: dict[int, str] = {}
    target: dict[int, int | None] = {}
    cycle, since, reported = None, None, False
    by_step: dict[int, list[tuple[str, dict]]] = {}
    with_target = set()  # agents whose motion rows report their target (R1611 prefers it)
    for _, step, r in view.fsa:
        if r["module"] == "agent":
            by_step.setdefault(step, []).append(("fsa", r))
        elif r["module"] == "motion" and "target" in r:
            with_target.add(r["agent"])
            by_step.setdefault(step, []).append(("target", r))
    for agent, recs in view.schedules.items():
        for _, step, r in recs:
            by_step.setdefault(step, []).append(("schedule", r))
    for step in sorted(by_step):
        for kind, r in sorted(by_step[step], key=lambda x: x[0] != "schedule"):  # stable: stream order
            a = r["agent"]
            if kind == "schedule":
                sched = r["schedule"]
                assigned_of[a] = {e["object"]: as_int_tuple(e["agents"]) for e in sched}
                tasks[a] = [e["object"] for e in sched if a in e["agents"]]
                continue
            if kind == "target":
                target[a] = r["target"]
                continue
            state[a] = r["to"]
            if a in with_target:
                continue
            if r["to"] == HELPING and r["from"] != HELPING and a in tasks:
                k = taken.get(a, 0)
                target[a] = tasks[a][k] if k < len(tasks[a]) else None
                taken[a] = k + 1
            elif r["to"] not in (HELPING, WAITING, MOVING):
                target[a] = None
        g = _wait_for_graph(state, target, assigned_of)
        try:
            found = nx.find_cycle(g)
            now = tuple(sorted({u for u, _ in found}))
        except nx.NetworkXNoCycle:
            now = None
        if now != cycle:
            cycle, since, reported = now, step, False
        if cycle and not reported and step - since > bound:
            out.append(_cycle_violation(name, rule, cycle, since, g, f"lasted more than B = {bound} steps"))
            reported = True
    if cycle and not reported and complete:
        g = _wait_for_graph(state, target, assigned_of)
        out.append(_cycle_violation(name, rule, cycle, since, g, "lasted to the end of the trace"))
    # (2b) help-request wait-for cycles (R1611, HCP's R1335), from the messages alone
    out += _request_cycles(view, name, rule, bound, complete)
    # (3) silent stretches (R1612)
    steps = sorted({step for topic, step, _ in view.events if topic in PROGRESS_TOPICS})
    last = 0
    for step in steps + [view.end_step]:
        if step - last > bound:
            out.append(Violation(name, rule, last, (), f"no progress from step {last} to step {step} "
                                 f"({step - last} steps > B = {bound})", {"from": last, "to": step, "bound": bound}))
        last = max(last, step)
    return out


def _request_cycles(view: TraceView, name: str, rule: str, bound: int, complete: bool = True) -> list[Violation]:
    """R1611: requesters short of partners that hold each other's helpers, from help/accept/release/closed."""
    by_step: dict[int, list[dict]] = {}
    for _, step, r in view.sent_list:
        if r["kind"] in ("help", "accept", "release", "closed"):
            by_step.setdefault(step, []).append(r)
    if not by_step:
        return []
    open_req: dict[int, int] = {}  # requester -> open attempt
    members: dict[int, set[int]] = {}  # requester -> accepted partners of its open attempt
    cycle, since, reported, out = None, None, False, []
    for step in sorted(by_step):
        for r in by_step[step]:
            sender, attempt = r["from"], (r.get("payload") or {}).get("attempt")
            if r["kind"] == "help":
                open_req[sender], members[sender] = attempt, set()
            elif open_req.get(sender) != attempt:
                continue
            elif r["kind"] == "accept":
                members[sender].update(int(x) for x in r["to"])
            elif r["kind"] == "release":
                members[sender].difference_update(int(x) for x in r["to"])
            elif r["kind"] == "closed":
                del open_req[sender]
        groups = {q: {q} | members[q] for q in sorted(open_req)}
        blocked = {x: q for q in sorted(groups) for x in sorted(groups[q])}
        g = nx.DiGraph()
        for q in sorted(groups):
            for x in sorted(blocked):
                if x not in groups[q] and blocked[x] != q:
                    g.add_edge(q, blocked[x], agent=x)
        try:
            now = tuple(sorted({u for u, _ in nx.find_cycle(g)}))
        except nx.NetworkXNoCycle:
            now = None
        if now != cycle:
            cycle, since, reported = now, step, False
        last_graph = g
    end = view.end_step
    if cycle and (end - since > bound or (complete and (end == since or _no_later_progress(view, since)))):
        edges = sorted((u, v, d["agent"]) for u, v, d in last_graph.edges(data=True) if u in cycle and v in cycle)
        text = ", ".join(f"requester {u} waits for agent {x} held by requester {v}" for u, v, x in edges)
        out.append(Violation(name, rule, since, cycle, f"help wait-for cycle ({text}) lasted to the end of the trace",
                             {"edges": [list(e) for e in edges]}))
    return out


def _no_later_progress(view: TraceView, since: int) -> bool:
    """Whether no object is picked up or delivered after step ``since`` (the cycle never broke)."""
    return not any(step > since and r["event"] in ("pickup", "delivered") for _, step, r in view.objects)


def _cycle_violation(name: str, rule: str, cycle: tuple, since: int, g: nx.DiGraph, why: str) -> Violation:
    edges = sorted((u, v, d["object"]) for u, v, d in g.edges(data=True) if u in cycle and v in cycle)
    text = ", ".join(f"{u} waits for {v} at object {o}" for u, v, o in edges)
    return Violation(name, rule, since, cycle, f"wait-for cycle ({text}) {why}",
                     {"edges": [list(e) for e in edges]})


# -- termination (R1615) -----------------------------------------------------------------------

def check_termination(events: Iterable | TraceView, scenario: Scenario, *, budget: int | None = None
                      ) -> list[Violation]:
    """R1615: every agent reaches a final state and every object its destination within the budget."""
    view = TraceView.build(events)
    name, rule = "termination", "R1615"
    if budget is None:
        budget = (view.summary or {}).get("budget") or compute_step_budget(scenario)
    out: list[Violation] = []
    protocol = view.get_protocol()
    final = set(protocol.global_machine.final) if protocol else {"FINISH"}
    trans = view.agent_transitions()
    for a in range(scenario.agents):
        recs = trans.get(a, [])
        ends = [step for step, r in recs if r["to"] in final]
        if not recs or recs[-1][1]["to"] not in final:
            last = recs[-1][1]["to"] if recs else (protocol.global_machine.initial if protocol else "?")
            out.append(Violation(name, rule, view.end_step, (a,), f"agent {a} never reached "
                                 f"{'/'.join(sorted(final))}; its last state is {last}", {"state": last}))
        elif ends[0] > budget:
            out.append(Violation(name, rule, ends[0], (a,), f"agent {a} finished at step {ends[0]}, "
                                 f"after the budget {budget}", {"budget": budget}))
    delivered = view.object_events("delivered")
    for o in scenario.objects:
        recs = delivered.get(o.id)
        if not recs:
            out.append(Violation(name, rule, view.end_step, (), f"object {o.id} was never delivered", {}))
            continue
        step, r = recs[0]
        pos = tuple(r.get("position") or ())
        if pos and pos != o.destination:
            out.append(Violation(name, rule, step, as_int_tuple(r["agents"]), f"object {o.id} was delivered "
                                 f"at {list(pos)}, not its destination {list(o.destination)}", {}))
        if step > budget:
            out.append(Violation(name, rule, step, (), f"object {o.id} delivered at step {step}, after the "
                                 f"budget {budget}", {"budget": budget}))
    return out


# -- schedule consistency (R1621-R1625) ---------------------------------------------------------

def _entry(e: dict) -> tuple:
    return (e["object"], as_int_tuple(e["agents"]), e["start"], e["finish"])


def _decision(r: dict) -> tuple:
    sel = tuple(sorted((int(s), int(o)) for s, o in r["selections"]))
    return (r.get("round"), sel, r["opt"], r["threshold"], as_int_tuple(r["assigned"]), r["start"], r["finish"])


def check_schedule_consistency(events: Iterable | TraceView, scenario: Scenario) -> list[Violation]:
    """R1621-R1625: all replicas agree, and execution follows the agreed schedule exactly."""
    view = TraceView.build(events)
    name = "schedule-consistency"
    out: list[Violation] = []
    reporters = sorted(view.schedules)
    if not reporters:
        if scenario.objects and view.protocol_name.startswith("ccp"):
            out.append(Violation(name, "R1621", view.end_step, (), "no agent reported a schedule replica", {}))
        return out + _check_decisions(view, name)
    # R1621: every agent's final replica is the same sequence of (object, agents, start, finish)
    ref_agent = reporters[0]
    ref = [_entry(e) for e in view.final_schedule(ref_agent)]
    for a in range(scenario.agents):
        sched = view.final_schedule(a)
        if sched is None:
            out.append(Violation(name, "R1621", view.end_step, (a,), f"agent {a} reported no schedule", {}))
            continue
        mine = [_entry(e) for e in sched]
        if mine != ref:
            k = next((i for i, (x, y) in enumerate(zip(mine, ref)) if x != y), min(len(mine), len(ref)))
            a_val = list(mine[k]) if k < len(mine) else None
            r_val = list(ref[k]) if k < len(ref) else None
            out.append(Violation(name, "R1621", view.schedules[a][-1][1], (ref_agent, a),
                                 f"replica of agent {a} differs from agent {ref_agent}'s at position {k}: "
                                 f"{_fmt(a_val)} vs {_fmt(r_val)}", {"position": k, "agent": a_val, "reference": r_val}))
    out += _check_decisions(view, name)
    return out + _check_execution(view, scenario, name, ref)


def _check_decisions(view: TraceView, name: str) -> list[Violation]:
    """R1622: every agent that reports decisions reports the same sequence of decisions."""
    out: list[Violation] = []
    deciders = sorted(view.decisions)
    if deciders:
        ref_d = [_decision(r) for _, _, r in view.decisions[deciders[0]]]
        for a in deciders[1:]:
            mine = [_decision(r) for _, _, r in view.decisions[a]]
            if mine != ref_d:
                k = next((i for i, (x, y) in enumerate(zip(mine, ref_d)) if x != y), min(len(mine), len(ref_d)))
                step = view.decisions[a][min(k, len(mine) - 1)][1] if mine else view.end_step
                out.append(Violation(name, "R1622", step, (deciders[0], a), f"decision {k} of agent {a} differs "
                                     f"from agent {deciders[0]}'s", {"position": k,
                                                                     "agent": mine[k] if k < len(mine) else None,
                                                                     "reference": ref_d[k] if k < len(ref_d) else None}))
    return out


def _check_execution(view: TraceView, scenario: Scenario, name: str, ref: list) -> list[Violation]:
    """R1623-R1625: execution follows the reference replica."""
    out: list[Violation] = []
    # R1623: each object moved by exactly its assigned agents at the predicted times
    pickups, deliveries = view.object_events("pickup"), view.object_events("delivered")
    planned = {o: (agents, start, finish) for o, agents, start, finish in ref}
    for o in sorted(set(pickups) | set(deliveries)):
        if o not in planned:
            out.append(Violation(name, "R1623", (pickups.get(o) or deliveries[o])[0][0], (),
                                 f"object {o} was moved but is not in the schedule", {}))
            continue
        agents, start, finish = planned[o]
        for kind, recs, when in (("pickup", pickups.get(o), start), ("delivered", deliveries.get(o), finish)):
            if not recs:
                out.append(Violation(name, "R1623", view.end_step, agents, f"object {o} has no {kind} event "
                                     f"although the other happened", {}))
                continue
            step, r = recs[0]
            got = as_int_tuple(r["agents"])
            if got != agents:
                out.append(Violation(name, "R1623", step, tuple(sorted(set(got) ^ set(agents))),
                                     f"object {o} {kind} by agents {list(got)}, assigned {list(agents)}",
                                     {"observed": list(got), "assigned": list(agents)}))
            if step != when:
                what = "start" if kind == "pickup" else "finish"
                out.append(Violation(name, "R1623", step, agents, f"object {o} {kind} at step {step}, "
                                     f"predicted {what} {when}", {"observed": step, "predicted": when}))
    # R1624: each agent carries its objects in its schedule order
    carried: dict[int, list[tuple[int, int]]] = {}
    for o, recs in pickups.items():
        for a in recs[0][1]["agents"]:
            carried.setdefault(int(a), []).append((recs[0][0], o))
    for a, items in sorted(carried.items()):
        order = [o for _, o in sorted(items)]
        own = [o for o, agents, _, _ in ref if a in agents]
        if order != own[:len(order)]:
            out.append(Violation(name, "R1624", sorted(items)[0][0], (a,), f"agent {a} carried objects in order "
                                 f"{order}, its schedule says {own}", {"observed": order, "schedule": own}))
    # R1625: an agent with tasks finishes when its last task does, or when its schedule is complete
    trans = view.agent_transitions()
    for a in range(scenario.agents):
        own = [finish for _, agents, _, finish in ref if a in agents]
        ends = [step for step, r in trans.get(a, []) if r["to"] == "FINISH"]
        adopted = view.schedules[a][-1][1] if view.schedules.get(a) else 0
        if own and ends and ends[0] != max(own[-1], adopted):
            want = max(own[-1], adopted)
            out.append(Violation(name, "R1625", ends[0], (a,), f"agent {a} finished at step {ends[0]}, its "
                                 f"schedule predicts {want}", {"observed": ends[0], "predicted": want}))
    return out


def _fmt(entry) -> str:
    if entry is None:
        return "nothing"
    o, agents, s, f = entry
    return f"object {o} by {list(agents)} at {s}-{f}"


# -- cost balance (R1641-R1646) -----------------------------------------------------------------

def check_cost_balance(events: Iterable | TraceView, scenario: Scenario, complete: bool = True) -> list[Violation]:
    """R1641-R1646: every recorded decision follows the cost-balanced rules on its own replica.

    ``complete=False`` (TRACE.md R1225): the stream is a cut prefix: an agent's decisions after its last
    schedule record (a coordination the cut interrupts) and the final spread of R1646 are not judged.
    """
    view = TraceView.build(events)
    name = "cost-balance"
    out: list[Violation] = []
    objs = {o.id: o for o in scenario.objects}
    start_loc = view.search_positions()
    for j in range(scenario.agents):  # R1641: the sweep's end (R403) where no search_done says otherwise
        if j not in start_loc and scenario.sweep_paths[j]:
            start_loc[j] = scenario.sweep_paths[j][-1]
        start_loc.setdefault(j, scenario.base)
    for a in sorted(view.decisions):
        loc = dict(start_loc)
        # R1641: no agent is free before its search ends (R405)
        cost: dict[int, int] = {j: get_search_end(scenario, j) for j in range(scenario.agents)}
        scheduled: set[int] = set()
        bad = False
        episodes = _episodes(view, a)
        if not complete and episodes and not _is_closed(view, a):
            episodes = episodes[:-1]  # R1225: the coordination the cut interrupts is not judged
        for episode in episodes:
            if any(r["opt"] not in objs for _, r in episode):
                out.append(Violation(name, "R1641", episode[0][0], (a,), "a decision names an unknown object", {}))
                bad = True
                break
            base = _episode_base(episode, cost, loc, objs, scenario.latency, scenario.moves)
            for j in cost:  # R1641: an episode raises every cost to at least its base
                cost[j] = max(cost[j], base)
            pool = {r["opt"] for _, r in episode}
            for step, r in episode:
                out += _check_decision(name, a, step, r, cost, loc, objs, sorted(pool - scheduled), scheduled,
                                       scenario.moves)
                for j in as_int_tuple(r["assigned"]):
                    if j in cost:
                        cost[j], loc[j] = r["finish"], objs[r["opt"]].destination
                scheduled.add(r["opt"])
        # R1646: the final costs of the replica are balanced (R1225: known only at the end of the run)
        if not bad and complete:
            spread = max(cost.values()) - min(cost.values())
            limit = compute_cost_spread_bound(scenario)
            if spread > limit:
                hi = max(cost, key=lambda j: (cost[j], j))
                lo = min(cost, key=lambda j: (cost[j], j))
                out.append(Violation(name, "R1646", view.decisions[a][-1][1], (lo, hi), f"in agent {a}'s replica "
                                     f"final costs spread {spread} > {limit}",
                                     {"costs": [cost[j] for j in sorted(cost)]}))
    return out


def _is_closed(view: TraceView, agent: int) -> bool:
    """R1225: whether the agent's last decision is followed by a schedule record (its coordination ended)."""
    marks = [i for i, _, _ in view.schedules.get(agent, [])]
    return bool(marks) and bool(view.decisions[agent]) and max(marks) > view.decisions[agent][-1][0]


def _episodes(view: TraceView, agent: int) -> list[list[tuple[int, dict]]]:
    """R1641: an agent's decisions split at its schedule records (one episode per batch)."""
    marks = sorted(i for i, _, _ in view.schedules.get(agent, []))
    out: list[list[tuple[int, dict]]] = []
    current: list[tuple[int, dict]] = []
    k = 0
    for index, step, r in view.decisions[agent]:
        while k < len(marks) and marks[k] < index:
            k += 1
            if current:
                out.append(current)
                current = []
        current.append((step, r))
    if current:
        out.append(current)
    return out


def _episode_base(episode, cost, loc, objs, latency: int, moves: int = 8) -> int:
    """R1641: the base cost E an episode starts from, as its first decision's threshold implies."""
    step, r = episode[0]
    o = objs[r["opt"]]

    def f(e: int) -> int:
        return sorted(max(c, e) + get_distance(loc[j], o.location, moves)
                      for j, c in cost.items())[o.agents_needed - 1]

    lo_e, hi_e = -1, max(r["threshold"], 0) + 1  # f(-1) < threshold <= f(hi) unless the record is wrong
    while hi_e - lo_e > 1:  # the smallest E with f(E) >= threshold
        mid = (lo_e + hi_e) // 2
        if f(mid) >= r["threshold"]:
            hi_e = mid
        else:
            lo_e = mid
    first = hi_e
    if f(first + 1) != f(first):
        return first  # the first decision determines E
    guess = step - latency + len(episode) * latency  # (Choice) R1422's batch end, when it fits
    return guess if guess >= first and f(guess) == r["threshold"] else first


def _check_decision(name: str, a: int, step: int, r: dict, cost: dict, loc: dict, objs: dict, pool: list[int],
                    scheduled: set[int], moves: int = 8) -> list[Violation]:
    """R1642-R1645 for one decision of agent a, on its reconstructed replica (distances in the metric, R106)."""
    out: list[Violation] = []
    opt = r["opt"]

    def reach(i: int, j: int) -> int:
        return cost[j] + get_distance(loc[j], objs[i].location, moves)

    def threshold(i: int) -> int:
        return sorted(reach(i, j) for j in cost)[objs[i].agents_needed - 1]

    # R1642: the deciding agent's own selection is its cheapest unscheduled object of the episode
    for s, o in sorted((int(s), int(o)) for s, o in r["selections"]):
        if s == a and pool and o in objs:
            best = min(pool, key=lambda i: (reach(i, s), i))
            if o != best:
                out.append(Violation(name, "R1642", step, (a,), f"agent {s} selected object {o} (reach cost "
                                     f"{reach(o, s)}) but object {best} costs it {reach(best, s)}",
                                     {"selected": o, "cheapest": best}))
    # R1643: Opt is the selected object with the smallest (M_i, i)
    selected = sorted({int(o) for _, o in r["selections"] if int(o) in objs and int(o) not in scheduled})
    if selected:
        best = min(selected, key=lambda i: (threshold(i), i))
        if opt != best:
            out.append(Violation(name, "R1643", step, (a,), f"agent {a} scheduled object {opt} (M = "
                                 f"{threshold(opt)}) but selected object {best} has M = {threshold(best)}",
                                 {"opt": opt, "best": best}))
    # R1644: the assigned agents are the n_p cheapest, ties to the smaller id
    ranked = sorted((reach(opt, j), j) for j in cost)
    need = objs[opt].agents_needed
    cheapest = tuple(sorted(j for _, j in ranked[:need]))
    assigned = as_int_tuple(r["assigned"])
    if assigned != cheapest:
        out.append(Violation(name, "R1644", step, tuple(sorted(set(assigned) ^ set(cheapest))),
                             f"agent {a} assigned object {opt} to {list(assigned)}; the {need} cheapest are "
                             f"{list(cheapest)} (costs {[c for c, _ in ranked]})",
                             {"assigned": list(assigned), "cheapest": list(cheapest)}))
    # R1645: start is M_p and finish adds the carry distance
    m_p = ranked[need - 1][0]
    carry = get_distance(objs[opt].location, objs[opt].destination, moves)
    if (r["threshold"], r["start"], r["finish"]) != (m_p, m_p, m_p + carry):
        out.append(Violation(name, "R1645", step, (a,), f"agent {a} recorded object {opt} with threshold "
                             f"{r['threshold']}, start {r['start']}, finish {r['finish']}; the replica gives "
                             f"{m_p}, {m_p}, {m_p + carry}", {}))
    return out


# -- safety (R1631-R1634) -----------------------------------------------------------------------

def check_safety(events: Iterable | TraceView, scenario: Scenario) -> list[Violation]:
    """R1631-R1634: carriers suffice, agents are in one state, messages are causal and unique."""
    view = TraceView.build(events)
    name = "safety"
    out: list[Violation] = []
    objs = {o.id: o for o in scenario.objects}
    # R1631: an object moves only with at least n_i agents, from its location to its destination
    seen_pickup: dict[int, int] = {}
    intervals: dict[int, list[tuple[int, int, int]]] = {}
    for _, step, r in view.objects:
        o, kind, agents = r["object"], r["event"], as_int_tuple(r["agents"])
        if o not in objs:
            out.append(Violation(name, "R1631", step, agents, f"event about unknown object {o}", {}))
            continue
        need = objs[o].agents_needed
        pos = tuple(r["position"]) if r.get("position") is not None else None
        if kind == "pickup":
            if o in seen_pickup:
                out.append(Violation(name, "R1631", step, agents, f"object {o} picked up twice "
                                     f"(first at step {seen_pickup[o]})", {}))
            seen_pickup[o] = step
            if len(set(agents)) < need:
                out.append(Violation(name, "R1631", step, agents, f"object {o} moved with {len(set(agents))} "
                                     f"agent(s); it needs {need}", {"carriers": list(agents), "needed": need}))
            if pos is not None and pos != objs[o].location:
                out.append(Violation(name, "R1631", step, agents, f"object {o} picked up at {list(pos)}, not at "
                                     f"its location {list(objs[o].location)}", {}))
        elif kind == "delivered":
            if o not in seen_pickup:
                out.append(Violation(name, "R1631", step, agents, f"object {o} delivered without a pickup", {}))
            elif len(set(agents)) < need:
                out.append(Violation(name, "R1631", step, agents, f"object {o} delivered by {len(set(agents))} "
                                     f"agent(s); it needs {need}", {"carriers": list(agents), "needed": need}))
            for a in agents:
                intervals.setdefault(a, []).append((seen_pickup.get(o, step), step, o))
    for kf_index, step, kf in view.keyframes:
        byid = {}
        for av in kf["agents"]:
            if av.get("id") in byid:
                out.append(Violation(name, "R1632", step, (av["id"],), f"agent {av['id']} appears twice in a "
                                     f"keyframe", {}))
            byid[av.get("id")] = av
        for ov in kf["objects"]:
            o = ov.get("id")
            if ov.get("status") != "carried" or o not in objs:
                continue
            carriers = [a for a, av in byid.items() if av.get("target") == o and av.get("state") == MOVING
                        and list(av.get("position") or ()) == list(ov.get("position") or ())]
            if len(carriers) < objs[o].agents_needed:
                out.append(Violation(name, "R1631", step, tuple(sorted(carriers)), f"keyframe shows object {o} "
                                     f"carried by {len(carriers)} agent(s) at its position; it needs "
                                     f"{objs[o].agents_needed}", {}))
    # R1632: an agent carries one object at a time, and its states form one chain of allowed transitions
    for a, spans in sorted(intervals.items()):
        spans.sort()
        for (s1, e1, o1), (s2, e2, o2) in zip(spans, spans[1:]):
            if s2 < e1:
                out.append(Violation(name, "R1632", s2, (a,), f"agent {a} carries object {o2} from step {s2} "
                                     f"while still carrying object {o1} (until step {e1})", {}))
    protocol = view.get_protocol()
    machines = {}
    if protocol is not None:
        machines = {"agent": protocol.global_machine, **{m.name: m for m in protocol.modules}}
    current: dict[tuple[int, str], str] = {}
    for _, step, r in view.fsa:
        key = (r["agent"], r["module"])
        m = machines.get(r["module"])
        before = current.get(key, m.initial if m else r["from"])
        if r["from"] != before:
            out.append(Violation(name, "R1632", step, (r["agent"],), f"agent {r['agent']} {r['module']} leaves "
                                 f"{r['from']} while in {before}", {"record": r}))
        if m is not None and not m.allows(r["from"], r["event"], r["to"]):
            out.append(Violation(name, "R1632", step, (r["agent"],), f"agent {r['agent']} {r['module']} "
                                 f"{r['from']} --{r['event']}--> {r['to']} is not a row of its table", {"record": r}))
        current[key] = r["to"]
    # R1633: a delivered message was sent earlier, to that recipient; R1634: delivered at most once
    seen: dict[tuple[int, int], int] = {}
    for index, step, r in view.delivered:
        sent = view.sent.get(r["id"])
        who = (r["from"], r["to"]) if isinstance(r["to"], int) else (r["from"],)
        if sent is None or sent[0] > index:
            out.append(Violation(name, "R1633", step, who, f"message {r['id']} delivered but never sent before", {}))
        else:
            s_index, s_step, s = sent
            if s_step >= step:
                out.append(Violation(name, "R1633", step, who, f"message {r['id']} delivered at step {step}, sent "
                                     f"at step {s_step}", {}))
            if r["to"] not in s["to"] or r["kind"] != s["kind"] or r["from"] != s["from"]:
                out.append(Violation(name, "R1633", step, who, f"message {r['id']} delivered as {r['kind']} "
                                     f"{r['from']}->{r['to']}, sent as {s['kind']} {s['from']}->{s['to']}", {}))
        key = (r["id"], r["to"])
        if key in seen:
            out.append(Violation(name, "R1634", step, who, f"message {r['id']} delivered to agent {r['to']} twice "
                                 f"(steps {seen[key]} and {step})", {}))
        seen.setdefault(key, step)
    return out


#: R1603: the properties by name, in the order ``check-trace`` reports them.
PROPERTIES: dict[str, Callable[..., list[Violation]]] = {
    "safety": check_safety,
    "deadlock-freedom": check_deadlock_freedom,
    "termination": check_termination,
    "schedule-consistency": check_schedule_consistency,
    "cost-balance": check_cost_balance,
}


#: TRACE.md R1230: the properties that need a run's end (reaching FINISH, the final replicas); a cut trace
#: (no summary) cannot be judged on them.
END_PROPERTIES = ("termination", "schedule-consistency")


def check_all(events: Iterable | TraceView, scenario: Scenario, properties: Iterable[str] | None = None,
              options: dict | None = None, complete: bool = True) -> dict[str, list[Violation]]:
    """R1603: run the named properties (all by default) on one stream; name -> violations.

    ``options`` are the run's protocol options (a trace's run configuration), which R1612's bound reads.
    ``complete=False`` (TRACE.md R1230-R1231): the stream is a cut prefix; the properties of
    :data:`END_PROPERTIES` are left out of the result and the rest judge the prefix.
    """
    view = TraceView.build(events)
    names = list(PROPERTIES) if properties is None else list(properties)
    unknown = [n for n in names if n not in PROPERTIES]
    if unknown:
        from ..spec.errors import InputError

        raise InputError(f"unknown property {unknown[0]!r}; known: {', '.join(PROPERTIES)}", field="--property")
    return {n: (PROPERTIES[n](view, scenario, options=options, complete=complete) if n == "deadlock-freedom"
                else PROPERTIES[n](view, scenario, complete=complete) if n == "cost-balance"
                else PROPERTIES[n](view, scenario)) for n in names if complete or n not in END_PROPERTIES}
