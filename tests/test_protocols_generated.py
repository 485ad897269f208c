"""Generated scenarios through HCP (chapter 13) and the CCP variants (chapter 14) (Hypothesis, ci profile)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl.ccp_variants import CoordinatorLogic
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.protocols import LOGICS
from ostlab.spec.coordination import compute_selection
from ostlab.spec.events import ListSink
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area


def small_scenarios(min_agents: int = 1, max_agents: int = 4, max_objects: int = 6, max_latency: int = 2):
    """Small generated scenarios (R206) that run in milliseconds; impossible arguments raise at once."""
    if not 1 <= min_agents <= max_agents:
        raise ValueError(f"need 1 <= min_agents <= max_agents, got {min_agents}, {max_agents}")
    if max_objects < 0 or max_latency < 1:
        raise ValueError("max_objects must be >= 0 and max_latency >= 1")

    @st.composite
    def build(draw):
        n = draw(st.integers(min_agents, max_agents))
        return generate_scenario(
            agents=n, objects=draw(st.integers(0, max_objects)), seed=draw(st.integers(0, 2**32 - 1)),
            nmax=draw(st.integers(1, n)), area=Area(draw(st.integers(max(8, n), 30)), draw(st.integers(4, 16))),
            latency=draw(st.integers(1, max_latency)),
        )

    return build()


def test_small_scenarios_rejects_impossible_arguments():
    with pytest.raises(ValueError):
        small_scenarios(min_agents=3, max_agents=2)
    with pytest.raises(ValueError):
        small_scenarios(max_latency=0)


def run(s, protocol, **extra):
    sink = ListSink()
    r = run_scenario(s, RunOptions(protocol=protocol, extra=tuple(sorted(extra.items()))), sink)
    return r, sink


def check_deliveries(s, r, sink):
    """Every object picked up once and delivered once, at its destination, by >= n_i agents."""
    objects = sink.of("object")
    for o in s.objects:
        ups = [x for x in objects if x["object"] == o.id and x["event"] == "pickup"]
        downs = [x for x in objects if x["object"] == o.id and x["event"] == "delivered"]
        assert len(ups) == len(downs) == 1, o
        assert tuple(downs[0]["position"]) == o.destination
        assert len(ups[0]["agents"]) >= o.agents_needed


# -- HCP (R1330-R1341) ----------------------------------------------------------------------------------
@given(small_scenarios(), st.sampled_from(["priority", "timeout"]))
def test_hcp_priority_and_timeout_terminate(s, scheme):
    """R1331, R1332, R1341, R1350: with a deadlock scheme every generated run finishes within its
    budget, every object is delivered once, and FINISH comes after the last delivery."""
    r, sink = run(s, "hcp", deadlock=scheme)
    assert r.verdict == "finished", r.summary.get("detail")
    check_deliveries(s, r, sink)
    last = max((x["step"] for x in sink.of("object") if x["event"] == "delivered"), default=0)
    assert all(a["cost"] >= last for a in r.summary["agents"])
    # R1304, R1306: each finder delivers its own objects one at a time, in (found step, key) order
    objects = sink.of("object")
    found = {x["object"]: (x["step"], x["object"], x["agents"][0]) for x in objects if x["event"] == "found"}
    delivered = [x["object"] for x in objects if x["event"] == "delivered"]
    for finder in range(s.agents):
        own = sorted(v[:2] for v in found.values() if v[2] == finder)
        assert [o for o in delivered if found[o][2] == finder] == [o for _, o in own]


@given(small_scenarios())
def test_hcp_none_finishes_or_reports_a_cycle(s):
    """R1333, R1335: with ``none`` a run either finishes or stops as a deadlock naming a cycle of at
    least two requesters, each WAITING at its own object; it never runs to the budget."""
    r, sink = run(s, "hcp", deadlock="none")
    assert r.verdict in ("finished", "deadlock")
    if r.verdict == "deadlock":
        cycle = r.summary["detail"]["cycle"]
        assert cycle is not None and len(cycle) >= 2 and cycle[0] == min(cycle)
        states = {w["agent"]: w["state"] for w in r.summary["detail"]["waiting"]}
        assert all(states[j] in ("WAITING", "HELPING") for j in cycle)
    else:
        check_deliveries(s, r, sink)


@given(small_scenarios(min_agents=2))
def test_hcp_offers_only_from_free_agents(s):
    """R1322: an agent offers only in a free motion state while its comm module is listening, to a
    request it heard and that was not closed by then."""
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", keyframe_interval=0), sink)
    motion: dict[int, str] = {}
    offering: set[int] = set()
    offers = 0
    for topic, step, rec in sink.events:
        if topic == "message_sent" and rec["kind"] == "offer":
            offers += 1
            offering.add(rec["from"])  # the row's action sends; its fsa record follows
            assert motion.get(rec["from"], "SWEEPING") in ("SWEEPING", "RETURNING", "IDLE", "BACKOFF")
        if topic == "fsa" and rec["module"] == "motion":
            motion[rec["agent"]] = rec["to"]
        if topic == "fsa" and rec["module"] == "comm" and rec["agent"] in offering:
            offering.discard(rec["agent"])
            assert (rec["from"], rec["event"], rec["to"]) == ("LISTENING", "offer_due", "OFFERING")
    assert not offering


@given(small_scenarios(min_agents=2, max_objects=5))
def test_hcp_requests_windows_and_partners(s):
    """R1320, R1321, R1323, R1324, R1326 (under ``none``, where nothing is abandoned): a request is broadcast
    exactly for each object with n > 1, in the step its finder takes it; no answer comes before the
    window closes 2 latencies later; offers received by then are answered exactly then, accepting at
    most n - 1; an accepted agent turns to the object (PAUSED -accepted-> HELPING) when the accept
    arrives."""
    sink = ListSink()
    r = run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "none"),), keyframe_interval=0), sink)
    sends = sink.of("message_sent")
    helps = [m for m in sends if m["kind"] == "help"]
    if r.verdict == "finished":
        assert sorted(m["payload"]["object"] for m in helps) == sorted(o.id for o in s.objects if o.agents_needed > 1)
    need = {o.id: o.agents_needed - 1 for o in s.objects}
    lat = s.latency
    accepted_motion = {(rec["agent"], rec["step"]) for rec in sink.of("fsa")
                       if rec["module"] == "motion" and rec["event"] == "accepted"}
    for h in helps:
        who, att, t = h["from"], h["payload"]["attempt"], h["step"]
        answers = [m for m in sends if m["from"] == who and m["kind"] in ("accept", "release")
                   and m["payload"]["attempt"] == att]
        assert all(m["step"] >= t + 2 * lat for m in answers)
        offers = [m for m in sends if m["kind"] == "offer" and m["to"] == [who] and m["payload"]["attempt"] == att]
        in_window = {m["from"] for m in offers if m["deliver_at"] <= t + 2 * lat}
        at_close = [m for m in answers if m["step"] == t + 2 * lat]
        assert in_window == {m["to"][0] for m in at_close}
        # R1326: at the close, accepts in ascending id, then releases in ascending id
        kinds = [m["kind"] for m in sorted(at_close, key=lambda m: m["id"])]
        assert kinds == sorted(kinds)  # "accept" < "release"
        for kind in ("accept", "release"):
            to = [m["to"][0] for m in sorted(at_close, key=lambda m: m["id"]) if m["kind"] == kind]
            assert to == sorted(to)
        accepts = [m for m in answers if m["kind"] == "accept"]
        assert len(accepts) <= need[h["payload"]["object"]]
        for m in accepts:
            assert (m["to"][0], m["deliver_at"]) in accepted_motion


# -- ccp-coordinator (R1410-R1415) -------------------------------------------------------------------
def _final_schedule(sink, agent=0):
    return [x for x in sink.of("schedule") if x["agent"] == agent][-1]["schedule"]


def check_predictions(s, sink):
    """R1414, R1427: every agent's final schedule is the same and predicted times are observed."""
    finals = {}
    for x in sink.of("schedule"):
        finals[x["agent"]] = x["schedule"]
    assert len(finals) == s.agents and len({repr(v) for v in finals.values()}) == 1
    observed = {(x["object"], x["event"]): x["step"] for x in sink.of("object")}
    sched = finals[0]
    assert sorted(e["object"] for e in sched) == [o.id for o in s.objects]
    for e in sched:
        assert observed[(e["object"], "pickup")] == e["start"]
        assert observed[(e["object"], "delivered")] == e["finish"]


