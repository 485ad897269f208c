"""Negative controls: each predicate catches a deliberately wrong variant (R1613-R1646).

The mutants live here, in tests, never among the public protocols: a lossy channel, a
coordination whose tie-break prefers the agent itself, an executor that lifts with one agent too
few (a mutated event stream), an off-by-one carry cost, and hand-made streams with a wait-for
cycle and broken message causality.
"""

from __future__ import annotations

import copy
import re

import pytest

from ostlab.properties import (
    check_all,
    check_cost_balance,
    check_deadlock_freedom,
    check_safety,
    check_schedule_consistency,
    check_termination,
    compute_progress_bound,
)
from ostlab.refimpl import ccp as ccp_module
from ostlab.refimpl.ccp import CCPLogic
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.coordination import Assignment, compute_threshold, get_reach_cost
from ostlab.spec.events import TOPIC_DELIVERED, ListSink
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import generate_scenario, parse_scenario
from ostlab.spec.world import Area, get_distance

SEEDS = range(40)


def small(seed: int, agents: int = 3, objects: int = 4):
    return generate_scenario(agents=agents, objects=objects, seed=seed, nmax=3, area=Area(10, 6))


def replicas_differ(sink: ListSink) -> bool:
    """The plain oracle: two agents' schedule records are not equal."""
    scheds = [r["schedule"] for r in sink.of("schedule")]
    return any(s != scheds[0] for s in scheds)


def run_mutant(scenario, logic_cls=CCPLogic, engine_cls=Engine) -> ListSink:
    sink = ListSink()
    e = engine_cls(scenario, RunOptions(keyframe_interval=5), sink)
    if logic_cls is not CCPLogic:
        e.logic = logic_cls(e)
        e.tables = e._bind_tables()
        for a in e.agents:
            e.logic.init_agent(a)
    e.run()
    return sink


# -- a channel that loses one selection message -------------------------------------------------

class LossyEngine(Engine):
    """Test-only channel: the first ``select`` delivery of round 0 to agent 1 is lost."""

    def _deliver(self) -> None:
        for a in self.agents:
            a.inbox = []
        for msg in self.pending.pop(self.step_no, []):
            for r in msg.recipients:
                if msg.kind == "select" and msg.payload["round"] == 0 and r == 1 and msg.sender == 0:
                    continue  # lost
                self.agents[r].inbox.append(msg)
                self.messages_delivered += 1
                self.emit(TOPIC_DELIVERED, {"step": self.step_no, "id": msg.id, "kind": msg.kind,
                                            "from": msg.sender, "to": r})


def test_R1621_lossy_channel_schedule_inconsistency_found():
    caught = 0
    for seed in SEEDS:
        s = small(seed)
        sink = run_mutant(s, engine_cls=LossyEngine)
        found = check_schedule_consistency(sink.events, s)
        if replicas_differ(sink):
            assert any(v.rule == "R1621" for v in found), seed
            assert any(v.rule == "R1622" for v in found), seed
            caught += 1
    assert caught >= 3  # the mutant really does make replicas diverge, and each time it is caught


# -- a tie-break that depends on the agent's own position in its list ---------------------------

_ME: list[int] = []


def own_first_assignment(state, object_id):
    """Mutant R705: among equal reach costs the deciding agent ranks itself first."""
    me = _ME[-1]
    obj = state.objects[object_id]
    ranked = sorted(state.cost, key=lambda j: (get_reach_cost(state, object_id, j), j != me, j))
    agents = tuple(sorted(ranked[:obj.agents_needed]))
    start = compute_threshold(state, object_id)
    finish = start + get_distance(obj.location, obj.destination)
    for j in agents:
        state.cost[j], state.location[j] = finish, obj.destination
    state.unscheduled.remove(object_id)
    a = Assignment(object_id, agents, start, finish)
    state.assignments.append(a)
    return a


