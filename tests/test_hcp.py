"""HCP, the help-based cooperation protocol (SPEC.md chapter 13): fixed scenarios and unit rules."""

from __future__ import annotations

import json

import networkx as nx
import pytest

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.hcp import HCPLogic
from ostlab.refimpl.protocols import LOGICS
from ostlab.spec.events import ListSink
from ostlab.spec.hcp import (
    compute_backoff,
    compute_deadlock_cycle,
    compute_hcp_step_budget,
    compute_offer_choice,
    compute_partner_selection,
    compute_request_stamp,
    compute_wait_for_graph,
    get_default_backoff,
    get_default_timeout,
    is_outranked,
    is_task_done,
)
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import parse_scenario
from ostlab.spec.search import is_sensed
from ostlab.spec.termination import compute_step_budget
from ostlab.spec.world import compute_path

#: R1333: two agents, two 2-agent objects, each found by its owner in the same step (step 11:
#: agent 0 sweeps (1,1)->(8,1)->(8,4), agent 1 walks from the base to (11,1)).
DEADLOCK_DOC = {
    "format": "ostlab-scenario/1", "area": {"width": 20, "height": 10}, "agents": 2,
    "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}],
}


def get_sweep_trajectory(scenario, agent):
    """The cells an uninterrupted sweep visits, one per step from the base (R403, R102)."""
    cells, pos = [scenario.base], scenario.base
    for w in scenario.sweep_paths[agent]:
        cells += compute_path(pos, w)
        pos = w
    return cells


def run(doc_or_scenario, scheme="priority", **extra):
    s = parse_scenario(doc_or_scenario) if isinstance(doc_or_scenario, dict) else doc_or_scenario
    sink = ListSink()
    opts = tuple(sorted({"deadlock": scheme, **extra}.items()))
    result = run_scenario(s, RunOptions(protocol="hcp", extra=opts, keyframe_interval=1), sink)
    return s, result, sink


def sent(sink, kind):
    return [r for r in sink.of("message_sent") if r["kind"] == kind]


# -- the known deadlock (R1333, R1335) -------------------------------------------------------------
def test_known_scenario_objects_are_found_in_the_same_step():
    """R1304, R1333: the sweep geometry alone puts both finds in step 11, so both agents request at once."""
    s = parse_scenario(DEADLOCK_DOC)
    found = []
    for j, o in enumerate(s.objects):
        owner = 0 if o.location[0] < 10 else 1
        traj = get_sweep_trajectory(s, owner)
        found.append(next(k for k, p in enumerate(traj) if is_sensed(p, o.location, s.sensor_range)))
    assert found == [11, 11]
    _, _, sink = run(DEADLOCK_DOC, "none")
    assert sorted((r["step"], r["from"]) for r in sent(sink, "help")) == [(11, 0), (11, 1)]


def test_none_deadlocks_and_names_the_cycle_quickly():
    """R1333, R1335: with ``none`` the run stops with verdict deadlock naming agents 0 and 1, a few
    steps after the requests are delivered (11 + latency), instead of running to the budget."""
    _, result, sink = run(DEADLOCK_DOC, "none")
    assert result.verdict == "deadlock"
    detail = result.summary["detail"]
    assert detail["cycle"] == [0, 1]
    assert detail["wait_for"] == [[0, 1], [1, 0]]
    assert result.summary["steps"] <= 11 + 3
    assert result.summary["steps"] < result.summary["budget"] // 10
    assert not sent(sink, "offer")  # R1322: a requester waiting for help does not offer


def test_deadlock_verdict_via_the_cli(cli, tmp_path):
    """R1335: ``ostlab run --protocol hcp --deadlock none`` reports the deadlock and its cycle."""
    path = tmp_path / "dl.json"
    path.write_text(json.dumps(DEADLOCK_DOC))
    proc = cli("run", str(path), "--protocol", "hcp", "--deadlock", "none", "--json", "--no-trace")
    assert proc.returncode == 1, proc.stderr  # R2206: a deadlock is a negative verdict
    summary = json.loads(proc.stdout)
    assert summary["verdict"] == "deadlock" and summary["detail"]["cycle"] == [0, 1]


