"""Chapter 20.2-20.4: the guarantees the spec claims under faults, over generated fault schedules,
and the documented non-guarantees, each shown by finding the violation.

The predicates here read a run's events (a ``ListSink``); they are the fault-aware counterparts
of the trace predicates of chapter 16.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import VERDICTS, ListSink
from ostlab.spec.faults import DEFAULT_HEARTBEAT, PROTOCOL_MESSAGE_KINDS, FaultSchedule, parse_fault_schedule
from ostlab.spec.scenario import Scenario, generate_scenario
from ostlab.spec.world import Area

F = "ostlab-faults/1"
KINDS = ("found", "search_done", "select")


# -- strategies ---------------------------------------------------------------------------------
@st.composite
def small_scenarios(draw, min_agents=1, max_agents=4, max_objects=5):
    """Small scenarios (shrinking towards few agents and objects on a small map)."""
    if not 1 <= min_agents <= max_agents:
        raise ValueError("need 1 <= min_agents <= max_agents")
    n = draw(st.integers(min_agents, max_agents))
    m = draw(st.integers(0, max_objects))
    w = draw(st.integers(max(n, 4), 20))
    h = draw(st.integers(2, 10))
    latency = draw(st.integers(1, 2))
    seed = draw(st.integers(0, 2**16))
    return generate_scenario(n, m, seed, nmax=n, area=Area(w, h), latency=latency)


def owners_of(s: Scenario) -> list[int]:
    return [next(j for j, r in enumerate(s.subareas) if r.contains(o.location))
            for o in sorted(s.objects, key=lambda o: o.id)]


def selectors(draw, n: int, finite: bool, kinds: tuple[str, ...] = KINDS) -> dict:
    sel: dict = {}
    if draw(st.booleans()):
        sel["kind"] = draw(st.sampled_from(kinds))
    if n > 1 and draw(st.booleans()):
        sel["from"] = draw(st.integers(0, n - 1))
    if n > 1 and draw(st.booleans()):
        sel["to"] = draw(st.integers(0, n - 1))
        if sel.get("from") == sel["to"]:
            del sel["to"]
    if finite or not sel or draw(st.booleans()):
        sel["nth"] = draw(st.integers(0, 6))
    return sel


@st.composite
def fault_schedules(draw, scenario: Scenario, kinds=("drop", "delay", "duplicate", "reorder", "crash", "miss",
                                                      "random"), min_entries=0, max_entries=2, max_loss=0.3,
                    finite_drops=False, min_step=0, max_step=250, protocol="ccp"):
    """Fault schedules for ``scenario`` using only the fault ``kinds`` (R2002).

    Every list has ``min_entries`` to ``max_entries`` entries (crashes and misses as many as the
    scenario allows); crashes happen in steps ``min_step`` to ``max_step``.
    """
    if not 0 <= min_entries <= max_entries or not 0 <= max_loss <= 1 or not 0 <= min_step <= max_step:
        raise ValueError("need 0 <= min_entries <= max_entries, 0 <= max_loss <= 1, 0 <= min_step <= max_step")
    n = scenario.agents
    doc: dict = {"format": F}
    for kind in ("drop", "delay", "duplicate"):
        if kind in kinds:
            entries = []
            for _ in range(draw(st.integers(min_entries, max_entries))):
                e = selectors(draw, n, finite=finite_drops and kind == "drop",
                              kinds=PROTOCOL_MESSAGE_KINDS[protocol])
                if kind == "delay":
                    e["by"] = draw(st.integers(1, 4))
                if kind == "duplicate":
                    e["copies"] = draw(st.integers(1, 2))
                    e["after"] = draw(st.integers(0, 5))
                entries.append(e)
            if entries:
                doc[kind] = entries
    if "reorder" in kinds:
        doc["reorder"] = [{"step": draw(st.integers(0, 200))}
                          for _ in range(draw(st.integers(min_entries, max_entries)))]
    if "crash" in kinds and n > 1:
        size = min(max_entries, n - 1)
        victims = draw(st.lists(st.integers(0, n - 1), unique=True, min_size=min(min_entries, size), max_size=size))
        doc["crash"] = [{"agent": j, "step": draw(st.integers(min_step, max_step))} for j in victims]
    if "miss" in kinds and scenario.objects:
        owners = owners_of(scenario)
        size = min(max_entries, len(owners))
        ids = draw(st.lists(st.integers(0, len(owners) - 1), unique=True, min_size=min(min_entries, size),
                            max_size=size))
        doc["miss"] = [{"agent": owners[i], "object": i} for i in ids]
    if "random" in kinds and draw(st.integers(0, 3)) > 0:
        doc["random"] = {"seed": draw(st.integers(0, 2**16)),
                         "loss": draw(st.sampled_from([0.0, 0.05, 0.15, max_loss])),
                         "duplicate": draw(st.sampled_from([0.0, 0.1, 0.3])),
                         "delay_max": draw(st.integers(0, 3)),
                         "reorder": draw(st.sampled_from([0.0, 0.5]))}
        if "drop" not in kinds:
            doc["random"]["loss"] = 0.0
        if "delay" not in kinds:
            doc["random"]["delay_max"] = 0
        if "duplicate" not in kinds:
            doc["random"]["duplicate"] = 0.0
        if "reorder" not in kinds:
            doc["random"]["reorder"] = 0.0
    return parse_fault_schedule(doc)


# -- running and predicates ---------------------------------------------------------------------
def run(s: Scenario, schedule: FaultSchedule | None = None, **options):
    sink = ListSink()
    r = run_scenario(s, RunOptions(faults=schedule, extra=tuple(sorted(options.items()))), sink)
    return r.summary, sink


def crash_steps(schedule: FaultSchedule | None) -> dict[int, int]:
    return {c.agent: c.step for c in schedule.crash} if schedule else {}


def get_schedules(sink: ListSink) -> dict[int, dict[int, list]]:
    """epoch -> agent -> the schedule it reported in that epoch."""
    out: dict = {}
    for rec in sink.of("schedule"):
        out.setdefault(rec.get("epoch", 0), {})[rec["agent"]] = rec["schedule"]
    return out


def find_inconsistencies(sink: ListSink) -> list[str]:
    """Schedule consistency (chapter 16): in every epoch every reporting agent has the same schedule."""
    out = []
    for epoch, by_agent in sorted(get_schedules(sink).items()):
        values = {json.dumps(v, sort_keys=True) for v in by_agent.values()}
        if len(values) > 1:
            out.append(f"epoch {epoch}: {len(values)} different schedules among agents {sorted(by_agent)}")
    return out


def get_object_events(sink: ListSink, event: str) -> dict[int, dict]:
    return {o["object"]: o for o in sink.of("object") if o["event"] == event}


def get_final_entries(sink: ListSink) -> dict[int, dict]:
    """object -> its entry in the last epoch whose schedule lists it (the lowest agent's copy)."""
    out: dict = {}
    for epoch, by_agent in sorted(get_schedules(sink).items()):
        for entry in by_agent[min(by_agent)]:
            out[entry["object"]] = dict(entry, epoch=epoch)
    return out


def find_execution_violations(sink: ListSink, exact: bool, epochs: set[int] | None = None) -> list[str]:
    """Execution follows the schedule: exactly its agents; at (exact) or after the predicted times."""
    out = []
    pick, done = get_object_events(sink, "pickup"), get_object_events(sink, "delivered")
    entries = get_final_entries(sink)
    for obj, e in sorted(entries.items()):
        if epochs is not None and e["epoch"] not in epochs:
            continue
        if obj not in done:
            continue
        p, d = pick[obj], done[obj]
        if p["agents"] != e["agents"] or d["agents"] != e["agents"]:
            out.append(f"object {obj}: carried by {p['agents']}, assigned {e['agents']}")
        if exact and (p["step"], d["step"]) != (e["start"], e["finish"]):
            out.append(f"object {obj}: picked/delivered at {p['step']}/{d['step']}, predicted {e['start']}/{e['finish']}")
        if not exact and (p["step"] < e["start"] or d["step"] < e["finish"]):
            out.append(f"object {obj}: picked/delivered at {p['step']}/{d['step']}, before {e['start']}/{e['finish']}")
    return out


def find_order_violations(sink: ListSink) -> list[str]:
    """Each agent picks its objects up in its schedule order (epoch 0)."""
    sched = get_schedules(sink).get(0, {})
    if not sched:
        return []
    entries = sched[min(sched)]
    out = []
    picks = sorted(get_object_events(sink, "pickup").values(), key=lambda o: o["step"])
    for j in sched:
        planned = [e["object"] for e in entries if j in e["agents"]]
        actual = [o["object"] for o in picks if j in o["agents"]]
        if actual != planned[:len(actual)]:
            out.append(f"agent {j}: picked up {actual}, schedule order {planned}")
    return out


def find_safety_violations(sink: ListSink, s: Scenario, crashes: dict[int, int]) -> list[str]:
    """R2050: carriers >= n_i; deliveries after their send; no duplicate but injected; crashed are silent."""
    out = []
    need = {o.id: o.agents_needed for o in s.objects}
    for o in sink.of("object"):
        if o["event"] in ("pickup", "delivered") and len(o["agents"]) < need[o["object"]]:
            out.append(f"object {o['object']} {o['event']} with {o['agents']}")
    sent = {m["id"]: m for m in sink.of("message_sent")}
    seen = set()
    for d in sink.of("message_delivered"):
        m = sent.get(d["id"])
        if m is None or d["step"] < m["step"] + s.latency or d["to"] not in m["to"]:
            out.append(f"delivery {d} without a matching earlier send")
        key = (d["id"], d["to"], d.get("copy", 0))
        if key in seen:
            out.append(f"delivery {d} twice")
        seen.add(key)
        if d["to"] in crashes and d["step"] >= crashes[d["to"]]:
            out.append(f"delivery {d} to a crashed agent")
    for topic, step, rec in sink.events:
        j = rec.get("agent") if topic == "fsa" else rec.get("from") if topic == "message_sent" else None
        if j in crashes and step >= crashes[j]:
            out.append(f"{topic} {rec} after agent {j} crashed")
    return out


def shared_safety(sink: ListSink, s: Scenario) -> list:
    """Chapter 16's safety predicate; a second delivery of a copy the schedule duplicated is not a violation."""
    from ostlab.properties import check_safety

    duplicated = {(f["id"], f["to"]) for f in sink.of("fault") if f["fault"] == "duplicate"}
    return [v for v in check_safety(sink.events, s)
            if not (v.rule == "R1634" and any((i, t) in duplicated for i, t in _copy_keys(v, sink)))]


def _copy_keys(v, sink: ListSink) -> list:
    return [(d["id"], d["to"]) for d in sink.of("message_delivered") if d["step"] == v.step and d.get("copy")]


def shared_consistency(sink: ListSink, s: Scenario) -> list:
    """Chapter 16's schedule-consistency predicate (replicas, decisions, exact execution)."""
    from ostlab.properties import check_schedule_consistency

    return check_schedule_consistency(sink.events, s)


def strip(summary: dict) -> dict:
    """The parts of a summary a fault must not change when the spec says the run is unchanged."""
    return {k: v for k, v in summary.items() if k not in ("messages", "faults")}


def without_fault_events(sink: ListSink) -> list:
    """The protocol's own events."""
    out = []
    for t, step, r in sink.events:
        if t in ("fsa", "object", "decision", "schedule"):
            out.append((t, step, r))
    return out


# -- R2050: always --------------------------------------------------------------------------------
@given(st.data())
@settings(max_examples=max(40, settings().max_examples))
def test_R2050_R2057_every_faulty_run_ends_with_a_verdict_and_stays_safe(data):
    """R2050 for every protocol under any schedule (R2057, R2059: HCP files each message copy once)."""
    s = data.draw(small_scenarios())
    protocol = data.draw(st.sampled_from(["ccp", "ccp", "hcp", "ccp-batch", "ccp-coordinator"]))
    kinds = ("drop", "delay", "duplicate", "reorder", "crash", "miss", "random")
    schedule = data.draw(fault_schedules(s, kinds=kinds, max_loss=0.5, protocol=protocol))
    modes = [{}, {"reliable": True}, {"recover": True}, {"reliable": True, "recover": True}] if protocol == "ccp" else [{}]
    mode = data.draw(st.sampled_from(modes))
    sink = ListSink()
    summary = run_scenario(s, RunOptions(protocol=protocol, faults=schedule, extra=tuple(sorted(mode.items()))),
                           sink).summary
    event(f"verdict {summary['verdict']}")
    assert summary["verdict"] in VERDICTS
    assert summary["steps"] <= summary["budget"] + 1
    assert find_safety_violations(sink, s, crash_steps(schedule)) == []
    if not mode.get("recover"):
        assert shared_safety(sink, s) == []


def test_R2050_negative_control_the_safety_predicate_catches_a_delivery_to_a_crashed_agent():
    s = generate_scenario(3, 3, 1, area=Area(20, 8))
    summary, sink = run(s, parse_fault_schedule({"format": F, "crash": [{"agent": 1, "step": 5}]}))
    assert find_safety_violations(sink, s, {1: 5}) == []
    late = next(d for d in sink.of("message_delivered") if d["step"] > 6)
    sink.events.append(("message_delivered", late["step"], dict(late, to=1)))
    assert find_safety_violations(sink, s, {1: 5})


# -- R2051, R2052: duplication and in-step reordering change nothing ------------------------------
@given(st.data())
def test_R2051_duplication_alone_changes_nothing(data):
    s = data.draw(small_scenarios())
    schedule = data.draw(fault_schedules(s, kinds=("duplicate", "random"), max_entries=3))
    base, base_sink = run(s)
    summary, sink = run(s, schedule)
    assert strip(summary) == strip(base)
    assert without_fault_events(sink) == without_fault_events(base_sink)
    assert shared_consistency(sink, s) == [] and shared_safety(sink, s) == []


@given(st.data())
def test_R2052_reordering_within_a_step_changes_nothing(data):
    s = data.draw(small_scenarios())
    schedule = data.draw(fault_schedules(s, kinds=("reorder", "random"), max_entries=4))
    base, base_sink = run(s)
    summary, sink = run(s, schedule)
    assert strip(summary) == strip(base)
    assert without_fault_events(sink) == without_fault_events(base_sink)
    assert shared_consistency(sink, s) == [] and shared_safety(sink, s) == []


def test_R2051_R2052_negative_control_a_delay_does_change_the_run():
    """The comparison above is not blind: one delayed selection changes the events."""
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    base, base_sink = run(s)
    summary, sink = run(s, parse_fault_schedule({"format": F, "delay": [{"kind": "select", "from": 1, "nth": 0,
                                                                         "by": 1}]}))
    assert without_fault_events(sink) != without_fault_events(base_sink)


# -- R2055: a sensor miss is the run without the missed objects ------------------------------------
@given(st.data())
def test_R2055_a_missed_object_is_as_if_it_did_not_exist(data):
    s = data.draw(small_scenarios(max_objects=5))
    assume(s.objects)
    schedule = data.draw(fault_schedules(s, kinds=("miss",), min_entries=1, max_entries=2))
    missed = sorted(m.object for m in schedule.miss)
    rest = [o for o in s.objects if o.id not in missed]
    reduced = generate_scenario(s.agents, 0, 0, area=s.area, latency=s.latency)
    reduced = Scenario(s.agents, tuple(type(o)(k, o.location, o.destination, o.agents_needed)
                                       for k, o in enumerate(rest)), s.area, s.base, s.sensor_range, s.latency)
    summary, sink = run(s, schedule)
    ref, ref_sink = run(reduced)
    assert summary["verdict"] == "stranded" and summary["detail"]["undelivered"] == missed
    assert [a["cost"] for a in summary["agents"]] == [a["cost"] for a in ref["agents"]]
    key = {o.id: (o.location, o.destination) for o in s.objects}
    ref_key = {o.id: (o.location, o.destination) for o in reduced.objects}
    by_attr = [[(key[e["object"]], e["agents"], e["start"], e["finish"]) for e in x["schedule"]]
               for x in sink.of("schedule")]
    ref_attr = [[(ref_key[e["object"]], e["agents"], e["start"], e["finish"]) for e in x["schedule"]]
                for x in ref_sink.of("schedule")]
    assert by_attr == ref_attr
    assert find_inconsistencies(sink) == [] and shared_consistency(sink, s) == []


# -- R2023: the reliable layer ------------------------------------------------------------------
@given(st.data())
@settings(max_examples=max(30, settings().max_examples))
def test_R2023_reliable_ccp_keeps_its_schedule_under_fair_channel_faults(data):
    s = data.draw(small_scenarios())
    schedule = data.draw(fault_schedules(s, kinds=("drop", "delay", "duplicate", "reorder", "random"),
                                         max_entries=3, finite_drops=True))
    base, base_sink = run(s)
    summary, sink = run(s, schedule, reliable=True)
    event(f"retransmissions > 0: {summary['faults']['reliable']['retransmissions'] > 0}")
    assert summary["verdict"] == "finished", summary.get("detail")
    assert find_inconsistencies(sink) == []
    assert [x["schedule"] for x in sink.of("schedule")] == [x["schedule"] for x in base_sink.of("schedule")]
    assert find_execution_violations(sink, exact=False) == []
    assert find_order_violations(sink) == []
    assert find_safety_violations(sink, s, {}) == [] and shared_safety(sink, s) == []
    assert summary["makespan"] >= base["makespan"]


@given(small_scenarios())
def test_R2023_reliable_without_faults_keeps_the_exact_times(s):
    summary, sink = run(s, None, reliable=True)
    base, _ = run(s)
    assert summary["makespan"] == base["makespan"] and summary["faults"]["reliable"]["retransmissions"] == 0
    assert find_execution_violations(sink, exact=True) == []


def test_R2053_loss_breaks_plain_ccp_consistency_and_the_reliable_layer_repairs_it():
    """R2053 non-guarantee, found: a lost selection makes replicas differ (the negative control of R2023)."""
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    found = None
    for nth in range(12):
        sched = parse_fault_schedule({"format": F, "drop": [{"kind": "select", "from": 0, "to": 1, "nth": nth}]})
        summary, sink = run(s, sched)
        if find_inconsistencies(sink):
            found = sched
            break
    assert found is not None, "no lost selection made the replicas differ"
    assert any(v.rule == "R1621" for v in shared_consistency(sink, s))  # chapter 16's predicate agrees
    summary, sink = run(s, found, reliable=True)
    assert find_inconsistencies(sink) == [] and summary["verdict"] == "finished"
    assert [v for v in shared_consistency(sink, s) if v.rule != "R1623" and v.rule != "R1625"] == []


def test_R2053_a_lost_found_message_leaves_the_object_out_of_one_replica():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    summary, sink = run(s, parse_fault_schedule({"format": F, "drop": [{"kind": "found", "to": 2, "nth": 0}]}))
    sizes = {x["agent"]: len(x["schedule"]) for x in sink.of("schedule")}
    assert sizes.get(2, 0) < max(sizes.values())  # agent 2's replica lacks the object
    assert find_inconsistencies(sink) or summary["verdict"] != "finished"


def test_R2054_delay_is_harmless_until_it_misses_the_step_of_use():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    base, base_sink = run(s)
    start = base["coordination_start"]
    early = [m for m in base_sink.of("message_sent") if m["kind"] == "found" and m["deliver_at"] + 3 <= start]
    assert early
    harmless = parse_fault_schedule({"format": F, "delay": [{"message": early[0]["id"], "by": 3}]})
    summary, sink = run(s, harmless)
    assert strip(summary) == strip(base) and find_inconsistencies(sink) == []
    found = False
    for nth in range(12):  # a selection one step late misses its round (latency 1)
        late = parse_fault_schedule({"format": F, "delay": [{"kind": "select", "from": 0, "to": 1, "nth": nth, "by": 1}]})
        summary, sink = run(s, late)
        if find_inconsistencies(sink):
            found = True
            break
    assert found


def test_R2024_unfair_loss_and_crashes_stop_the_reliable_layer_with_a_verdict():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    unfair = parse_fault_schedule({"format": F, "drop": [{"kind": "select", "from": 0, "to": 1}]})
    summary, _ = run(s, unfair, reliable=True)
    assert summary["verdict"] in ("deadlock", "did_not_terminate")
    crash = parse_fault_schedule({"format": F, "crash": [{"agent": 2, "step": 70}]})
    summary, _ = run(s, crash, reliable=True)
    assert summary["verdict"] == "deadlock" and summary["detail"]["crashed"] == [2]


# -- R2056: crashes without recovery ---------------------------------------------------------------
@given(st.data())
def test_R2056_plain_ccp_survivors_agree_but_a_crash_strands_work(data):
    s = data.draw(small_scenarios(min_agents=2))
    schedule = data.draw(fault_schedules(s, kinds=("crash",), min_entries=1, max_entries=1,
                                         max_step=run(s)[0]["steps"]))
    summary, sink = run(s, schedule)
    assert find_inconsistencies(sink) == []
    crashed = crash_steps(schedule)
    if summary["verdict"] != "finished":
        assert summary["verdict"] in ("stranded", "deadlock")
        assert summary["detail"].get("crashed") == sorted(j for j, t in crashed.items() if t < summary["steps"])


# -- R2030-R2038: crash detection and re-coordination --------------------------------------------
@given(st.data())
@settings(max_examples=max(40, settings().max_examples))
def test_R2038_recovery_after_crashes(data):
    s = data.draw(small_scenarios(min_agents=2))
    base, _ = run(s)
    during_execution = base["coordination_end"] if base["coordination_end"] is not None else 0
    first = data.draw(st.sampled_from([0, min(during_execution, base["steps"])]))
    schedule = data.draw(fault_schedules(s, kinds=("crash", "miss"), max_entries=2, min_step=first,
                                         max_step=base["steps"]))
    summary, sink = run(s, schedule, recover=True)
    crashed = {c.agent: c.step for c in schedule.crash if c.step < summary["steps"]}
    event(f"epochs {summary['faults']['recovery']['epochs']}, verdict {summary['verdict']}")
    assert summary["verdict"] in ("finished", "stranded"), summary.get("detail")
    # R2030: suspicions, exactly at the first check step after each crash, and only of crashed agents
    h, lat = DEFAULT_HEARTBEAT, s.latency
    for f in (f for f in sink.of("fault") if f["fault"] == "suspect"):
        j = f["suspected"]
        assert j in crashed, f"live agent {j} suspected"
        k = -(-crashed[j] // h)
        assert f["step"] == k * h + lat
    assert find_inconsistencies(sink) == []
    assert find_safety_violations(sink, s, crashed) == []
    last = max(get_schedules(sink), default=0)
    assert find_execution_violations(sink, exact=True, epochs={last}) == []
    assert find_execution_violations(sink, exact=False) == []
    # every undelivered object is accounted for (R2036)
    if summary["verdict"] == "stranded":
        rec = summary["faults"]["recovery"]
        found = {o["object"] for o in sink.of("object") if o["event"] == "found"}
        explained = ({m.object for m in schedule.miss} | set(summary["detail"].get("dropped", []))
                     | set(rec["unrecoverable"]) | set(rec["unassignable"]) | ({o.id for o in s.objects} - found))
        assert set(summary["detail"]["undelivered"]) <= explained


def test_R2030_R2032_R2035_a_crash_during_execution_is_recovered():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    base, base_sink = run(s)
    pick = next(o for o in base_sink.of("object") if o["event"] == "pickup" and len(o["agents"]) >= 2)
    victim = pick["agents"][-1]
    sched = parse_fault_schedule({"format": F, "crash": [{"agent": victim, "step": pick["step"] - 1}]})
    plain, _ = run(s, sched)
    assert plain["verdict"] in ("deadlock", "stranded")  # R2056: without recovery the object is stuck
    summary, sink = run(s, sched, recover=True)
    assert summary["verdict"] == "finished"
    assert summary["faults"]["recovery"]["epochs"] == 1
    epochs = get_schedules(sink)
    assert sorted(epochs) == [0, 1] and sorted(epochs[1]) == [j for j in range(4) if j != victim]
    assert all(victim not in e["agents"] for e in epochs[1][min(epochs[1])])
    assert find_execution_violations(sink, exact=True, epochs={1}) == []
    statuses = [m for m in sink.of("message_sent") if m["kind"] == "status"]
    assert sorted(m["from"] for m in statuses) == sorted(epochs[1])


def test_R2032_a_carrier_of_a_dropped_object_puts_it_down():
    """R2032: when a fellow carrier crashes, the survivor's abandonment puts the object down: from the step after
    it the keyframes show it waiting where it was dropped (no longer carried), in both engines."""
    from ostlab.refimpl.fast.engine import run_scenario_fast

    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    _, base_sink = run(s)
    pick = next(o for o in base_sink.of("object") if o["event"] == "pickup" and len(o["agents"]) >= 2)
    victim, survivor = pick["agents"][-1], pick["agents"][0]
    sched = parse_fault_schedule({"format": F, "crash": [{"agent": victim, "step": pick["step"] + 2}]})
    for engine in (run_scenario, run_scenario_fast):
        sink = ListSink()
        engine(s, RunOptions(faults=sched, keyframe_interval=1, extra=(("recover", True),)), sink)
        put_down = next(f["step"] for f in sink.of("fsa") if f["agent"] == survivor and f["module"] == "motion"
                        and f["from"] == "MOVING" and f["event"] == "crash_detected")
        status = {k["step"]: next(o for o in k["objects"] if o["id"] == pick["object"]) for k in sink.of("keyframe")}
        assert all(status[k]["status"] == "carried" for k in range(pick["step"] + 1, put_down + 1))
        after = [status[k] for k in sorted(status) if k > put_down]
        assert after and all(o["status"] == "waiting" for o in after)
        assert after[0]["position"] != pick["position"]  # down where it was dropped, on its way


def test_R2031_recovery_tables_are_well_formed():
    from ostlab.spec.faults import get_recovery_protocol
    from ostlab.spec.machines import CCP, compute_global_state

    p = get_recovery_protocol(CCP)
    motion = p.module("motion")
    for state in ("DECISION", "HELPING", "WAITING", "MOVING"):
        first = motion.outgoing(state)[0]
        assert first.event == "crash_detected" and first.target == "IDLE" and first.realizes == "crash_detected"
        assert p.global_machine.allows(state, "crash_detected", "SELECTING")
    assert compute_global_state(p, "DONE", "RECOVERING", "IDLE") == "SELECTING"
    assert compute_global_state(p, "DONE", "RECOVERING", "MOVING") == "MOVING"
    assert [t.target for t in p.module("comm").outgoing("RECOVERING")] == ["SCHEDULED"]
    assert CCP.module("motion").outgoing("WAITING")[0].event == "enough_agents"  # CCP itself unchanged


def test_R2033_R2034_a_crash_during_search_is_coordinated_around():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    sched = parse_fault_schedule({"format": F, "crash": [{"agent": 1, "step": 5}]})
    summary, sink = run(s, sched, recover=True)
    owners = owners_of(s)
    lost = sorted(i for i, o in enumerate(owners) if o == 1)
    assert summary["verdict"] == ("stranded" if lost else "finished")
    assert summary["detail"]["undelivered"] == lost  # its subarea was never searched
    assert all(1 not in e["agents"] for x in sink.of("schedule") for e in x["schedule"])
    assert not [m for m in sink.of("message_sent") if m["kind"] == "status"]  # nothing to re-coordinate


def test_R2036_R2037_objects_needing_more_agents_than_remain_are_reported_not_awaited():
    s = generate_scenario(3, 4, 12, nmax=3, area=Area(30, 10))
    big = [o.id for o in s.objects if o.agents_needed == 3]
    assert big
    base, _ = run(s)
    sched = parse_fault_schedule({"format": F, "crash": [{"agent": 0, "step": base["coordination_end"] + 1}]})
    summary, _ = run(s, sched, recover=True)
    assert summary["verdict"] == "stranded"
    assert set(big) <= set(summary["faults"]["recovery"]["unassignable"])
    assert set(big) <= set(summary["detail"]["undelivered"])


def test_R2039_a_lost_heartbeat_causes_a_false_suspicion():
    """R2039 non-guarantee, found: one lost heartbeat and a live agent is suspected."""
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    sched = parse_fault_schedule({"format": F, "drop": [{"kind": "alive", "from": 3, "to": 0, "nth": 2}]})
    summary, sink = run(s, sched, recover=True)
    suspects = [f for f in sink.of("fault") if f["fault"] == "suspect"]
    assert suspects == [{"step": 2 * DEFAULT_HEARTBEAT + s.latency, "fault": "suspect", "agent": 0, "suspected": 3}]
    views = {a["id"]: a["suspected"] for a in summary["agents"]}
    assert views[0] == [3] and views[1] == [] and summary["verdict"] in VERDICTS


def test_R2058_the_coordinator_variant_survives_a_lost_found_message():
    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    sched = parse_fault_schedule({"format": F, "drop": [{"kind": "found", "to": 2}]})
    sink = ListSink()
    summary = run_scenario(s, RunOptions(protocol="ccp-coordinator", faults=sched), sink).summary
    assert summary["verdict"] in VERDICTS
    base = run_scenario(s, RunOptions(protocol="ccp-coordinator")).summary
    assert base["verdict"] == "finished" and summary != base


def test_R2059_hcp_discards_stray_answers_under_faults():
    """Campaign seed 5, run 8 (found by ``ostlab campaign faults`` before its R2040 reweighting): a
    duplicated HCP release. The run is kept here as data, so the campaign's draws may change."""
    from ostlab.spec.scenario import parse_scenario

    scenario = parse_scenario({
        "format": "ostlab-scenario/1", "area": {"width": 29, "height": 6}, "agents": 3, "seed": 1188095413,
        "nmax": 3, "objects": [{"location": [3, 0], "destination": [10, 0], "agents_needed": 1},
                               {"location": [3, 2], "destination": [18, 0], "agents_needed": 2},
                               {"location": [11, 1], "destination": [9, 2], "agents_needed": 2},
                               {"location": [17, 2], "destination": [20, 4], "agents_needed": 1},
                               {"location": [17, 2], "destination": [28, 4], "agents_needed": 1}]})
    data = {"format": F, "random": {"seed": 1293032981, "loss": 0.127, "duplicate": 0.121, "delay_max": 3,
                                    "reorder": 0.0}}
    options = RunOptions(protocol="hcp", faults=parse_fault_schedule(data))
    sink = ListSink()
    summary = run_scenario(scenario, options, sink).summary
    assert summary["verdict"] in VERDICTS
    assert find_safety_violations(sink, scenario, crash_steps(options.faults)) == []


def test_R2030_heartbeat_period_sets_the_detection_step():
    s = generate_scenario(4, 6, 3, area=Area(40, 20), latency=2)
    for h, crash in ((7, 60), (10, 60), (3, 61)):
        sched = parse_fault_schedule({"format": F, "crash": [{"agent": 2, "step": crash}]})
        summary, sink = run(s, sched, recover=True, heartbeat=h)
        beats = [m for m in sink.of("message_sent") if m["kind"] == "alive"]
        assert {m["step"] % h for m in beats} == {0}
        suspects = [f for f in sink.of("fault") if f["fault"] == "suspect"]
        assert sorted(f["agent"] for f in suspects) == [0, 1, 3] and {f["suspected"] for f in suspects} == {2}
        assert {f["step"] for f in suspects} == {-(-crash // h) * h + s.latency}


def test_R2057_R2059_hcp_survives_a_duplicated_release():
    """Regression: a duplicated copy used to make a carrying partner quit its group (TypeError)."""
    from ostlab.spec.scenario import ScenarioObject

    s = Scenario(agents=2, objects=(ScenarioObject(0, (3, 1), (2, 1), 2), ScenarioObject(1, (4, 1), (2, 0), 1)),
                 area=Area(5, 2))
    sched = parse_fault_schedule({"format": F, "duplicate": [{"from": 0, "after": 2}]})
    summary = run_scenario(s, RunOptions(protocol="hcp", faults=sched)).summary
    assert summary["verdict"] == "finished"


def test_R2035_an_entry_starting_at_the_missed_heartbeat_step_is_recoverable(monkeypatch):
    """R2035's boundary: an entry whose agents are all suspected is unrecoverable only when it starts
    *before* the heartbeat step they missed; one starting exactly at it cannot have begun, so its object
    is re-coordinated.  The run (found by search) has such an entry; a ``<=`` classification would
    list its object as unrecoverable."""
    from ostlab.refimpl.fault_logics import CCPRecoveryLogic

    boundary = []
    real = CCPRecoveryLogic.action_recoordinate

    def spy(self, a):
        m = a.mem
        for k, agents, start, _ in m["schedule"]:
            if agents and all(j in m["suspected"] for j in agents) and any(start == m["missed_beat"][j] for j in agents):
                boundary.append(k)
        return real(self, a)

    monkeypatch.setattr(CCPRecoveryLogic, "action_recoordinate", spy)
    s = generate_scenario(4, 8, 23, area=Area(20, 10))
    doc = {"format": "ostlab-faults/1", "crash": [{"agent": 3, "step": 38}]}
    r = run_scenario(s, RunOptions(extra=(("heartbeat", 3), ("recover", True)), faults=parse_fault_schedule(doc)),
                     ListSink())
    assert boundary, "the run no longer reaches the boundary: search for another"
    assert r.summary["faults"]["recovery"]["unrecoverable"] == []
    assert r.summary["verdict"] == "finished" and r.summary["delivered"] == len(s.objects)