class OwnFirstLogic(CCPLogic):
    def action_close_round(self, a):
        _ME.append(a.id)
        try:
            return super().action_close_round(a)
        finally:
            _ME.pop()


def test_R1621_R1644_own_position_tie_break_inconsistency_found(monkeypatch):
    monkeypatch.setattr(ccp_module, "process_assignment", own_first_assignment)
    caught = 0
    for seed in SEEDS:
        s = small(seed, agents=4, objects=3)
        sink = run_mutant(s, logic_cls=OwnFirstLogic)
        if replicas_differ(sink):
            found = check_all(sink.events, s)
            assert any(v.rule == "R1621" for v in found["schedule-consistency"]), seed
            assert any(v.rule == "R1644" for v in found["cost-balance"]), seed
            caught += 1
    assert caught >= 3


# -- an executor that lifts with one agent too few (mutated stream) ----------------------------

def test_R1631_lift_with_one_agent_too_few_found():
    for seed in SEEDS:
        s = small(seed)
        big = [o for o in s.objects if o.agents_needed >= 2]
        if big:
            break
    sink = ListSink()
    run_scenario(s, RunOptions(keyframe_interval=0), sink)
    assert check_safety(sink.events, s) == []
    events = copy.deepcopy(sink.events)
    target = big[0].id
    for topic, step, rec in events:
        if topic == "object" and rec["object"] == target and rec["event"] == "pickup":
            rec["agents"] = rec["agents"][1:]
    found = check_safety(events, s)
    assert [v.rule for v in found] == ["R1631"] and f"object {target} moved with" in found[0].message


# -- an off-by-one in the carry cost -----------------------------------------------------------

def carry_plus_one(state, object_id):
    """Mutant R705: the replica thinks carrying takes one step more than it does."""
    obj = state.objects[object_id]
    from ostlab.spec.coordination import compute_assigned_agents

    start = compute_threshold(state, object_id)
    finish = start + get_distance(obj.location, obj.destination) + 1
    agents = compute_assigned_agents(state, object_id)
    for j in agents:
        state.cost[j], state.location[j] = finish, obj.destination
    state.unscheduled.remove(object_id)
    a = Assignment(object_id, agents, start, finish)
    state.assignments.append(a)
    return a


def test_R1623_R1645_off_by_one_carry_cost_found(monkeypatch):
    monkeypatch.setattr(ccp_module, "process_assignment", carry_plus_one)
    s = small(1)
    sink = run_mutant(s)
    found = check_all(sink.events, s)
    timing = [v for v in found["schedule-consistency"] if v.rule == "R1623"]
    assert timing and all("predicted" in v.message for v in timing)
    assert any(v.rule == "R1645" for v in found["cost-balance"])


# -- hand-made streams -------------------------------------------------------------------------

TWO_BY_TWO = parse_scenario({
    "format": "ostlab-scenario/1", "agents": 2, "area": {"width": 6, "height": 2},
    "objects": [{"location": [1, 0], "destination": [1, 1], "agents_needed": 2},
                {"location": [4, 0], "destination": [4, 1], "agents_needed": 2}],
})


def _goto(step, agent, target_state, event):
    return ("fsa", step, {"step": step, "agent": agent, "module": "agent", "from": "?", "event": event,
                          "to": target_state})


def crossed_replicas() -> list:
    """Two agents whose replicas order the two objects differently: each waits at its first."""
    sched0 = [{"object": 0, "agents": [0, 1], "start": 5, "finish": 6},
              {"object": 1, "agents": [0, 1], "start": 9, "finish": 10}]
    sched1 = [sched0[1], sched0[0]]
    ev = [("schedule", 3, {"step": 3, "agent": 0, "schedule": sched0, "makespan": 10}),
          ("schedule", 3, {"step": 3, "agent": 1, "schedule": sched1, "makespan": 10})]
    for a in (0, 1):
        ev += [_goto(3, a, "DECISION", "schedule_complete"), _goto(3, a, "HELPING", "next_object")]
    ev += [_goto(5, 0, "WAITING", "reach"), _goto(5, 1, "WAITING", "reach")]
    ev.append(("summary", 60, {"verdict": "did_not_terminate", "budget": 59}))
    return ev


