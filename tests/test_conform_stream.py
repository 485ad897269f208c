"""The stream rules of the run level, one check at a time (CONFORMANCE.md R1863-R1868).

Each check accepts the reference's events for every protocol and refuses one planted defect (its
negative control), naming the rule it breaks.
"""

from __future__ import annotations

import copy

import pytest

from ostlab.harness.stream import check_keyframes, check_messages, check_step_order, check_summary
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

PROTOCOLS = [("ccp", ()), ("ccp-batch", (("batch_size", 2),)), ("ccp-coordinator", ()),
             ("hcp", (("deadlock", "priority"),)), ("hcp", (("deadlock", "timeout"),))]


def _run(protocol="ccp", extra=(), seed=11, latency=1, kf=5):
    s = generate_scenario(agents=3, objects=4, seed=seed, nmax=3, area=Area(12, 8), latency=latency)
    options = RunOptions(protocol=protocol, extra=extra, keyframe_interval=kf)
    sink = ListSink()
    result = run_scenario(s, options, sink)
    engine = Engine(s, options)
    return s, list(sink.events), result.summary, engine


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_the_reference_keeps_every_stream_rule_R1865_R1866_R1867(protocol, extra):
    s, ev, summary, engine = _run(protocol, extra, latency=2)
    assert check_messages(ev, latency=2, n_agents=3, steps=summary["steps"]) == []
    assert check_summary(ev, summary, s, protocol, engine.budget, dict(extra)) == []
    assert check_step_order(ev, protocol) == []
    assert check_keyframes(ev, s, protocol, 5, summary["steps"], engine.keyframe()) == []


def test_channel_rules_R503_R504_R1865():
    s, ev, summary, _ = _run()
    steps = summary["steps"]
    i = next(k for k, e in enumerate(ev) if e[0] == "message_delivered")
    dropped = ev[:i] + ev[i + 1:]
    assert check_messages(dropped, latency=1, n_agents=3, steps=steps)[0].startswith("R503: message ")
    twice = ev[:i + 1] + [ev[i]] + ev[i + 1:]
    assert "which is not a recipient still owed it" in check_messages(twice, latency=1, n_agents=3, steps=steps)[0]
    t, st, r = ev[i]
    wrong_kind = ev[:i] + [(t, st, dict(r, kind="select" if r["kind"] != "select" else "found"))] + ev[i + 1:]
    assert check_messages(wrong_kind, latency=1, n_agents=3, steps=steps)[0].startswith("R504: step ")
    j = next(k for k, e in enumerate(ev) if e[0] == "message_sent")
    t, st, r = ev[j]
    to_self = ev[:j] + [(t, st, dict(r, to=sorted(r["to"] + [r["from"]])))] + ev[j + 1:]
    assert "other agents, ascending, once each" in check_messages(to_self, latency=1, n_agents=3, steps=steps)[0]


def test_summary_fields_are_what_the_events_give_R1107_R1866():
    s, ev, summary, engine = _run()
    for field, value, says in [("steps", summary["steps"] + 1, "summary steps is"),
                               ("budget", 7, "summary budget is 7"),
                               ("terminated", False, "summary terminated is False"),
                               ("search_time", 0, "summary search_time is 0"),
                               ("makespan", None, "summary makespan is None")]:
        bad = copy.deepcopy(ev)
        bad[-1] = (bad[-1][0], bad[-1][1], dict(bad[-1][2], **{field: value}))
        assert any(says in v for v in check_summary(bad, bad[-1][2], s, "ccp", engine.budget)), field
    bad = copy.deepcopy(ev)
    bad[-1][2]["agents"][1]["cost"] += 1
    assert "R1107: summary agents[1].cost is" in check_summary(bad, bad[-1][2], s, "ccp", engine.budget)[0]
    assert check_summary(ev, dict(summary, steps=0), s, "ccp", engine.budget) == [
        "R1207: the summary metadata differs from the summary event"]


def test_keyframes_at_every_interval_and_true_to_the_events_R1106_R1867():
    s, ev, summary, engine = _run()
    steps = summary["steps"]
    assert check_keyframes(ev, s, "ccp", 4, steps, engine.keyframe())[0].startswith("R1106: no keyframe at step 4")
    start = copy.deepcopy(engine.keyframe())
    start["agents"][2]["waypoint"] += 1
    assert "agents[2].waypoint" in check_keyframes(ev, s, "ccp", 5, steps, start)[0]
    # an event the keyframes contradict: a pickup moved to the step after it happened
    i = next(k for k, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "pickup")
    late = ev[:i] + ev[i + 1:]
    assert check_keyframes(late, s, "ccp", 5, steps, engine.keyframe())[0].startswith("R1106: keyframe at step ")