def test_priority_resolves_the_known_deadlock():
    """R1331: the lower-priority requester (stamp (11, 1) > (11, 0)) closes its request and offers to
    agent 0; agent 0 never abandons; both objects are delivered."""
    _, result, sink = run(DEADLOCK_DOC, "priority")
    assert result.verdict == "finished"
    closed = sent(sink, "closed")
    first_close_by_1 = min(r["step"] for r in closed if r["from"] == 1)
    offers_by_1 = [r for r in sent(sink, "offer") if r["from"] == 1]
    assert offers_by_1 and offers_by_1[0]["to"] == [0] and offers_by_1[0]["step"] >= first_close_by_1
    # agent 0's only closed message is the one that completes its group (after the accept)
    accepts_by_0 = [r for r in sent(sink, "accept") if r["from"] == 0]
    assert [r["step"] for r in closed if r["from"] == 0] == [accepts_by_0[0]["step"]]
    # agent 1 re-requests with the same stamp (R1321: the stamp is the found step)
    stamps_1 = {tuple(r["payload"]["stamp"]) for r in sent(sink, "help") if r["from"] == 1}
    assert stamps_1 == {(11, 1)}


def test_timeout_resolves_the_known_deadlock_on_schedule():
    """R1332: both requests are abandoned exactly ``timeout`` steps after they were sent; agent 0
    re-requests after backing off base * (0 + 1) steps; both objects are delivered."""
    s, result, sink = run(DEADLOCK_DOC, "timeout")
    w, base = get_default_timeout(s), get_default_backoff(s)
    assert (w, base) == (2 * 19 + 4 * 1, 4)
    assert result.verdict == "finished"
    first_closed = sorted((r["step"], r["from"]) for r in sent(sink, "closed"))[:2]
    assert first_closed == [(11 + w, 0), (11 + w, 1)]
    helps_0 = [r["step"] for r in sent(sink, "help") if r["from"] == 0]
    assert helps_0[:2] == [11, 11 + w + compute_backoff(0, 1, base)]


def test_default_scheme_is_priority():
    """R1330: with no --deadlock option HCP runs the priority scheme."""
    s = parse_scenario(DEADLOCK_DOC)
    plain, with_priority = ListSink(), ListSink()
    a = run_scenario(s, RunOptions(protocol="hcp"), plain)
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "priority"),)), with_priority)
    assert a.verdict == "finished" and a.summary["deadlock_scheme"] == "priority"
    assert plain.events == with_priority.events


def test_timeout_option_values_are_used():
    """R1302, R1332: --timeout and --backoff set the abandonment and back-off times."""
    s, result, sink = run(DEADLOCK_DOC, "timeout", timeout=5, backoff=3)
    assert result.verdict == "finished"
    assert sorted((r["step"], r["from"]) for r in sent(sink, "closed"))[:2] == [(16, 0), (16, 1)]
    assert [r["step"] for r in sent(sink, "help") if r["from"] == 0][:2] == [11, 16 + 3]


# -- own objects, the sweep, returning (R1304-R1307, R1325) ---------------------------------------
SINGLE_DOC = {
    "format": "ostlab-scenario/1", "area": {"width": 20, "height": 10}, "agents": 2,
    "objects": [{"location": [4, 2], "destination": [9, 9], "agents_needed": 1},
                {"location": [15, 6], "destination": [0, 0], "agents_needed": 1},
                {"location": [3, 8], "destination": [19, 0], "agents_needed": 2}],
}


def _sweeping_positions(sink, agent):
    out = []
    for frame in sink.of("keyframe"):
        a = frame["agents"][agent]
        if a["modules"]["motion"] == "SWEEPING":
            p = tuple(a["position"])
            if not out or out[-1] != p:
                out.append(p)
    return out


@pytest.mark.parametrize("scheme", ["none", "priority", "timeout"])
def test_sweep_resumes_where_it_left_off(scheme):
    """R1305: however often the sweep is suspended, the cells it visits while sweeping are exactly
    the uninterrupted sweep's, in order."""
    s, result, sink = run(SINGLE_DOC, scheme)
    assert result.verdict == "finished"
    for j in range(s.agents):
        traj = get_sweep_trajectory(s, j)
        assert _sweeping_positions(sink, j) == traj