def test_R1611_R1613_wait_for_cycle_found():
    found = check_deadlock_freedom(crossed_replicas(), TWO_BY_TWO)
    cycles = [v for v in found if "wait-for cycle" in v.message]
    assert len(cycles) == 1 and cycles[0].agents == (0, 1) and cycles[0].step == 5
    assert any("no progress" in v.message for v in found)  # R1612: 55 silent steps > B


def test_R1611_a_lasting_wait_for_cycle_is_reported_once():
    """R1611: a cycle that outlasts B is one violation, when B is passed, however many steps it lasts after
    (and not again at the trace's end)."""
    b = compute_progress_bound(TWO_BY_TWO)
    ev = crossed_replicas()
    summary = ev.pop()
    ev += [_goto(5 + b + 1, 0, "WAITING", "reach"), _goto(5 + b + 2, 1, "WAITING", "reach"),
           ("summary", 5 + b + 10, dict(summary[2], budget=5 + b + 9))]
    cycles = [v for v in check_deadlock_freedom(ev, TWO_BY_TWO) if "wait-for cycle" in v.message]
    assert len(cycles) == 1 and cycles[0].step == 5 and "lasted more than B" in cycles[0].message


def test_R1612_silence_bound_is_tight_enough_to_matter():
    b = compute_progress_bound(TWO_BY_TWO)
    quiet = [("fsa", 1, {"step": 1, "agent": 0, "module": "agent", "from": "SEARCHING", "event": "search_complete",
                         "to": "SEARCHING"}), ("summary", 2 + b, {"verdict": "finished"})]
    assert [v.rule for v in check_deadlock_freedom(quiet, TWO_BY_TWO)] == ["R1613"]
    quiet[-1] = ("summary", 1 + b, {"verdict": "finished"})
    assert check_deadlock_freedom(quiet, TWO_BY_TWO) == []


def test_R1613_engine_reported_deadlock_is_a_violation():
    found = check_deadlock_freedom([("summary", 9, {"verdict": "deadlock", "detail": {"waiting": []}})], TWO_BY_TWO)
    assert [v.step for v in found] == [9]


def test_R1615_unfinished_run_found():
    found = check_termination(crossed_replicas(), TWO_BY_TWO)
    assert {v.agents for v in found if "never reached" in v.message} == {(0,), (1,)}
    assert sum("never delivered" in v.message for v in found) == 2


def test_R1633_R1634_message_causality_found():
    sent = ("message_sent", 4, {"step": 4, "id": 0, "kind": "found", "from": 0, "to": [1], "payload": {"object": 0}})
    good = ("message_delivered", 5, {"step": 5, "id": 0, "kind": "found", "from": 0, "to": 1})
    assert check_safety([sent, good], TWO_BY_TWO) == []
    early = ("message_delivered", 4, {"step": 4, "id": 0, "kind": "found", "from": 0, "to": 1})
    ghost = ("message_delivered", 5, {"step": 5, "id": 7, "kind": "found", "from": 0, "to": 1})
    assert [v.rule for v in check_safety([sent, early], TWO_BY_TWO)] == ["R1633"]
    assert [v.rule for v in check_safety([ghost], TWO_BY_TWO)] == ["R1633"]
    assert [v.rule for v in check_safety([sent, good, good], TWO_BY_TWO)] == ["R1634"]