@given(small_scenarios())
def test_coordinator_schedule_equals_ccp(s):
    """R1412, R1414: ccp-coordinator fixes the same objects in the same order with the same agents as
    CCP; every start and finish is later by exactly M * latency, and so is the makespan."""
    rc, sc = run(s, "ccp")
    rk, sk = run(s, "ccp-coordinator")
    assert rc.verdict == rk.verdict == "finished"
    a, b = _final_schedule(sc), _final_schedule(sk)
    shift = len(s.objects) * s.latency
    assert [(e["object"], e["agents"]) for e in a] == [(e["object"], e["agents"]) for e in b]
    assert all(y["start"] == x["start"] + shift and y["finish"] == x["finish"] + shift for x, y in zip(a, b))
    assert rk.summary["makespan"] == rc.summary["makespan"] + shift
    check_predictions(s, sk)


@given(small_scenarios(min_agents=2))
def test_coordinator_message_pattern(s):
    """R1411, R1415: selections go point to point to agent 0 only; only agent 0 sends results, one
    broadcast per object; no agent broadcasts a selection."""
    r, sink = run(s, "ccp-coordinator")
    selects = [m for m in sink.of("message_sent") if m["kind"] == "select"]
    results = [m for m in sink.of("message_sent") if m["kind"] == "result"]
    m = len(s.objects)
    assert all(x["to"] == [0] and x["from"] != 0 for x in selects)
    assert len(selects) == (s.agents - 1) * m
    assert len(results) == m and all(x["from"] == 0 and x["to"] == list(range(1, s.agents)) for x in results)
    # R1412: round k's selections are sent at S + 2k * latency, its result at S + (2k + 1) * latency
    start = r.summary["coordination_start"]
    assert sorted({x["step"] for x in results}) == [start + (2 * k + 1) * s.latency for k in range(m)]
    assert r.summary["coordination_end"] == start + 2 * m * s.latency


