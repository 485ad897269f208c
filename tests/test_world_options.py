"""The world options (movement metric, start, sweep) at every level: problems (R713), the diameter
(R110), the property predicates and the model checker under them, the agent level's world (R1834)
and the corpus's coverage of them (R1835)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.harness.coverage import get_corpus_features
from ostlab.harness.vectors_coverage import get_world
from ostlab.properties import MODELS, check_all, explore, replay_path
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.coordination import Problem, compute_schedule, parse_problem, problem_to_json
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.hcp import get_default_timeout
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.termination import compute_ccp_bound
from ostlab.spec.world import Area, get_diameter

HERE = Path(__file__).resolve().parent
SERVE = [sys.executable, "-m", "ostlab", "serve"]
WRONG = [sys.executable, str(HERE / "impls" / "wrong.py")]
OPTIONS = dict(moves=4, start="subarea", sweep="short")


@pytest.fixture(scope="module")
def corpus():
    return load_corpus(get_default_corpus_dir())


def _problem_json(moves=None) -> dict:
    data = {"objects": [{"id": 0, "location": [3, 3], "destination": [3, 5], "agents_needed": 1},
                        {"id": 1, "location": [4, 0], "destination": [4, 2], "agents_needed": 1}],
            "agents": [{"id": 0, "location": [0, 0], "cost": 0}]}
    if moves is not None:
        data["moves"] = moves
    return data


def test_R713_a_problem_gives_its_metric_and_the_schedule_is_measured_in_it():
    p4, p8 = parse_problem(_problem_json(4)), parse_problem(_problem_json())
    assert (p4.moves, p8.moves) == (4, 8) and parse_problem(_problem_json(8)).moves == 8
    s4, s8 = compute_schedule(p4), compute_schedule(p8)
    assert s4.assignments[0].object == 1 and s8.assignments[0].object == 0  # Manhattan 4 < 6; Chebyshev 3 < 4
    assert s4.assignments[0].finish == 4 + 2 and s8.assignments[0].finish == 3 + 2
    assert problem_to_json(p4)["moves"] == 4 and "moves" not in problem_to_json(p8)  # old texts keep their bytes
    assert parse_problem(problem_to_json(p4)) == p4


@pytest.mark.parametrize("bad", [6, 0, "4", 4.0, True, [4]])
def test_R713_a_metric_other_than_8_or_4_is_refused_naming_the_field(bad):
    with pytest.raises(InputError, match="must be 8 or 4") as err:
        parse_problem(_problem_json(bad))
    assert err.value.field == "moves"


def test_R713_solve_runs_g_optimal_and_the_bound_only_on_8_connected_problems(cli, tmp_path):
    path = tmp_path / "p4.json"
    path.write_text(__import__("json").dumps(_problem_json(4)))
    for method in ("ga", "optimal", "lower-bound"):
        r = cli("solve", "--method", method, str(path))
        assert r.returncode == 2 and "moves" in r.stderr and "R109" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    ok = cli("solve", "--method", "ccp", str(path))
    assert ok.returncode == 0 and ok.stdout.splitlines()[3].split()[0] == "1"  # object 1 first, as R713 says


def test_R110_the_diameter_is_measured_in_the_metric_and_every_bound_uses_it():
    a = Area(10, 4)
    assert (get_diameter(a), get_diameter(a, 4)) == (9, 12)
    s8 = generate_scenario(3, 4, 1, area=a)
    s4 = generate_scenario(3, 4, 1, area=a, moves=4)
    assert get_default_timeout(s4) - get_default_timeout(s8) == 2 * (12 - 9)
    m = len(s4.objects)  # R902: the two bounds differ by 2 M (D4 - D8) plus the search ends' difference
    assert compute_ccp_bound(s4) - compute_ccp_bound(s8) >= 2 * m * (12 - 9)


@pytest.mark.parametrize("protocol", ["ccp", "hcp", "ccp-batch", "ccp-coordinator"])
def test_R110_R1646_every_property_holds_on_reference_runs_with_every_world_option(protocol):
    """The chapter 16 predicates measure in the scenario's metric: a 4-connected run breaks none."""
    s = generate_scenario(3, 5, 1, nmax=2, area=Area(10, 8), **OPTIONS)
    sink = ListSink()
    result = run_scenario(s, RunOptions(protocol=protocol), sink)
    assert result.verdict == "finished"
    assert {k: v for k, v in check_all(sink.events, s).items() if v} == {}


