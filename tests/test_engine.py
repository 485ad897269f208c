"""Chapters 5 and 8-11: channel, step phases, execution, termination, cost, events."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl import ccp as ccp_module
from ostlab.refimpl import protocols
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.events import TOPICS, ListSink
from ostlab.spec.scenario import Scenario, ScenarioObject, generate_scenario
from ostlab.spec.termination import compute_ccp_bound, compute_step_budget, get_coordination_start
from ostlab.spec.world import Area, get_distance


@st.composite
def small_scenarios(draw, max_agents=5, max_objects=6):
    n = draw(st.integers(1, max_agents))
    m = draw(st.integers(0, max_objects))
    w = draw(st.integers(max(n, 2), 24))
    h = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**16))
    latency = draw(st.integers(1, 3))
    try:
        return generate_scenario(n, m, seed, nmax=n, area=Area(w, h), latency=latency)
    except ValueError:
        return generate_scenario(n, m, seed, nmax=n, area=Area(max(w, n), max(h, 2)), latency=latency)


def run(s, **kw):
    sink = ListSink()
    r = run_scenario(s, RunOptions(**kw), sink)
    return r, sink


# -- chapter 5: channel -------------------------------------------------------------------------
def test_R501_message_kinds_and_counts():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    r, sink = run(s)
    sent = sink.of("message_sent")
    kinds = [m["kind"] for m in sent]
    assert kinds.count("found") == 6
    assert kinds.count("search_done") == 4
    assert kinds.count("select") == 4 * 6  # every agent selects in every round
    for m in sent:
        assert m["to"] == [j for j in range(4) if j != m["from"]]  # broadcast to every other agent
    # search_done after the sender's found messages
    for j in range(4):
        mine = [m["kind"] for m in sent if m["from"] == j and m["kind"] != "select"]
        assert mine[-1] == "search_done" and mine.count("search_done") == 1


def test_R502_agents_keep_private_knowledge():
    s = generate_scenario(3, 4, 8, area=Area(30, 10))
    e = Engine(s)
    e.run()
    mems = [a.mem for a in e.agents]
    assert all(mems[0]["known"] is not m["known"] for m in mems[1:])
    assert all(mems[0]["replica"] is not m["replica"] for m in mems[1:])


@given(small_scenarios())
def test_R503_R504_delivery_after_latency_in_send_order(s):
    r, sink = run(s)
    sent = {m["id"]: m for m in sink.of("message_sent")}
    delivered = sink.of("message_delivered")
    assert len(delivered) == sum(len(m["to"]) for m in sent.values())
    assert [m["id"] for m in sink.of("message_sent")] == sorted(sent)
    for d in delivered:
        m = sent[d["id"]]
        assert d["step"] == m["step"] + s.latency == m["deliver_at"] and d["to"] in m["to"]
    order = [(d["step"], d["id"], d["to"]) for d in delivered]
    assert order == sorted(order)


# -- chapter 6: the step ------------------------------------------------------------------------
def test_R606_positions_change_only_in_the_move_phase():
    s = generate_scenario(2, 2, 4, area=Area(12, 6))
    e = Engine(s)
    positions = [a.position for a in e.agents]
    e._deliver()
    for a in e.agents:
        e.logic.begin_step(a)
        for m in e.protocol.modules:
            e.run_module(a, m.name)
    assert [a.position for a in e.agents] == positions
    e._move_phase()
    assert [a.position for a in e.agents] != positions


def _pickup_vs_prediction(sink):
    sched = sink.of("schedule")[0]["schedule"]
    obj = sink.of("object")
    pick = {o["object"]: (o["step"], o["agents"]) for o in obj if o["event"] == "pickup"}
    dl = {o["object"]: (o["step"], o["agents"]) for o in obj if o["event"] == "delivered"}
    return [(e["object"], e["start"], e["finish"], pick.get(e["object"]), dl.get(e["object"]))
            for e in sched if pick.get(e["object"]) != (e["start"], e["agents"])
            or dl.get(e["object"]) != (e["finish"], e["agents"])]


def test_R607_settle_phase_is_needed_for_exact_timing(monkeypatch):
    """Negative control: without the settle phase, observed times drift from the schedule."""
    s = generate_scenario(10, 20, 0)
    _, sink = run(s)
    assert _pickup_vs_prediction(sink) == []
    original = Engine.run_module

    def no_settle(self, agent, module, _depth=[0]):
        return original(self, agent, module)

    def step_without_settle(self):
        interval = self.options.keyframe_interval
        if interval and self.step_no % interval == 0:
            self.emit("keyframe", self.keyframe())
        self._deliver()
        for a in self.agents:
            self.logic.begin_step(a)
            for m in self.protocol.modules:
                self.run_module(a, m.name)
        self._move_phase()
        self.step_no += 1
        return self

    monkeypatch.setattr(Engine, "step", step_without_settle)
    _, sink2 = run(s)
    assert _pickup_vs_prediction(sink2) != []


# -- chapters 8 and 10: execution and cost ------------------------------------------------------
@given(small_scenarios())
def test_R1002_observed_pickup_and_delivery_equal_the_prediction(s):
    r, sink = run(s)
    assert r.summary["verdict"] == "finished"
    scheds = sink.of("schedule")
    assert len(scheds) == s.agents
    assert all(x["schedule"] == scheds[0]["schedule"] for x in scheds)
    assert _pickup_vs_prediction(sink) == []
    assert r.summary["makespan"] == scheds[0]["makespan"]


def test_R1002_default_scenario_times_equal_prediction():
    r, sink = run(generate_scenario(10, 20, 0))
    assert _pickup_vs_prediction(sink) == [] and r.summary["makespan"] == sink.of("schedule")[0]["makespan"]


def test_R702_coordination_starts_together_at_S():
    s = generate_scenario(5, 7, 2, area=Area(50, 20), latency=2)
    r, sink = run(s)
    S = get_coordination_start(s)
    starts = [x for x in sink.of("fsa") if x["event"] == "all_searched" and x["module"] == "comm"]
    assert sorted(x["agent"] for x in starts) == list(range(5)) and {x["step"] for x in starts} == {S}
    assert r.summary["coordination_start"] == S
    assert r.summary["coordination_end"] == S + 7 * 2
    decisions = sink.of("decision")
    assert sorted({d["step"] for d in decisions}) == [S + (k + 1) * 2 for k in range(7)]


def test_R801_R805_objects_move_only_with_enough_carriers():
    s = generate_scenario(4, 8, 6, area=Area(30, 14))
    e = Engine(s, RunOptions(keyframe_interval=1))
    sink = ListSink()
    e.sink = sink
    e.run()
    frames = sink.of("keyframe")
    for k0, k1 in zip(frames, frames[1:]):
        for o0, o1 in zip(k0["objects"], k1["objects"]):
            if o0["position"] != o1["position"]:
                carriers = [a for a in k1["agents"] if a["position"] == o1["position"] and a["target"] == o1["id"]]
                assert len(carriers) >= s.objects[o1["id"]].agents_needed


def test_R805_moving_with_too_few_carriers_is_a_bug(monkeypatch):
    from ostlab.spec.errors import InterpreterBug

    class Eager(ccp_module.CCPLogic):
        def event_enough_agents(self, a):  # lifts as soon as one agent is there
            obj = self.engine.object_by_key[a.target]
            return not obj.delivered and obj.position == obj.location and self.engine.committed.get(a.target, 0) >= 1

    monkeypatch.setitem(protocols.LOGICS, "ccp", Eager)
    s = Scenario(agents=2, objects=(ScenarioObject(0, (3, 0), (8, 0), 2),), area=Area(10, 2))
    with pytest.raises(InterpreterBug, match="moved with carriers"):
        run_scenario(s)


def test_R802_R803_R804_cooperative_cycle_of_one_object():
    s = Scenario(agents=2, objects=(ScenarioObject(0, (3, 0), (8, 0), 2),), area=Area(10, 2))
    r, sink = run(s)
    motion = [(x["agent"], x["from"], x["to"]) for x in sink.of("fsa") if x["module"] == "motion"]
    for j in (0, 1):
        seq = [(f, t) for a, f, t in motion if a == j]
        assert seq == [("SWEEPING", "IDLE"), ("IDLE", "DECISION"), ("DECISION", "HELPING"), ("HELPING", "WAITING"),
                       ("WAITING", "MOVING"), ("MOVING", "DECISION"), ("DECISION", "FINISH")]
    ev = [(o["event"], o["agents"]) for o in sink.of("object")]
    assert ev[-2:] == [("pickup", [0, 1]), ("delivered", [0, 1])]


def test_R806_R1001_cost_is_the_finish_step_and_makespan_the_max():
    s = generate_scenario(3, 5, 9, area=Area(30, 10))
    r, sink = run(s)
    fin = {x["agent"]: x["step"] for x in sink.of("fsa") if x["module"] == "motion" and x["to"] == "FINISH"}
    assert {a["id"]: a["cost"] for a in r.summary["agents"]} == fin
    assert r.summary["makespan"] == max(fin.values())
    assert r.summary["steps"] == r.summary["makespan"] + 1


# -- chapter 9: termination ---------------------------------------------------------------------
@given(small_scenarios())
def test_R902_R903_makespan_within_the_bound_and_budget(s):
    r, _ = run(s)
    assert r.summary["makespan"] <= compute_ccp_bound(s) < compute_step_budget(s) == r.summary["budget"]


def test_R901_all_finished_but_undelivered_is_stranded(monkeypatch):
    class Forgetful(ccp_module.CCPLogic):
        def action_adopt_schedule(self, a):
            super().action_adopt_schedule(a)
            last = a.mem["schedule"][-1][0]
            a.mem["tasks"] = [k for k in a.mem["tasks"] if k != last]

    monkeypatch.setitem(protocols.LOGICS, "ccp", Forgetful)
    r, _ = run(generate_scenario(3, 4, 1, area=Area(30, 10)))
    assert r.summary["verdict"] == "stranded" and len(r.summary["detail"]["undelivered"]) == 1
    assert r.summary["terminated"] is False


def test_R903_R904_budget_exhausted_names_agents():
    r, _ = run(generate_scenario(3, 4, 1, area=Area(30, 10)), budget=5)
    assert r.summary["verdict"] == "did_not_terminate" and r.summary["makespan"] is None
    stuck = r.summary["detail"]["stuck"]
    assert [x["agent"] for x in stuck] == [0, 1, 2] and all(x["state"] == "SEARCHING" for x in stuck)


def test_R905_a_lost_search_done_is_a_deadlock_not_a_hang():
    class Lossy(Engine):
        def send(self, sender, kind, payload, recipients=None):
            if kind == "search_done" and sender.id == 1:
                recipients = (0,)  # agent 2 never hears that agent 1 finished
            return super().send(sender, kind, payload, recipients)

    s = generate_scenario(3, 4, 1, area=Area(30, 10))
    r = Lossy(s).run()
    assert r.summary["verdict"] == "deadlock"
    assert r.summary["steps"] < compute_step_budget(s) // 4
    assert 2 in [w["agent"] for w in r.summary["detail"]["waiting"]]


# -- chapter 11: events -------------------------------------------------------------------------
def test_R1101_R1108_topics_steps_and_order():
    s = generate_scenario(3, 4, 2, area=Area(30, 10))
    r, sink = run(s, keyframe_interval=7)
    assert {t for t, _, _ in sink.events} == set(TOPICS) - {"fault"}  # R2015: fault only with faults
    steps = [st for t, st, _ in sink.events]
    assert steps == sorted(steps)
    for t, st, rec in sink.events:
        if t != "summary":
            assert rec["step"] == st
    rank = {"keyframe": 0, "message_delivered": 1}
    by_step: dict[int, list[int]] = {}
    for t, st, _ in sink.events:
        by_step.setdefault(st, []).append(rank.get(t, 2))
    assert all(v == sorted(v) for v in by_step.values())
    assert sink.events[-1][0] == "summary"


def test_R1102_fsa_records_have_the_documented_fields():
    _, sink = run(generate_scenario(2, 2, 2, area=Area(20, 10)))
    base = {"step", "agent", "module", "from", "event", "to"}
    # R1215 (TRACE.md): motion rows also carry the motion target, for replay --at.
    assert all(set(r) == base | ({"target"} if r["module"] == "motion" else set()) for r in sink.of("fsa"))
    assert {r["module"] for r in sink.of("fsa")} == {"search", "comm", "motion", "agent"}


def test_R1103_R1104_message_and_object_records():
    s = generate_scenario(3, 3, 4, area=Area(30, 10))
    _, sink = run(s)
    for m in sink.of("message_sent"):
        assert set(m) == {"step", "id", "kind", "from", "to", "deliver_at", "payload"}
        if "object" in m["payload"]:
            assert 0 <= m["payload"]["object"] < 3
    for o in sink.of("object"):
        assert set(o) == {"step", "object", "event", "agents", "position"}
        assert o["agents"] == sorted(o["agents"])
    events = [(o["object"], o["event"]) for o in sink.of("object")]
    for i in range(3):
        assert [e for x, e in events if x == i] == ["found", "pickup", "delivered"]


def test_R1105_decisions_and_schedules_agree_across_agents():
    s = generate_scenario(4, 5, 4, area=Area(40, 10))
    _, sink = run(s)
    dec = sink.of("decision")
    assert len(dec) == 4 * 5
    by_round: dict[int, set] = {}
    for d in dec:
        by_round.setdefault(d["round"], set()).add((d["opt"], tuple(d["assigned"]), d["start"], d["finish"]))
    assert all(len(v) == 1 for v in by_round.values())
    sched = sink.of("schedule")[0]["schedule"]
    assert [e["object"] for e in sched] == [next(iter(by_round[k]))[0] for k in range(5)]


def test_R1106_keyframes_at_multiples_of_the_interval():
    s = generate_scenario(2, 2, 2, area=Area(20, 10))
    r, sink = run(s, keyframe_interval=10)
    frames = sink.of("keyframe")
    assert [f["step"] for f in frames] == list(range(0, r.summary["steps"], 10))
    assert frames[0]["agents"][0]["position"] == list(s.base)
    assert all(o["status"] == "waiting" for o in frames[0]["objects"])


def test_R1107_summary_record():
    r, sink = run(generate_scenario(2, 2, 2, area=Area(20, 10)))
    assert sink.of("summary") == [r.summary]
    for key in ("verdict", "terminated", "makespan", "steps", "budget", "protocol", "objects", "delivered",
                "messages", "agents", "search_time", "coordination_start", "coordination_end"):
        assert key in r.summary
    assert [a["id"] for a in r.summary["agents"]] == [0, 1]
    assert all(set(a) >= {"id", "cost", "state", "objects", "search_end"} for a in r.summary["agents"])