def test_order_within_a_step_R605_R1108_R1867():
    s, ev, summary, _ = _run()
    k = next(i for i, e in enumerate(ev) if e[0] == "keyframe" and e[1] > 0)
    assert "the keyframe is not the first event" in check_step_order(ev[:k] + [ev[k + 1], ev[k]] + ev[k + 2:],
                                                                     "ccp")[0]
    p = next(i for i, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "pickup")
    nxt = next(i for i in range(p + 1, len(ev)) if ev[i][1] == ev[p][1] and ev[i][0] == "fsa"
               ) if any(ev[i][1] == ev[p][1] and ev[i][0] == "fsa" for i in range(p + 1, len(ev))) else None
    moved = ev[:p] + ev[p + 1:]
    q = max(i for i, e in enumerate(moved) if e[1] == ev[p][1] and e[0] == "fsa")
    early = moved[:q] + [ev[p]] + moved[q:]
    assert nxt is None and any("an event after the move phase's pickups" in v for v in check_step_order(early, "ccp"))
    a = next(i for i, e in enumerate(ev) if e[0] == "fsa" and e[2]["module"] == "agent")
    assert check_step_order(ev[:a] + ev[a + 1:], "ccp")[0].startswith("R605: ")


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_records_agree_with_the_world_and_each_other_R1878(protocol, extra):
    from ostlab.harness.stream import check_records

    s, ev, _, _ = _run(protocol, extra)
    assert check_records(ev, s, protocol) == []
    p = next(i for i, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "pickup")
    t, st, r = ev[p]
    short = ev[:p] + [(t, st, dict(r, agents=r["agents"][:-1] if len(r["agents"]) > 1 else r["agents"] * 2))] + ev[p + 1:]
    assert any(v.startswith("R1104: ") for v in check_records(short, s, protocol))
    d = next(i for i, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "delivered")
    t, st, r = ev[d]
    twice = ev[:d + 1] + [ev[d]] + ev[d + 1:]
    assert any("delivered without a pickup before, or twice" in v for v in check_records(twice, s, protocol))
    sd = next(i for i, e in enumerate(ev) if e[0] == "message_sent" and e[2]["kind"] == "search_done")
    t, st, r = ev[sd]
    lying = ev[:sd] + [(t, st, dict(r, payload=dict(r["payload"], found=r["payload"]["found"] + 1)))] + ev[sd + 1:]
    assert any(v.startswith("R501: ") and "search_done says it found" in v for v in check_records(lying, s, protocol))
    sched = [i for i, e in enumerate(ev) if e[0] == "schedule"]
    if sched and protocol != "ccp-batch":  # ccp-batch may report twice in a step (R1423)
        i = sched[0]
        doubled = ev[:i + 1] + [ev[i]] + ev[i + 1:]
        assert any("adopts two schedules in one step" in v for v in check_records(doubled, s, protocol))