def test_sweep_check_catches_a_sweep_that_skips_ahead():
    """Negative control for R1305: a logic that resumes at the next waypoint is caught."""

    class Skipping(HCPLogic):
        def action_suspend_sweep(self, a):
            super().action_suspend_sweep(a)
            a.mem["resume"] = a.path[a.waypoint] if a.waypoint < len(a.path) else a.position

    LOGICS["hcp-skip"] = Skipping
    PROTOCOLS["hcp-skip"] = PROTOCOLS["hcp"]
    try:
        s = parse_scenario(SINGLE_DOC)
        sink = ListSink()
        run_scenario(s, RunOptions(protocol="hcp-skip", keyframe_interval=1), sink)
        assert any(_sweeping_positions(sink, j) != get_sweep_trajectory(s, j) for j in range(s.agents))
    finally:
        del LOGICS["hcp-skip"], PROTOCOLS["hcp-skip"]


def test_single_agent_objects_are_carried_by_the_finder_alone():
    """R1306: an object with n = 1 is picked up and delivered by its finder alone, with no request."""
    s, result, sink = run(SINGLE_DOC)
    objects = sink.of("object")
    finder = {r["object"]: r["agents"][0] for r in objects if r["event"] == "found"}
    for o in s.objects:
        if o.agents_needed == 1:
            delivered = [r for r in objects if r["object"] == o.id and r["event"] == "delivered"]
            assert [r["agents"] for r in delivered] == [[finder[o.id]]]
    assert {r["payload"]["object"] for r in sent(sink, "help")} == {o.id for o in s.objects if o.agents_needed > 1}


def test_idle_agents_stay_where_they_delivered():
    """R1307, R1325: an agent with its sweep finished and nothing to do waits (IDLE) where it is."""
    s, result, sink = run(SINGLE_DOC)
    for frame in sink.of("keyframe"):
        for a in frame["agents"]:
            if a["state"] == "IDLE":
                assert a["modules"]["search"] == "DONE" and a["queue"] == []


# -- termination detection (R1340, R1341) -----------------------------------------------------------
def _last_delivery(sink):
    return max(r["step"] for r in sink.of("object") if r["event"] == "delivered")


def test_finish_means_the_task_is_known_done():
    """R1340-R1341: every agent enters FINISH only after the last delivery, and an agent that did
    not make the last delivery only after the delivered message reached it (one latency later)."""
    s, result, sink = run(SINGLE_DOC)
    last = _last_delivery(sink)
    carriers = next(r["agents"] for r in sink.of("object") if r["event"] == "delivered" and r["step"] == last)
    for a in result.summary["agents"]:
        assert a["cost"] >= last
        if a["id"] not in carriers:
            assert a["cost"] >= last + s.latency
    assert result.summary["makespan"] == max(a["cost"] for a in result.summary["agents"])


def test_termination_check_catches_agents_that_finish_on_their_own_work():
    """Negative control for R1340: finishing as soon as one's own objects are done is caught."""

    class Eager(HCPLogic):
        def event_task_done(self, a):
            return a.mem["search_end"] is not None

    LOGICS["hcp-eager"] = Eager
    PROTOCOLS["hcp-eager"] = PROTOCOLS["hcp"]
    try:
        sink = ListSink()
        doc = {"format": "ostlab-scenario/1", "area": {"width": 20, "height": 10}, "agents": 2,
               "objects": [{"location": [18, 9], "destination": [0, 0], "agents_needed": 1}]}
        result = run_scenario(parse_scenario(doc), RunOptions(protocol="hcp-eager"), sink)
        costs = [a["cost"] for a in result.summary["agents"] if a["cost"] is not None]
        delivered = [r["step"] for r in sink.of("object") if r["event"] == "delivered"]
        assert not delivered or min(costs) < max(delivered)
    finally:
        del LOGICS["hcp-eager"], PROTOCOLS["hcp-eager"]


def test_is_task_done_needs_every_count():
    """R1340: done needs all N found counts and that many deliveries."""
    assert is_task_done(2, {0: 1, 1: 2}, 3)
    assert not is_task_done(2, {0: 1, 1: 2}, 2)
    assert not is_task_done(3, {0: 1, 1: 2}, 3)
    assert is_task_done(1, {0: 0}, 0)


# -- unit rules ---------------------------------------------------------------------------------------
def test_partner_selection_closest_then_smallest_id():
    """R1323: the need offerers closest to the object (Chebyshev distance), ties to the smaller id."""
    offers = [(5, (0, 0)), (2, (10, 10)), (7, (3, 4)), (1, (4, 3))]
    # distances to (4, 4): agent 5 -> 4, agent 2 -> 6, agent 7 -> 1, agent 1 -> 1
    assert compute_partner_selection(offers, (4, 4), 2) == ([1, 7], [2, 5])
    assert compute_partner_selection(offers, (4, 4), 3) == ([1, 5, 7], [2])
    assert compute_partner_selection([], (4, 4), 2) == ([], [])