def test_schedule_equality_check_catches_a_coordinator_that_ignores_selections():
    """Negative control for R1414: a coordinator that only looks at its own selection is caught."""

    class Selfish(CoordinatorLogic):
        def action_decide_round(self, a):
            a.mem["ballots"].pop(a.mem["round"], None)
            super().action_decide_round(a)

    LOGICS["ccp-selfish"] = Selfish
    PROTOCOLS["ccp-selfish"] = PROTOCOLS["ccp-coordinator"]
    try:
        differs = False
        for seed in range(30):
            s = generate_scenario(agents=3, objects=5, seed=seed, nmax=3, area=Area(24, 12))
            _, sc = run(s, "ccp")
            _, sk = run(s, "ccp-selfish")
            if [e["object"] for e in _final_schedule(sc)] != [e["object"] for e in _final_schedule(sk)]:
                differs = True
                break
        assert differs
    finally:
        del LOGICS["ccp-selfish"], PROTOCOLS["ccp-selfish"]


# -- ccp-batch (R1420-R1427) ---------------------------------------------------------------------------
@given(small_scenarios(), st.integers(1, 4))
def test_batch_finishes_with_consistent_schedules(s, k):
    """R1422-R1427: ccp-batch finishes; all agents hold the same schedule; each agent's tasks are the
    entries that assign it, in schedule order (R1424); predicted start and finish of every object are
    its observed pickup and delivery steps."""
    r, sink = run(s, "ccp-batch", batch_size=k)
    assert r.verdict == "finished"
    check_deliveries(s, r, sink)
    check_predictions(s, sink)
    sched = _final_schedule(sink)
    for a in r.summary["agents"]:
        assert a["objects"] == [e["object"] for e in sched if a["id"] in e["agents"]]


@given(small_scenarios(), st.integers(1, 4))
def test_batch_triggers_when_k_announcements_are_a_latency_old(s, k):
    """R1421, R1423: the first batch starts in the first step in which K found messages were sent at
    least one latency earlier (or, with fewer than K objects, at S = max_j T_j + latency)."""
    r, sink = run(s, "ccp-batch", batch_size=k)
    found_sent = sorted(m["step"] for m in sink.of("message_sent") if m["kind"] == "found")
    ends = [m["payload"]["step"] for m in sink.of("message_sent") if m["kind"] == "search_done"]
    s_step = max(ends) + s.latency
    expected = min([s_step] + ([found_sent[k - 1] + s.latency] if len(found_sent) >= k else []))
    assert r.summary["coordination_start"] == expected
    # R1421, R1428: each decision names its batch: all objects announced at its start and in no
    # earlier batch; batches do not overlap (R1423)
    sends = [m for m in sink.of("message_sent") if m["kind"] == "found"]
    batches = {}
    for d in sink.of("decision"):
        if d["agent"] == 0:
            batches.setdefault(d["batch"]["index"], d["batch"])
    earlier: set[int] = set()
    prev_end = None
    for i in sorted(batches):
        b = batches[i]
        announced = {m["payload"]["object"] for m in sends if m["step"] <= b["start"] - s.latency}
        assert set(b["objects"]) == announced - earlier
        assert prev_end is None or b["start"] >= prev_end
        prev_end = b["start"] + len(b["objects"]) * s.latency
        earlier |= set(b["objects"])
    assert r.summary["largest_batch"] <= len(s.objects)