def test_random_reference_runs_break_no_rule_R1863_R1864():
    """No false alarm: reference runs of random scenarios under every protocol and HCP scheme, with
    N = 1..6, M = 0..7, sensor ranges 0-2, latencies 1-3 and keyframe intervals 1-50, break none of
    the run level's rules (PCG64 seed 7: the same sample every run)."""
    import numpy as np

    from ostlab.harness.run_level import check_trace, get_run_options
    from ostlab.harness.vectors_coverage import _options, _scenario

    rng = np.random.Generator(np.random.PCG64(7))
    cases = [("ccp", {}), ("ccp-coordinator", {}), ("ccp-batch", {"batch_size": 1}), ("ccp-batch", {"batch_size": 3}),
             ("hcp", {"deadlock": "none"}), ("hcp", {"deadlock": "priority"}), ("hcp", {"deadlock": "timeout"})]
    checked = 0
    for i in range(28):
        protocol, popts = cases[i % len(cases)]
        n, m = int(rng.integers(1, 7)), int(rng.integers(0, 8))
        s = _scenario(n=n, m=m, seed=int(rng.integers(0, 1000)), nmax=int(rng.integers(1, 4)), w=int(rng.integers(6, 13)),
                      h=int(rng.integers(4, 10)), r=int(rng.integers(0, 3)), lat=int(rng.integers(1, 4)))
        options = _options(protocol, popts, int(rng.choice([1, 3, 10, 50])))
        sink = ListSink()
        result = run_scenario(s, get_run_options(options), sink)
        mine = [r for t, _, r in sink.events if t == "schedule" and r["agent"] == 0]
        expect = {"verdict": result.verdict, "makespan": result.summary["makespan"],
                  "schedule": mine[-1]["schedule"] if mine else None,
                  "schedule_makespan": mine[-1]["makespan"] if mine else None}
        assert check_trace(sink.events, result.summary, expect, protocol, s, options) == [], (protocol, popts, i)
        checked += 1
    assert checked == 28


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_sensing_finds_every_object_in_range_in_its_step_R404_R1304_R1882(protocol, extra):
    """The reference's finds are exactly what R404 (and R1304's SWEEPING guard) require; a find moved
    to the next step and a find of an object out of range are refused (negative controls)."""
    s, ev, summary, engine = _run(protocol, extra)
    kf = engine.keyframe()
    assert check_keyframes(ev, s, protocol, 5, summary["steps"], kf) == []
    i = next(k for k, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "found" and e[1] > 0
             and not any(x[0] == "keyframe" and x[1] == e[1] + 1 for x in ev))
    t, step, r = ev[i]
    rest = ev[:i] + ev[i + 1:]
    j = next(k for k, e in enumerate(rest) if e[1] > step)
    late = rest[:j] + [(t, step + 1, dict(r, step=step + 1))] + rest[j:]
    assert check_keyframes(late, s, protocol, 5, summary["steps"], kf)[0].startswith(
        f"R404: step {step}: agent {r['agents'][0]} finds objects []")
    first = next(k for k, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "found")
    t, step, r = ev[first]
    other = next(o.id for o in s.objects if o.id != r["object"])
    early = ev[:first] + [(t, step, dict(r, object=other))] + ev[first:]
    assert any(v.startswith("R404: ") for v in check_keyframes(early, s, protocol, 5, summary["steps"], kf))


@pytest.mark.parametrize("protocol,extra", PROTOCOLS[:3])
def test_a_decision_comes_before_the_next_rounds_select_R705_R1108_R1883(protocol, extra):
    """close_round reports the decision, then selects for the next round; the reference keeps that
    order and a decision moved after the next select is refused (negative control)."""
    from ostlab.harness.stream import check_records

    s, ev, _, _ = _run(protocol, extra)
    assert not [v for v in check_records(ev, s, protocol) if v.startswith("R1108")]
    swapped = None
    for i, (t, step, r) in enumerate(ev):
        nxt = [k for k in range(i + 1, len(ev)) if ev[k][1] == step and ev[k][0] == "message_sent"
               and ev[k][2]["kind"] == "select" and ev[k][2]["from"] == r.get("agent")]
        if t == "decision" and nxt:
            swapped = ev[:i] + ev[i + 1:nxt[0] + 1] + [ev[i]] + ev[nxt[0] + 1:]
            break
    if swapped is None:  # ccp-coordinator: agent 0 decides and sends results, never selects after a decision
        assert protocol == "ccp-coordinator"
        return
    assert any(v.startswith(f"R1108: step {ev[i][1]}: agent {ev[i][2]['agent']} selects for round")
               for v in check_records(swapped, s, protocol))


def test_an_outranked_requester_abandons_R1331_R1884():
    """Under priority the reference abandons when outranked; with its outranked rows left out the
    check refuses the stream (negative control); other schemes are not checked for it."""
    from ostlab.harness.stream import check_priority

    s = generate_scenario(agents=3, objects=5, seed=8, nmax=3, area=Area(10, 8))
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "priority"),), keyframe_interval=20), sink)
    ev = list(sink.events)
    assert any(e[0] == "fsa" and e[2]["event"] == "outranked" for e in ev)
    assert check_priority(ev, s, "hcp", {"deadlock": "priority"}) == []
    kept = [e for e in ev if not (e[0] == "fsa" and e[2]["event"] == "outranked")]
    assert check_priority(kept, s, "hcp", {"deadlock": "priority"})[0].startswith("R1331: step ")
    assert check_priority(kept, s, "hcp", {"deadlock": "timeout"}) == []