def test_offer_goes_to_the_highest_priority_request():
    """R1321-R1322: a free agent offers to the held request with the smallest (stamp, requester)."""
    held = {3: ((20, 3), 0), 1: ((25, 1), 4), 2: ((20, 2), 1)}
    assert compute_offer_choice(held) == 2
    assert compute_offer_choice({}) is None
    assert compute_request_stamp(20, 2) < compute_request_stamp(20, 3) < compute_request_stamp(25, 1)


def test_outranked_only_by_a_smaller_stamp():
    """R1331: a requester is outranked by a held request with a strictly smaller stamp."""
    assert is_outranked((11, 1), [(11, 0)])
    assert not is_outranked((11, 0), [(11, 1), (12, 0)])
    assert not is_outranked((11, 0), [])


def test_backoff_distinct_per_agent_and_growing():
    """R1332: back-off base * (j + k): distinct for agents timing out together, longer each time."""
    assert [compute_backoff(j, 1, 4) for j in range(4)] == [4, 8, 12, 16]
    assert compute_backoff(1, 2, 4) > compute_backoff(1, 1, 4)


def test_wait_for_graph_and_cycle():
    """R1335: requester -> the requester whose group holds an agent it needs; the reported cycle
    starts at its smallest agent; partners count for their requester."""
    # requesters 0, 2, 4; agent 1 is 0's partner, agent 3 is 2's partner
    groups = {0: {0, 1}, 2: {2, 3}, 4: {4}}
    blocked = {0: 0, 1: 0, 2: 2, 3: 2, 4: 4}
    g = compute_wait_for_graph(groups, blocked)
    assert sorted(g.edges) == [(0, 2), (0, 4), (2, 0), (2, 4), (4, 0), (4, 2)]
    assert compute_deadlock_cycle(g) == [0, 2]
    assert compute_deadlock_cycle(nx.DiGraph([(1, 2), (2, 3)])) is None
    assert compute_deadlock_cycle(nx.DiGraph([(5, 3), (3, 4), (4, 5)])) == [3, 4, 5]


def test_hcp_budget_is_used_and_covers_ccps():
    """R1350: with no --budget the engine runs HCP against HCP's own budget (larger with timeout)."""
    s, result, _ = run(SINGLE_DOC, "priority")
    assert result.summary["budget"] == compute_hcp_step_budget(s)
    assert compute_hcp_step_budget(s) >= compute_step_budget(s)
    s, result, _ = run(SINGLE_DOC, "timeout")
    assert result.summary["budget"] == compute_hcp_step_budget(s, get_default_timeout(s), get_default_backoff(s))


def test_hcp_runs_are_deterministic_across_hash_seeds(cli, tmp_path):
    """R1301: the same scenario and options give byte-identical output under any PYTHONHASHSEED."""
    path = tmp_path / "s.json"
    path.write_text(json.dumps(SINGLE_DOC))
    outs = {cli("run", str(path), "--protocol", "hcp", "--deadlock", d, "--json", "--no-trace",
                env={"PYTHONHASHSEED": h}).stdout for d in ("timeout",) for h in ("0", "12345")}
    assert len(outs) == 1 and outs.pop()


def test_R1335_a_free_listener_holding_a_request_is_active():
    """It will offer in its next comm run, so the configuration is not yet stuck (no false deadlock)."""
    from ostlab.refimpl.engine import Engine, RunOptions
    from ostlab.refimpl.hcp import FREE_MOTION
    from ostlab.spec.scenario import generate_scenario
    from ostlab.spec.world import Area

    e = Engine(generate_scenario(2, 1, 0, area=Area(10, 4)), RunOptions(protocol="hcp"))
    a = e.agents[1]
    a.modules["motion"] = "BACKOFF"  # free (R1322), and under priority not active by itself
    assert "BACKOFF" in FREE_MOTION
    a.modules["comm"] = "LISTENING"
    a.mem["held"] = {}
    assert not e.logic.is_active(a)
    a.mem["held"] = {0: ((1, 0), 0)}
    assert e.logic.is_active(a)