def test_R1632_agent_in_two_states_found():
    ev = [("fsa", 1, {"step": 1, "agent": 0, "module": "agent", "from": "SEARCHING", "event": "all_searched",
                      "to": "SELECTING"}),
          ("fsa", 2, {"step": 2, "agent": 0, "module": "agent", "from": "SEARCHING", "event": "all_searched",
                      "to": "SELECTING"})]
    found = check_safety(ev, TWO_BY_TWO)
    assert [v.rule for v in found] == ["R1632"] and "while in SELECTING" in found[0].message
    bad_row = [("fsa", 1, {"step": 1, "agent": 0, "module": "agent", "from": "SEARCHING", "event": "arrive",
                           "to": "FINISH"})]
    assert "not a row" in check_safety(bad_row, TWO_BY_TWO)[0].message


def test_R1602_malformed_records_are_bad_input():
    from ostlab.spec.errors import InputError

    with pytest.raises(InputError, match="lacks field 'kind'"):
        check_safety([("message_sent", 1, {"id": 0, "from": 0, "to": [1]})], TWO_BY_TWO)


@pytest.mark.skipif("hcp" not in PROTOCOLS, reason="HCP (chapter 13) has not landed on this branch yet")
def test_R1613_hcp_without_deadlock_handling_deadlock_found():
    from hypothesis import find

    from ostlab.properties import scenarios

    def deadlocks(s):
        sink = ListSink()
        run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "none"),)), sink)
        return bool(check_deadlock_freedom(sink.events, s))

    from hypothesis import settings

    s = find(scenarios(min_agents=2, max_agents=3, min_objects=2, max_objects=3, max_width=6, max_height=3),
             deadlocks, settings=settings(database=None, max_examples=300))
    assert s.agents >= 2 and sum(o.agents_needed >= 2 for o in s.objects) >= 2  # two requesters wait


# -- stream mutations for the remaining rules ---------------------------------------------------

def reference_run(seed: int = 3, agents: int = 3, objects: int = 5):
    s = small(seed, agents, objects)
    sink = ListSink()
    run_scenario(s, RunOptions(keyframe_interval=0), sink)
    assert all(not v for v in check_all(sink.events, s).values())
    return s, sink.events


def _decisions(events, agent):
    return [r for t, _, r in events if t == "decision" and r["agent"] == agent]


def test_R1642_wrong_own_selection_found():
    hits = 0
    for seed in range(6):
        s, events = reference_run(seed)
        events = copy.deepcopy(events)
        first = _decisions(events, 0)[0]
        mine = [p for p in first["selections"] if p[0] == 0][0]
        mine[1] = next(o.id for o in s.objects if o.id != mine[1])
        hits += any(v.rule == "R1642" for v in check_cost_balance(events, s))
    assert hits >= 4  # not every other object costs strictly more, but most do


def test_R1643_wrong_opt_found():
    hits = 0
    for seed in range(6):
        s, events = reference_run(seed)
        events = copy.deepcopy(events)
        first = _decisions(events, 0)[0]
        others = sorted({o for _, o in first["selections"]} - {first["opt"]})
        if others:
            first["opt"] = others[0]
            hits += any(v.rule == "R1643" for v in check_cost_balance(events, s))
    assert hits >= 2


def test_R1641_replica_reconstruction_uses_search_positions_and_episodes():
    s, events = reference_run()
    # without search_done messages the sweep ends (R403) stand in, which is where searches end
    quiet = [e for e in events if not (e[0] == "message_sent" and e[2]["kind"] == "search_done")]
    assert check_cost_balance(quiet, s) == []
    # a wrong reported position makes the recorded decisions disagree with the replica
    hits = 0
    for seed in range(6):
        s, events = reference_run(seed)
        moved = copy.deepcopy(events)
        for t, _, r in moved:
            if t == "message_sent" and r["kind"] == "search_done" and r["from"] == 0:
                r["payload"]["position"] = [s.area.width - 1 - r["payload"]["position"][0], s.area.height - 1]
        hits += bool(check_cost_balance(moved, s))
    assert hits >= 3
    # ccp-batch: one episode per batch, each starting from its own base cost
    if "ccp-batch" in PROTOCOLS:
        s = small(2, agents=3, objects=6)
        sink = ListSink()
        run_scenario(s, RunOptions(protocol="ccp-batch", extra=(("batch_size", 2),)), sink)
        assert len(sink.of("schedule")) > 3 and check_cost_balance(sink.events, s) == []