@pytest.mark.parametrize("agents,latency", [(1, 1), (3, 2), (4, 5)])
def test_R1423_with_no_batch_finish_coordination_lifts_every_ca_to_s(agents, latency):
    """R1423: with no object no batch ever starts; at finish_coordination S is that step and every
    CA_j becomes at least S, so the schedule reported once more has makespan S (not max_j T_j)."""
    s = generate_scenario(agents=agents, objects=0, seed=agents, nmax=1, area=Area(12, 6), latency=latency)
    r, sink = run(s, "ccp-batch", batch_size=2)
    assert r.verdict == "finished" and r.summary["batches"] == 0
    ends = [m["payload"]["step"] for m in sink.of("message_sent") if m["kind"] == "search_done"]
    s_step = max(ends) + s.latency
    assert r.summary["coordination_start"] == r.summary["coordination_end"] == s_step
    final = {}
    for e in sink.of("schedule"):
        final[e["agent"]] = e
    assert sorted(final) == list(range(agents))
    for e in final.values():
        assert e["schedule"] == [] and e["step"] == s_step
        assert e["makespan"] == s_step  # max_j max(T_j, S) = S; T_j < S for every agent


@given(small_scenarios())
def test_batch_larger_than_m_is_plain_ccp(s):
    """R1426: with K > M no batch starts during the search, and the run equals CCP's: same schedule,
    same makespan."""
    rc, sc = run(s, "ccp")
    rb, sb = run(s, "ccp-batch", batch_size=len(s.objects) + 1)
    assert rb.summary["makespan"] == rc.summary["makespan"]
    assert _final_schedule(sb) == _final_schedule(sc)
    assert rb.summary["batches"] == (1 if s.objects else 0)


def test_batch_check_catches_a_wrong_cost_model():
    """Negative control for R1422: forgetting CA_j = max(CA_j, B + m * latency) breaks predictions."""
    from ostlab.refimpl.ccp_variants import BatchLogic

    class NoWait(BatchLogic):
        def action_start_batch(self, a):
            before = dict(a.mem["cost"])
            super().action_start_batch(a)
            a.mem["cost"].update(before)

    LOGICS["ccp-batch-nowait"] = NoWait
    PROTOCOLS["ccp-batch-nowait"] = PROTOCOLS["ccp-batch"]
    try:
        caught = False
        for seed in range(30):
            s = generate_scenario(agents=3, objects=5, seed=seed, nmax=3, area=Area(24, 12), latency=15)
            _, sink = run(s, "ccp-batch-nowait", batch_size=1)
            try:
                check_predictions(s, sink)
            except AssertionError:
                caught = True
                break
        assert caught
    finally:
        del LOGICS["ccp-batch-nowait"], PROTOCOLS["ccp-batch-nowait"]


def test_coordinator_results_must_agree_with_the_replica():
    """R1413: applying a result that the replica would not produce is an InterpreterBug."""
    from ostlab.refimpl.ccp_variants import process_result
    from ostlab.spec.coordination import CoordinationState, Problem, ProblemAgent, ProblemObject, process_assignment
    from ostlab.spec.errors import InterpreterBug

    p = Problem.build([ProblemObject(0, (5, 0), (9, 0), 1)], [ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)])
    good = process_assignment(CoordinationState.from_problem(p), 0)
    assert good.agents == (1,) and (good.start, good.finish) == (1, 5)
    state = CoordinationState.from_problem(p)
    assert process_result(state, 0, (1,), 1, 5) == good and state.cost[1] == 5 and state.location[1] == (9, 0)
    with pytest.raises(InterpreterBug):
        process_result(CoordinationState.from_problem(p), 0, (0,), 5, 9)


@given(small_scenarios(min_agents=2, max_objects=5, max_latency=3), st.integers(1, 3))
def test_batch_decisions_pass_the_cost_balance_check(s, k):
    """R1422: ccp-batch's decisions, with their per-batch costs, pass the trace checker's
    cost-balance rules (R1641-R1646)."""
    from ostlab.properties import check_all

    r, sink = run(s, "ccp-batch", batch_size=k)
    assert check_all(sink.events, s)["cost-balance"] == []


def test_compute_selection_is_what_the_variants_share():
    """R1401: the variants select with chapter 7's rule (the same function CCP uses)."""
    import ostlab.refimpl.ccp as ccp
    import ostlab.refimpl.ccp_variants as variants

    assert ccp.compute_selection is compute_selection
    for logic in (variants.CoordinatorLogic, variants.BatchLogic):  # they select through CCP's method
        assert logic.get_own_selection is ccp.CCPLogic.get_own_selection
