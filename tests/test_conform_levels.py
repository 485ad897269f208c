"""The levels: ostlab serve passes everything; deliberately wrong implementations fail at the
right vector with the right diagnosis (CONFORMANCE.md R1811-R1812, R1820-R1827, R1850)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.harness.agent_level import ProxyEngine, check_agent_run
from ostlab.harness.runner import Session, compare_schedules
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import parse_scenario

HERE = Path(__file__).resolve().parent
SERVE = [sys.executable, "-m", "ostlab", "serve"]
WRONG = [sys.executable, str(HERE / "impls" / "wrong.py")]


@pytest.fixture(scope="module")
def corpus():
    root = get_default_corpus_dir()
    assert root is not None, "the committed vectors/ folder is missing"
    return load_corpus(root)


@pytest.fixture(scope="module")
def serve_report(corpus):
    return run_suite(SERVE, corpus, timeout=30)


def _by_id(report):
    return {r.id: r for r in report.results}


def _ccp_family(corpus):
    """The corpus without its HCP agent vectors: the CCP-family players' negative controls below leave
    HCPAgentPlayer alone, and tests/test_agent_hcp.py runs HCP's own (R1857); this keeps CI short."""
    import dataclasses

    return dataclasses.replace(corpus, vectors=tuple(v for v in corpus.vectors if not (
        v.level == "agent" and "hcp" in (v.data.get("protocol"), (v.data.get("request") or {}).get("protocol")))))


def test_serve_passes_every_vector_at_every_level_R1850(serve_report, corpus):
    bad = [(r.id, r.status, r.reason) for r in serve_report.results if r.status != "pass"]
    levels = {r.level for r in serve_report.results}
    assert not bad and serve_report.ok, bad
    assert {"schedule", "agent"} <= levels
    assert len(serve_report.results) == len(corpus.vectors)
    assert serve_report.implementation["name"] == "ostlab"


def test_serve_rejects_negative_vectors_with_the_right_code_R1812(serve_report, corpus):
    negatives = [v for v in corpus.vectors if v.kind == "negative"]
    assert len(negatives) >= 10
    assert {v.data["expect"]["error"] for v in negatives} == {"bad_input", "unsupported"}
    assert all(_by_id(serve_report)[v.id].status == "pass" for v in negatives)


def test_tie_break_reversed_fails_at_the_tie_vector_R1811():
    """R705: the assigned agents are the n_p smallest by (C_pj, j); reversing the j tie-break is caught."""
    rep = _by_id(run_suite(WRONG + ["tie_reversed"], load_corpus(get_default_corpus_dir()), levels=("schedule",)))
    assert rep["schedule/001-single-object"].status == "pass"
    tie = rep["schedule/004-assigned-tie-lowest-agent-ids"]
    assert tie.status == "fail" and tie.reason.startswith("schedule[0].agents: expected [0,1], got [1,2]")
    assert all(r.status == "pass" for r in rep.values() if r.kind == "negative")


def test_carry_cost_off_by_one_fails_at_the_first_finish_R1811():
    """R705: finish = M_p + dist(l_p, d_p); one step more is caught on the simplest vector."""
    rep = _by_id(run_suite(WRONG + ["carry_off_by_one"], load_corpus(get_default_corpus_dir()), levels=("schedule",)))
    first = rep["schedule/001-single-object"]
    assert first.status == "fail" and first.reason.startswith("schedule[0].finish: expected 8, got 9")
    assert rep["schedule/008-no-objects"].status == "pass"  # nothing carried, nothing wrong


def test_agent_that_skips_waiting_fails_at_the_joint_lift_R1825_R1826(corpus):
    """R803: lifting a 2-agent object alone is refused with the step, the agent and the count."""
    rep = _by_id(run_suite(WRONG + ["skips_waiting"], corpus, levels=("agent",)))
    assert rep["agent/001-two-agents-play-0"].status == "pass"  # only 1-agent objects there
    joint = rep["agent/003-three-agents-joint-lift"]
    assert joint.status == "fail"
    assert joint.reason.startswith("step 32, agent 1: claims enough_agents for object 2 with 1 of its 2 agents")


def test_mixed_fleet_with_serve_is_event_identical_to_the_reference_R1822_R1823_R1824(corpus):
    """A conforming agent leaves every event of the run exactly as the all-reference fleet makes it."""
    session = Session(SERVE, 30)
    try:
        for v in [v for v in corpus.vectors if v.level == "agent" and v.kind == "positive"]:
            proc = session.get()
            sid = session.next_session
            session.next_session += 1
            popts = v.data.get("protocol_options") or {}
            for j in v.data["agents"]:
                assert proc.request({"type": "agent_start", "session": sid, "agent": j,
                                     "protocol": v.data["protocol"], "world": v.data["world"],
                                     "protocol_options": popts})["type"] == "agent_start_ok"
            s = parse_scenario(v.data["scenario"])
            mixed, ref = ListSink(), ListSink()
            options = RunOptions(protocol=v.data["protocol"], extra=tuple(sorted(popts.items())))  # R1872, R1880
            engine = ProxyEngine(s, options, mixed, proc, sid, v.data["agents"])
            engine.run()
            run_scenario(s, options, ref)
            assert engine.requests >= 2 * len(v.data["agents"]) * engine.step_no  # step + settle each step
            assert mixed.events == ref.events, v.id
    finally:
        session.close()
    assert session.problems == []