def test_R1645_R1646_inflated_finish_found():
    s, events = reference_run()
    events = copy.deepcopy(events)
    last = _decisions(events, 1)[-1]
    last["finish"] += 10 * s.area.diameter
    rules = {v.rule for v in check_cost_balance(events, s)}
    assert {"R1645", "R1646"} <= rules


def test_R1624_R1625_out_of_order_execution_found():
    s, events = reference_run(seed=5, agents=2, objects=5)
    events = copy.deepcopy(events)
    pickups = [r for t, _, r in events if t == "object" and r["event"] == "pickup" and 0 in r["agents"]]
    assert len(pickups) >= 2
    pickups[0]["agents"], pickups[1]["agents"] = pickups[1]["agents"], pickups[0]["agents"]
    pickups[0]["object"], pickups[1]["object"] = pickups[1]["object"], pickups[0]["object"]
    assert "R1624" in {v.rule for v in check_schedule_consistency(events, s)}
    s, events = reference_run(seed=5, agents=2, objects=5)
    events = [(t, st + 1, r) if t == "fsa" and r["to"] == "FINISH" and r["agent"] == 0 and r["module"] == "agent"
              else (t, st, r) for t, st, r in events]
    assert [v.rule for v in check_schedule_consistency(events, s)] == ["R1625"]


def test_R1601_a_violation_names_property_rule_step_agents_and_evidence():
    s, events = reference_run()
    events = copy.deepcopy(events)
    pickup = next(r for t, _, r in events if t == "object" and r["event"] == "pickup")
    pickup["agents"] = []
    v = check_safety(events, s)[0]
    assert (v.property, v.rule, v.step) == ("safety", "R1631", pickup["step"])
    assert v.to_json()["evidence"] == {"carriers": [], "needed": s.objects[pickup["object"]].agents_needed}
    assert str(v).startswith(f"safety (R1631) at step {pickup['step']}")


def _run_r1333_without_a_scheme():
    """R1333's scenario (two agents, two objects needing both) run by HCP `none`: (scenario, sink)."""
    s = parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                        "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                                    {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]})
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "none"),)), sink)
    return s, sink


def test_R1611_help_wait_for_cycle_found_from_messages_alone():
    """R1611, R1613: HCP `none` on R1333's scenario: the cycle shows without the run's own verdict."""
    if "hcp" not in PROTOCOLS:
        pytest.skip("HCP has not landed")
    s, sink = _run_r1333_without_a_scheme()
    events = [e for e in sink.events if e[0] != "summary"]  # another implementation might not say
    found = check_deadlock_freedom(events, s)
    assert [v.agents for v in found if "help wait-for cycle" in v.message] == [(0, 1)]
    for scheme in ("priority", "timeout"):
        sink = ListSink()
        run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", scheme),)), sink)
        assert check_deadlock_freedom(sink.events, s) == []


def test_R1611_a_help_cycle_names_its_edges_between_its_requesters():
    """R1611: the messages-alone wait-for cycle names each edge R -> Z with the agent outside R's
    group that is in Z's group. On R1333's scenario both agents send `help` at step 11 and nobody
    accepts: the groups are {0} and {1}, so 0 waits for agent 1 held by 1 and 1 for agent 0 held by 0."""
    if "hcp" not in PROTOCOLS:
        pytest.skip("HCP has not landed")
    s, sink = _run_r1333_without_a_scheme()
    helps = [(st, r["from"]) for t, st, r in sink.events if t == "message_sent" and r["kind"] in
             ("help", "accept", "release", "closed")]
    assert helps == [(11, 0), (11, 1)]
    found = [v for v in check_deadlock_freedom(sink.events, s) if "help wait-for cycle" in v.message]
    assert len(found) == 1 and found[0].agents == (0, 1) and found[0].step == 11
    assert found[0].evidence == {"edges": [[0, 1, 1], [1, 0, 0]]}
    assert ("requester 0 waits for agent 1 held by requester 1, requester 1 waits for agent 0 held by "
            "requester 0") in found[0].message