def test_an_abandonment_releases_partners_then_offers_then_closes_R1326_R1885():
    """The reference's abandonments keep R1326's order; with an accepted partner's and an unanswered
    offer's releases swapped the check refuses the stream (negative control)."""
    from ostlab.harness.stream import check_abandon_order
    from ostlab.harness.vectors_coverage import INVALID_BASE_HCP_ABANDON, _abandon_releases_swapped, _scenario

    s = _scenario(**INVALID_BASE_HCP_ABANDON)
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "priority"),), keyframe_interval=10), sink)
    ev = list(sink.events)
    assert check_abandon_order(ev, "hcp") == []
    assert check_abandon_order(_abandon_releases_swapped(ev), "hcp")[0].startswith("R1326: step 89: agent 1 abandons")


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_an_agent_finds_only_its_own_subareas_objects_R402_R404_R1882(protocol, extra):
    """check_records (also the agent level's, R1881) refuses a find by an agent whose subarea does not
    hold the object; the reference's finds pass (negative control: the same find by its owner)."""
    from ostlab.harness.stream import check_records

    s, ev, _, _ = _run(protocol, extra)
    assert not [v for v in check_records(ev, s, protocol) if v.startswith("R404")]
    i = next(k for k, e in enumerate(ev) if e[0] == "object" and e[2]["event"] == "found")
    t, step, r = ev[i]
    moved = ev[:i] + [(t, step, dict(r, agents=[(r["agents"][0] + 1) % 3]))] + ev[i + 1:]
    assert any(v.startswith(f"R404: step {step}: agent {(r['agents'][0] + 1) % 3} finds object {r['object']}")
               for v in check_records(moved, s, protocol))


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_a_motion_module_lifts_in_the_turn_its_group_completes_R603_R803_R1886(protocol, extra):
    """The reference lifts at R603's fixpoint; a lift moved from phase (b) to the settle phase (an
    agent that did not count its own join) is refused (negative control)."""
    from ostlab.harness.stream import check_lifts
    from ostlab.harness.vectors_coverage import _lift_deferred

    s, ev, _, _ = _run(protocol, extra)
    assert check_lifts(ev, s) == []
    assert check_lifts(_lift_deferred(ev), s)[0].startswith("R803: step ")


@pytest.mark.parametrize("protocol,extra", PROTOCOLS[3:])
def test_the_settle_phase_restarts_from_the_lowest_id_R606_R1823_R1887(protocol, extra):
    """The reference's settle phases restart from the lowest id; a lower agent's settle lift moved
    after a higher agent's settle rows (a whole pass) is refused (negative control)."""
    from ostlab.harness.stream import check_lifts
    from ostlab.harness.vectors_coverage import INVALID_BASE_HCP, _scenario, _settle_whole_pass

    s = _scenario(**INVALID_BASE_HCP)
    sink = ListSink()
    run_scenario(s, RunOptions(protocol=protocol, extra=extra, keyframe_interval=10), sink)
    ev = list(sink.events)
    assert check_lifts(ev, s) == []
    assert check_lifts(_settle_whole_pass(ev), s)[0].startswith("R606: step ")


@pytest.mark.parametrize("protocol,extra", PROTOCOLS)
def test_the_records_of_a_step_are_its_rows_records_R617_R1836(protocol, extra):
    """R1836: every reference stream fits its rows' records cells; a record no fired row accounts for
    (a schedule reported twice by one adopting row, a second search_done or help request) or a row's records reported
    after the row are refused, naming R617 and the row."""
    s, ev, _, _ = _run(protocol, extra, latency=2)
    assert not [v for v in check_step_order(ev, protocol) if v.startswith("R617")]
    if protocol != "hcp":  # HCP makes no schedule
        sched = next(i for i, e in enumerate(ev) if e[0] == "schedule")
        twice = check_step_order(ev[:sched + 1] + [ev[sched]] + ev[sched + 1:], protocol)
        assert any(v.startswith("R617: ") and "[schedule, schedule]" in v for v in twice), twice
    sent = next(i for i, e in enumerate(ev) if e[0] == "message_sent" and e[2]["kind"] in ("search_done", "help"))
    extra_msg = check_step_order(ev[:sent + 1] + [ev[sent]] + ev[sent + 1:], protocol)
    assert any(v.startswith("R617: ") for v in extra_msg), extra_msg


def test_a_rows_records_after_its_fsa_record_are_refused_R617_R1836():
    """R1836's invalid trace in miniature: the found records moved after their search row."""
    from ostlab.harness.vectors_coverage import _found_after_its_row

    s, ev, _, _ = _run()
    moved = check_step_order(_found_after_its_row(ev), "ccp")
    assert moved and all(v.startswith("R617: ") for v in moved), moved
    assert "search row SEARCHING --object_found--> SEARCHING reports nothing; its records cell allows object found+" \
        in moved[0] and any("[object found" in v for v in moved[1:]), moved
