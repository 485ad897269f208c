"""HCP's window close and task-done knowledge on the trace (CONFORMANCE.md R1895-R1896).

Each check accepts the reference's HCP streams under every deadlock scheme and refuses one planted
defect (its negative control), naming the rule it breaks.  These checks close validator holes that
js-coordination's mutants found (hcp-accepts-by-distance-order, hcp-rest-released-descending,
hcp-task-done-partial-counts; tests/test_mutation.py).
"""

from __future__ import annotations

import pytest

from ostlab.harness.stream import check_stream, check_task_done, check_window_close
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario, parse_scenario
from ostlab.spec.world import Area

#: run/spec-003-settle-restarts' scenario: agent 0's window closes in step 12 with one accept (to agent
#: 3) and two releases (to agents 1 and 2) of the current attempt.
SPEC_003 = {"agents": 4, "area": {"height": 4, "width": 8}, "base": [0, 0], "format": "ostlab-scenario/1",
            "latency": 1, "nmax": 10, "seed": 3, "sensor_range": 1, "objects": [
                {"agents_needed": 1, "destination": [5, 0], "location": [1, 2]},
                {"agents_needed": 2, "destination": [4, 1], "location": [2, 1]},
                {"agents_needed": 2, "destination": [7, 2], "location": [3, 1]},
                {"agents_needed": 1, "destination": [1, 0], "location": [6, 0]},
                {"agents_needed": 1, "destination": [4, 0], "location": [6, 3]}]}
SCHEMES = ["none", "priority", "timeout"]


def _events(s, scheme: str = "priority") -> list:
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", scheme),), keyframe_interval=10), sink)
    return list(sink.events)


def _window_close(ev: list, agent: int, step: int) -> int:
    return next(i for i, e in enumerate(ev) if e[0] == "fsa" and e[1] == step and e[2]["agent"] == agent
                and e[2]["event"] == "window_closed")


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("seed", [3, 8, 11])
def test_the_reference_closes_windows_and_finishes_as_hcp_says_R1323_R1326_R1341_R1895_R1896(scheme, seed):
    s = generate_scenario(agents=4, objects=6, seed=seed, nmax=3, area=Area(12, 8))
    ev = _events(s, scheme)
    assert check_window_close(ev, s, "hcp") == []
    assert check_task_done(ev, s, "hcp") == []
    assert check_window_close(ev, s, "ccp") == [] and check_task_done(ev, s, "ccp") == []


def test_a_window_close_sends_accepts_then_releases_in_ascending_id_R1326_R1895():
    """Negative controls: the accept and the first release of run/spec-003's window swapped, the two
    releases in descending id (send order), and the accept going to another offerer than the closest
    (partner choice by distance, R1323)."""
    s = parse_scenario(SPEC_003)
    ev = _events(s)
    assert check_window_close(ev, s, "hcp") == []
    i = _window_close(ev, 0, 12)
    a, b = ev[i - 3], ev[i - 2]
    assert (a[2]["kind"], a[2]["to"], b[2]["kind"], b[2]["to"], ev[i - 1][2]["to"]) == ("accept", [3], "release", [1], [2])
    swapped = ev[:i - 3] + [b, a] + ev[i - 1:]
    assert check_window_close(ev[:i - 2] + [ev[i - 1], b] + ev[i:], s, "hcp")[0].startswith("R1326: step 12")
    assert check_window_close(swapped, s, "hcp")[0].startswith("R1326: step 12: agent 0 closes the window of attempt")
    wrong = [dict(a[2], to=b[2]["to"]), dict(b[2], to=a[2]["to"])]
    chose_farther = ev[:i - 3] + [(a[0], a[1], wrong[0]), (b[0], b[1], wrong[1])] + ev[i - 1:]
    violations = check_window_close(chose_farther, s, "hcp")
    assert violations and "expected accepts to the 1 closest offers" in violations[0]


def test_an_agent_finishes_only_knowing_every_count_and_delivery_R1340_R1341_R1896():
    """Negative control: the search_done deliveries to the first agent that finishes left out, so it
    finishes without knowing every found count; the full stream check names the rule too."""
    s = parse_scenario(SPEC_003)
    ev = _events(s)
    first = next(e for e in ev if e[0] == "fsa" and e[2]["module"] == "motion" and e[2]["event"] == "task_done")
    j = first[2]["agent"]
    blind = [e for e in ev if not (e[0] == "message_delivered" and e[2]["to"] == j and e[2]["kind"] == "search_done")]
    violations = check_task_done(blind, s, "hcp")
    assert violations and violations[0].startswith(f"R1341: step {first[1]}: agent {j} finishes knowing the found "
                                                   f"counts of agents [{j}] of 4")
    engine = Engine(s, RunOptions(protocol="hcp", keyframe_interval=10))
    assert any(v.startswith("R1341") for v in check_stream(blind, ev[-1][2], s, "hcp", 10, engine.budget,
                                                           engine.keyframe(), {}))


def test_the_agent_level_judge_keeps_the_window_and_task_done_rules_R1881_R1895_R1896():
    """R1881: a mixed run is judged with R1895-R1896 too: the reference's own events pass as exact, and
    the same run with a finisher kept blind to the others' search_done fails naming R1341."""
    from ostlab.harness.agent_level import judge_mixed_run
    from ostlab.harness.vectors_coverage import _finish_without_counts

    s = parse_scenario(SPEC_003)
    options = RunOptions(protocol="hcp", extra=(("deadlock", "priority"),), keyframe_interval=10)
    sink = ListSink()
    run_scenario(s, options, sink)
    assert judge_mixed_run(list(sink.events), s, options) == ("pass", "exact")
    verdict, reason = judge_mixed_run(_finish_without_counts(list(sink.events)), s, options)
    assert verdict == "fail" and "R1341: " in reason, reason


def test_the_blind_finisher_vector_drops_only_its_search_done_deliveries_R1896():
    """R1896's invalid vector: exactly the search_done deliveries to the first finisher are left out."""
    from ostlab.harness.vectors_coverage import _finish_without_counts

    s = parse_scenario(SPEC_003)
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "priority"),), keyframe_interval=10), sink)
    ev = list(sink.events)
    out = _finish_without_counts(ev)
    j = next(r for t, _, r in ev if t == "fsa" and r["module"] == "motion" and r["event"] == "task_done")["agent"]
    gone = [e for e in ev if e not in out]
    assert gone and all(e[0] == "message_delivered" and e[2]["to"] == j and e[2]["kind"] == "search_done" for e in gone)
    assert [e for e in ev if e not in gone] == out