def test_R1613_a_help_cycle_broken_by_a_later_pickup_is_not_a_deadlock():
    """R1613: a messages-alone help cycle (R1611) followed by a pickup did not last to the end of the stream."""
    if "hcp" not in PROTOCOLS:
        pytest.skip("HCP has not landed")
    s, sink = _run_r1333_without_a_scheme()
    events = [e for e in sink.events if e[0] != "summary"]  # the cycle forms at step 11, with both objects found
    help_cycles = [v for v in check_deadlock_freedom(events, s) if "help wait-for cycle" in v.message]
    assert [v.agents for v in help_cycles] == [(0, 1)]  # negative control: with no progress after it, found
    pickup = ("object", 13, {"step": 13, "object": 0, "event": "pickup", "agents": [0, 1], "position": [7, 5]})
    found = check_deadlock_freedom(events + [pickup], s)
    assert [v for v in found if "help wait-for cycle" in v.message] == []


def test_R1643_R1647_wrong_opt_with_the_same_M_is_found():
    """R1647: a wrong Opt whose M_i equals the right one's (only the id tie-break separates them) is a
    violation. Negative control: a check comparing M_i alone would pass these streams."""
    s = generate_scenario(agents=3, objects=6, seed=52, nmax=2, area=Area(8, 6))  # Opt ties (R1876: tie:opt)
    sink = ListSink()
    run_scenario(s, RunOptions(keyframe_interval=0), sink)
    events = sink.events
    assert check_cost_balance(events, s) == []
    equal_m = 0
    for i, (topic, _, r) in enumerate(events):
        if topic != "decision":
            continue
        for other in sorted({o for _, o in r["selections"]} - {r["opt"]}):
            bad = copy.deepcopy(events)
            bad[i][2]["opt"] = other
            found = [v for v in check_cost_balance(bad, s) if v.rule == "R1643"]
            m = [int(x) for x in re.findall(r"M = (\d+)", str(found[0]))] if found else []
            assert found, (i, other)  # every wrong Opt is caught, equal M or not
            if m and m[0] == m[1]:
                equal_m += 1
                assert other > found[0].evidence["best"]  # the id decided: M alone cannot tell them apart
    assert equal_m >= 3


def _consistent_run():
    s = generate_scenario(agents=3, objects=4, seed=1, nmax=3, area=Area(10, 6))
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    assert check_schedule_consistency(sink.events, s) == []
    return s, copy.deepcopy(sink.events)


def test_R1623_a_pickup_by_other_agents_names_exactly_the_agents_that_differ():
    """The violation's agents are the symmetric difference of observed and assigned agents."""
    s, ev = _consistent_run()
    k = next(i for i, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "pickup")
    assigned = set(ev[k][2]["agents"])
    other = next(j for j in range(s.agents) if j not in assigned)
    ev[k][2]["agents"] = sorted((assigned - {min(assigned)}) | {other})
    found = [v for v in check_schedule_consistency(ev, s) if v.rule == "R1623" and "by agents" in v.message]
    assert found and found[0].agents == tuple(sorted({min(assigned), other}))


def test_R1622_an_agent_missing_its_last_decision_is_reported_at_its_last_one():
    """A replica whose decisions are a strict prefix of the first decider's differs at position len."""
    s, ev = _consistent_run()
    mine = [i for i, e in enumerate(ev) if e[0] == "decision" and e[2]["agent"] == 1]
    assert len(mine) >= 2
    last_kept = ev[mine[-2]][1]
    del ev[mine[-1]]
    found = [v for v in check_schedule_consistency(ev, s) if v.rule == "R1622"]
    assert found and found[0].step == last_kept and found[0].evidence["position"] == len(mine) - 1