def test_agent_vectors_cover_joint_lifts_and_several_played_agents_R1820(corpus):
    agent = [v for v in corpus.vectors if v.level == "agent" and v.kind == "positive"]
    assert any(len(v.data["agents"]) > 1 for v in agent)
    assert any(len(v.data["agents"]) == v.data["world"]["agents"] for v in agent)
    assert any(max(o["agents_needed"] for o in v.data["scenario"]["objects"]) >= 2 for v in agent)


def test_check_agent_run_catches_a_late_pickup_R1827():
    """The verdict's execution check: an object picked up one step late is a failure (negative control)."""
    from ostlab.spec.scenario import generate_scenario
    from ostlab.spec.world import Area

    s = generate_scenario(agents=2, objects=2, seed=3, nmax=2, area=Area(10, 6))
    sink = ListSink()
    result = run_scenario(s, RunOptions(), sink)
    sched = sink.of("schedule")[0]
    expect = {"verdict": "finished", "makespan": result.summary["makespan"], "schedule": sched["schedule"],
              "schedule_makespan": sched["makespan"]}
    assert check_agent_run(sink.events, result.summary, expect, 2) is None
    late = [(t, st, dict(r, step=r["step"] + 1) if t == "object" and r["event"] == "pickup" else r)
            for t, st, r in sink.events]
    assert "picked up at step" in check_agent_run(late, result.summary, expect, 2)
    other = [(t, st, dict(r, schedule=r["schedule"][::-1]) if t == "schedule" and r["agent"] == 1 else r)
             for t, st, r in sink.events]
    assert "agent 1's schedule replica differs" in check_agent_run(other, result.summary, expect, 2)


def test_compare_schedules_names_the_first_differing_entry_R1811():
    a = {"schedule": [{"object": 0, "agents": [0], "start": 1, "finish": 4}], "makespan": 4}
    assert compare_schedules(a, a) is None
    b = {"schedule": [{"object": 0, "agents": [0], "start": 1, "finish": 5}], "makespan": 5}
    assert compare_schedules(a, b).startswith("schedule[0].finish: expected 4, got 5")
    assert "schedule[0] missing" in compare_schedules(a, {"schedule": [], "makespan": 4})
    assert "extra schedule[1]" in compare_schedules(a, {"schedule": a["schedule"] * 2, "makespan": 4})
    assert compare_schedules(a, {**a, "makespan": 9}) == "makespan: expected 4, got 9"


def test_coordinator_at_the_agent_level_and_a_late_coordinator_fails_R1872_R1879(corpus, serve_report):
    """ccp-coordinator plays at the agent level (R1879); a coordinator that applies its results one
    step late (the negative control) fails the vector where it is played, and only that one."""
    coord = [v.id for v in corpus.vectors if v.level == "agent" and v.data.get("protocol") == "ccp-coordinator"]
    assert len(coord) >= 2
    good = _by_id(serve_report)  # the module's one serve suite (every level)
    assert all(good[i].status == "pass" for i in coord)
    bad = _by_id(run_suite(WRONG + ["coordinator_late"], _ccp_family(corpus), levels=("agent",)))
    plays_0 = [i for i in coord if 0 in next(v for v in corpus.vectors if v.id == i).data["agents"]]
    assert plays_0 and all(bad[i].status == "fail" for i in plays_0), [bad[i].reason for i in plays_0]
    assert all(bad[i].status == "pass" for i in coord if i not in plays_0)


def test_batch_at_the_agent_level_and_an_early_batch_fails_R1872_R1880(corpus, serve_report):
    """ccp-batch plays at the agent level with objects by key (R1880); an agent that starts its
    batches one announced object early (the negative control) fails batch vectors whose reference starts
    a batch during the search (R1847's boundaries say which; where K objects arrive at once it changes
    nothing), and no other vector."""
    from ostlab.harness.coverage import get_vector_features

    batch = [v.id for v in corpus.vectors if v.level == "agent" and v.data.get("protocol") == "ccp-batch"]
    assert len(batch) >= 2
    good = _by_id(serve_report)  # the module's one serve suite (every level)
    assert all(good[i].status == "pass" for i in batch)
    bad = _by_id(run_suite(WRONG + ["batch_early"], _ccp_family(corpus), levels=("agent",)))
    during = {"boundary:R1421:batch-of-exactly-k", "boundary:R1421:batch-of-more-than-k"}
    early = [i for i in batch if during & get_vector_features(next(v for v in corpus.vectors if v.id == i).data)]
    failed = {i for i in batch if bad[i].status == "fail"}
    assert len(failed) >= 3 and failed <= set(early), sorted(failed)
    assert {"agent/013-batch-plays-0", "agent/014-batch-size-1-plays-two"} <= failed
    assert all(r.status == "pass" for i, r in bad.items() if i not in batch and r.kind == "positive")


def test_agent_level_is_exact_or_keeps_the_stream_rules_R1881(corpus, serve_report):
    """A conforming agent leaves the run exact (R1881); one whose search_done lies about its finds
    changes nothing R1827 checks (the schedule does not use the count), yet fails on R501."""
    good = _by_id(serve_report)  # the module's one serve suite (every level)
    assert all(r.reason == "exact" for r in good.values() if r.kind == "positive" and r.level == "agent")
    bad = _by_id(run_suite(WRONG + ["search_done_lies"], _ccp_family(corpus), levels=("agent",)))
    r = bad["agent/001-two-agents-play-0"]
    assert r.status == "fail" and "differs from the all-reference run at event" in r.reason
    assert "R501: " in r.reason and "search_done says it found" in r.reason