def test_R110_R1645_cost_balance_measured_in_chebyshev_flags_a_4_connected_run():
    """Negative control: the cost-balance predicate with the wrong metric (8 for a 4-connected run)
    reports the reference's correct thresholds as violations, so the predicate does read the metric."""
    import dataclasses

    s = generate_scenario(3, 5, 1, nmax=2, area=Area(10, 8), moves=4)
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    wrong = dataclasses.replace(s, moves=8)
    assert any(v.rule == "R1645" for v in check_all(sink.events, wrong)["cost-balance"])


@pytest.mark.parametrize("protocol", sorted(MODELS))
def test_R110_R221_the_model_checker_honours_the_world_options(protocol):
    """R1706 with R105-R110, R221-R222: the model's paths under 4 moves, subarea starts and short
    sweeps satisfy every predicate, and its schedule is the reference engine's."""
    s = generate_scenario(2, 2, 1, nmax=2, area=Area(6, 4), **OPTIONS)
    model = MODELS[protocol](s, max_delay=1)
    report = explore(model)
    assert report.verdict == "ok", report.violation
    events = replay_path(MODELS[protocol](s, max_delay=1), report.witness)
    assert {k: v for k, v in check_all(events, s).items() if v} == {}
    if protocol != "hcp":  # HCP makes no schedule
        ref = ListSink()
        run_scenario(s, RunOptions(protocol=protocol), ref)
        assert [r["schedule"] for t, _, r in events if t == "schedule"][-1] == ref.of("schedule")[-1]["schedule"]


def test_R1834_the_agent_world_holds_the_options_only_when_not_the_defaults():
    base = generate_scenario(3, 4, 1, area=Area(10, 8))
    assert not {"moves", "start", "sweep"} & set(get_world(base))
    w = get_world(generate_scenario(3, 4, 1, area=Area(10, 8), **OPTIONS))
    assert (w["moves"], w["start"], w["sweep"]) == (4, "subarea", "short")


def test_R1834_R1835_an_implementation_ignoring_the_world_options_fails_every_world_vector(corpus):
    """Negative control: ostlab's server with moves, start and sweep ignored at every level fails
    exactly the world vectors (each names what went wrong) and passes every other one."""
    world = {v.id for v in corpus.vectors if "/world-" in v.id or "-world-" in v.id}
    assert len(world) >= 10
    good = {r.id: r for r in run_suite(SERVE, corpus, timeout=30).results if r.id in world}
    assert all(r.status == "pass" for r in good.values()), [(r.id, r.reason) for r in good.values()]
    bad = {r.id: r for r in run_suite(WRONG + ["world_ignored"], corpus, timeout=30).results}
    assert all(bad[i].status == "fail" for i in world), [i for i in world if bad[i].status != "fail"]
    assert all(r.status == "pass" for i, r in bad.items() if i not in world), \
        [(i, r.reason) for i, r in bad.items() if i not in world and r.status != "pass"]
    run_reasons = [bad[i].reason for i in world if i.startswith("run/")]
    assert all(("R404" in r or "R1106" in r) for r in run_reasons)  # the behaviour, not only the attachment


def test_R1835_the_corpus_covers_every_world_option_at_every_level(corpus):
    f = get_corpus_features(corpus)
    assert f["metric:decides"] & f["schedule:positive"] and f["moves:4"] & f["schedule:positive"]
    for level in ("run", "agent"):
        for feature in ("moves:4", "start:subarea", "sweep:short"):
            assert f[feature] & f[f"{level}:positive"], (level, feature)
    for protocol in ("ccp", "hcp", "ccp-batch", "ccp-coordinator"):
        assert f["moves:4"] & f[f"run:protocol:{protocol}"], protocol
    for protocol in ("ccp", "ccp-batch", "ccp-coordinator"):
        assert f["moves:4"] & f[f"agent:protocol:{protocol}"] or f["start:subarea"] & f[f"agent:protocol:{protocol}"]
    assert f["moves:4"] & f["start:subarea"] & f["sweep:short"]  # all three together
