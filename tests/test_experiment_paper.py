"""The paper experiment: design, methods, analysis of the claims, report folder (R1930-R1948)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from ostlab.experiments import methods as methods_mod
from ostlab.experiments import paper
from ostlab.experiments.methods import compute_method, get_unavailable, make_scenario
from ostlab.experiments.paper import (
    PAPER,
    PAPER_TABLE1,
    QUICK,
    analyse,
    build_tasks,
    get_gap_instance,
    get_set_seed,
    run_paper_experiment,
)
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

TINY = dataclasses.replace(QUICK, name="tiny", agents=(2, 4), objects=(1, 3, 5), sets=2, fig6_agents=2,
                           fig6_objects=(1, 3), table_objects=(1, 3, 5), gap_instances=4,
                           area=(40, 30), gap_area=(30, 20))


def test_R1940_design_and_seeds():
    """R1940: the paper's N, M and 10 sets; set k of M has seed 1000 M + k; Table 1's rows."""
    assert PAPER.agents == (10, 20, 30, 40, 50) and PAPER.sets == 10 and PAPER.nmax == 10
    assert PAPER.objects[0] == 1 and PAPER.objects[-1] == 200 and 60 in PAPER.fig6_objects
    assert PAPER.table_objects == (1, 10, 20, 30, 40, 50, 100, 150, 200)
    seeds = {get_set_seed(m, k) for m in PAPER.objects for k in range(10)}
    assert len(seeds) == len(PAPER.objects) * 10  # every set distinct


def test_R1940_same_object_sets_for_every_n():
    """R1940: a seed gives the same objects for every N >= nmax (the rule's reason, checked)."""
    sets = [generate_scenario(n, 30, get_set_seed(30, 4)).objects for n in PAPER.agents]
    assert all(s == sets[0] for s in sets)
    assert generate_scenario(5, 30, get_set_seed(30, 4)).objects != sets[0]  # control: N < nmax differs


def test_R1941_quick_design_is_a_reduction():
    """R1941: --quick uses a subset of the paper's N, M and fewer sets and instances."""
    assert set(QUICK.agents) <= set(PAPER.agents) and set(QUICK.objects) <= set(PAPER.objects)
    assert QUICK.sets < PAPER.sets and QUICK.gap_instances < PAPER.gap_instances


def test_R1942_tasks_in_order_without_unavailable_methods():
    """R1942, R1931: tasks follow the fixed order; methods not in the build get no task."""
    tasks = build_tasks(TINY, {})
    first = [t["method"] for t in tasks[:5]]
    assert first == ["C", "H", "L", "LB", "LBA"]
    paper_g = [t for t in tasks if t["method"] == "G" and t["area"] == list(TINY.area)]
    assert paper_g and {t["agents"] for t in paper_g} == {TINY.fig6_agents}
    without = build_tasks(TINY, {"H": "absent", "G": "absent"})
    assert not any(t["method"] in ("H", "G") for t in without)
    assert len(without) < len(tasks)


def test_R1932_R1934_task_scenario_and_method_task():
    """R1932, R1934: a task's scenario is R206's generator; task kind `method` runs one method."""
    from ostlab.experiments.sweep import compute_task

    t = {"kind": "method", "method": "C", "agents": 3, "objects": 4, "seed": 7, "nmax": 10, "area": [30, 20]}
    assert make_scenario(t) == generate_scenario(3, 4, 7, nmax=10, area=Area(30, 20))
    assert compute_task(t) == compute_method("C", make_scenario(t))


def test_R1930_R1933_simulated_methods_report_the_run():
    """R1930, R1933: C and H are the simulated makespans (the step engine agrees)."""
    s = generate_scenario(3, 4, 2, area=Area(30, 20))
    for method, protocol in (("C", "ccp"), ("H", "hcp")):
        ref = run_scenario(s, RunOptions(protocol=protocol)).summary
        got = compute_method(method, s)
        got.pop("breakdown", None), got.pop("coordination_end", None)
        assert got == {"makespan": ref["makespan"], "verdict": ref["verdict"], "steps": ref["steps"],
                       "messages": ref["messages"]["sent"]}


def test_R1930_bounds_are_below_ccp():
    """R1930: LB and LBA are provable bounds: never above the simulated CCP makespan."""
    for seed in range(3):
        s = generate_scenario(4, 6, seed, area=Area(40, 30))
        c = compute_method("C", s)["makespan"]
        assert compute_method("LB", s)["makespan"] <= c and compute_method("LBA", s)["makespan"] <= c


def test_R1931_missing_method_is_reported_not_available(monkeypatch, tmp_path):
    """R1931: without HCP in the build, H is 'not available yet' in the results and REPORT.md."""
    monkeypatch.setattr(methods_mod, "PROTOCOLS", {"ccp": object()})
    assert "H" in get_unavailable() and get_unavailable()["H"].startswith("not available yet")
    report, analysis = run_paper_experiment(tmp_path, progress=False, design=TINY)
    text = (tmp_path / "REPORT.md").read_text()
    assert "**H** (HCP (simulated)): not available yet" in text
    claim = next(c for c in analysis["claims"] if c["id"] == "c_le_h")
    assert claim["supported"] is None and "not available yet" in claim["unavailable"]


def _synthetic(design, value):
    """Tasks of ``design`` with made-up results value(method, N, M, k)."""
    tasks = build_tasks(design, {})
    results = []
    for t in tasks:
        k = t["seed"] % 1000
        results.append({"makespan": value(t["method"], t["agents"], t["objects"], k)})
    return tasks, results


def test_R1943_R1945_table1_and_claims_on_known_data():
    """R1943, R1945: speedups are C(10)/C(N); linear data with linear speedup supports the claims."""
    d = dataclasses.replace(TINY, agents=(10, 20), objects=(1, 10, 20, 30), table_objects=(1, 20, 30),
                            fig6_agents=10, fig6_objects=(1, 10), sets=2, gap_instances=0)
    # C = (1000 + 100 M) * 10 / N (+/- 1 by set: the mean removes it); H = 2 C; G = C; L = C / 2
    def value(method, n, m, k):
        c = (1000 + 100 * m) * 10 // n + (1 if k else -1)
        return {"C": c, "H": 2 * c, "G": c, "L": c // 2, "LB": c // 3, "LBA": c // 4}.get(method, c)
    tasks, results = _synthetic(d, value)
    a = analyse(d, tasks, results, {})
    row20 = next(r for r in a["table1"] if r["M"] == 20)
    assert row20["N=20"]["value"] == pytest.approx(((1000 + 2000) * 10 / 10) / ((1000 + 2000) * 10 / 20), abs=1e-3)
    claims = {c["id"]: c for c in a["claims"]}
    assert claims["linear"]["supported"] is True and claims["linear"]["statistic"]["value"] > 0.999
    assert claims["c_le_h"]["supported"] is True
    assert claims["c_close_g"]["supported"] is True and claims["l_below"]["supported"] is True
    # speedup exactly linear everywhere: near-linear holds, but M = 1 is not sublinear -> not supported
    assert claims["speedup"]["supported"] is False
    # the paper's side, from Table 1: efficiency = speedup / (N / 10); its least at M >= 20 is N = 50, M = 20
    assert claims["speedup"]["ours"]["paper_min_efficiency_M>=20"] == 0.852  # 4.26 / 5
    assert "min efficiency at M >= 20 0.852" in claims["speedup"]["paper"]
    assert a["c_over_lower_bound"]["10/20"] == pytest.approx(3.0, abs=0.01)  # R1947


def test_R1945_claims_fail_on_contrary_data():
    """R1945 negative control: H below C, quadratic growth and a far GA make the claims fail."""
    d = dataclasses.replace(TINY, agents=(10, 20), objects=(1, 10, 20, 30), table_objects=(1, 20),
                            fig6_agents=10, fig6_objects=(1, 10), sets=1, gap_instances=0)
    def value(method, n, m, k):
        c = 1000 + 50 * m * m
        return {"C": c, "H": c - 10, "G": c // 2, "L": 10 * c}.get(method, c)
    a = analyse(d, *_synthetic(d, value), {})
    claims = {c["id"]: c for c in a["claims"]}
    assert claims["linear"]["supported"] is False
    assert claims["c_le_h"]["supported"] is False and claims["c_le_h"]["ours"]["violations"]
    assert claims["c_close_g"]["supported"] is False and claims["l_below"]["supported"] is False


def test_R1946_gap_instances_and_statistics():
    """R1946: instance sizes cycle over N 2..5 and M 2..7; gaps are makespan / OPT - 1."""
    sizes = {get_gap_instance(i)[:2] for i in range(24)}
    assert sizes == {(n, m) for n in range(2, 6) for m in range(2, 8)}
    d = dataclasses.replace(TINY, objects=(), table_objects=(), fig6_objects=(), gap_instances=8)
    tasks = build_tasks(d, {})
    results = [{"makespan": 110 if t["method"] == "C" and t["seed"] == 900_003 else 100, "proven": True}
               for t in tasks]
    gaps = analyse(d, tasks, results, {})["optimality_gap"]
    assert gaps["C"]["instances"] == 8 and gaps["C"]["p100"] == pytest.approx(0.1)
    assert gaps["C"]["worst"]["seed"] == 900_003 and gaps["C"]["optimal_share"] == pytest.approx(7 / 8)
    assert gaps["G"]["p100"] == 0
    # a gap instance whose C result is missing (its task not run yet) is left out of C's gaps alone
    missing = [None if t["method"] == "C" and t["seed"] == 900_003 else r for t, r in zip(tasks, results)]
    gaps = analyse(d, tasks, missing, {})["optimality_gap"]
    assert gaps["C"]["instances"] == 7 and gaps["C"]["p100"] == 0 and gaps["G"]["instances"] == 8


def test_R1944_R1948_report_folder(tmp_path):
    """R1944, R1948: the folder's files; Table 1 sets the paper's reading beside ours; no timings."""
    run_paper_experiment(tmp_path, progress=False, design=TINY)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"results.json", "REPORT.md", "fig5.csv", "fig5.png", "fig6.csv", "fig6.md", "fig6.png",
            "table1.csv", "table1.md", "gap.csv", "gap.md", "tasks"} <= names
    doc = json.loads((tmp_path / "results.json").read_text())
    means = doc["analysis"]["means"]
    fig5 = (tmp_path / "fig5.csv").read_text().splitlines()
    assert fig5[0] == "M," + ",".join(f"C N={n}" for n in TINY.agents) + "," + ",".join(
        f"C N={n} sd" for n in TINY.agents)
    assert fig5[1].split(",")[1] == str(means[f"C/{TINY.agents[0]}/{TINY.objects[0]}"])
    report = (tmp_path / "REPORT.md").read_text()
    assert "damaged copy" in report and "wall" not in report.lower()
    assert "seconds" not in json.dumps(doc) and "time_s" not in json.dumps(doc)
    assert PAPER_TABLE1[150] == (2.05, 3.01, 3.95, 4.83)


def test_R1947_R1945_lower_bound_ratio_is_of_the_data_and_l_below_names_its_violations():
    """R1947: C / LB is the ratio of the data's means (replicate 0), not of a bootstrap replicate;
    R1945's claim 5 lists exactly the (method, M) where L is not below."""
    d = dataclasses.replace(TINY, agents=(10, 20), objects=(1, 10, 20, 30), table_objects=(1, 20, 30),
                            fig6_agents=10, fig6_objects=(1, 10), sets=4, gap_instances=0)

    def value(method, n, m, k):  # sets differ a lot, so replicates differ from the data
        c = 100 * (k + 1) ** 2
        return {"C": c, "H": 2 * c, "G": c, "L": c // 2 if m == 1 else 3 * c, "LB": 10 * (k + 1),
                "LBA": 5}.get(method, c)
    tasks, results = _synthetic(d, value)
    a = analyse(d, tasks, results, {})
    assert a["c_over_lower_bound"]["10/20"] == 30.0  # mean(100, 400, 900, 1600) / mean(10, 20, 30, 40)
    claim = next(c for c in a["claims"] if c["id"] == "l_below")
    assert claim["supported"] is False
    assert claim["ours"]["violations"] == [["C", 10, 2250.0, 750.0], ["H", 10, 2250.0, 1500.0],
                                           ["G", 10, 2250.0, 750.0]]


def test_R1930_method_cs_is_the_coordination_algorithm_on_ccps_problem():
    """CS (METHOD_NAMES; not yet listed in R1930's text): R704-R706's schedule of the scenario's problem."""
    from ostlab.experiments.methods import compute_method
    from ostlab.refimpl.baselines import get_ccp_problem
    from ostlab.spec.coordination import compute_schedule
    from ostlab.spec.scenario import generate_scenario

    s = generate_scenario(agents=3, objects=5, seed=4)
    got = compute_method("CS", s)
    assert got == {"makespan": compute_schedule(get_ccp_problem(s)).makespan} and got["makespan"] > 0
