"""The experiment, research-grade: options, bootstrap, breakdown, readings, figures, sensitivity (R1970-R1987)."""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
from pathlib import Path

import numpy as np
import pytest

from ostlab.experiments import paper
from ostlab.experiments.breakdown import PARTS, BreakdownSink, compute_breakdown, sum_parts
from ostlab.experiments.methods import compute_method, make_scenario
from ostlab.experiments.paper import (PAPER_TABLE1, PAPER_TABLE1_B, QUICK, _solve_factor, analyse, build_tasks,
                                      run_paper_experiment)
from ostlab.experiments.sensitivity import SENSITIVITY_QUICK, VARIATIONS, build_study, run_sensitivity
from ostlab.experiments.stats import decide, get_cell_stats, get_replicate_indices
from ostlab.experiments.sweep import compute_task
from ostlab.refimpl.engine import RunOptions
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

TINY = dataclasses.replace(QUICK, name="tiny", agents=(2, 4), objects=(1, 3, 5), sets=3, fig6_agents=2,
                           fig6_objects=(1, 3), table_objects=(1, 3, 5), gap_instances=0,
                           area=(40, 30), gap_area=(30, 20), base_agents=2)
TINY_SENS = dataclasses.replace(SENSITIVITY_QUICK, agents=(2, 4), objects=(1, 3, 5), sets=2, fig6_agents=2,
                                fig6_objects=(1, 3), table_objects=(1, 5), area=(40, 30), base_agents=2)
ROOT = Path(__file__).resolve().parents[1]


def _synthetic(design, value):
    tasks = build_tasks(design, {})
    return tasks, [{"makespan": value(t["method"], t["agents"], t["objects"], t["seed"] % 1000)} for t in tasks]


def test_R1970_options_enter_tasks_only_when_not_default():
    d = dataclasses.replace(TINY, options=(("base", "centre"), ("moves", 8), ("sensor_range", 2)), ga=(("population", 4),))
    t = build_tasks(d, {})
    c = next(x for x in t if x["method"] == "C")
    assert c["base"] == "centre" and c["sensor_range"] == 2 and "moves" not in c
    assert next(x for x in t if x["method"] == "G")["ga"] == {"population": 4}
    plain = build_tasks(TINY, {})
    assert not any(k in plain[0] for k in ("base", "moves", "sensor_range", "sweep", "ndist", "ga"))
    s = make_scenario(c)
    assert s.base == (19, 14) and s.sensor_range == 2
    gap = build_tasks(dataclasses.replace(d, gap_instances=2), {})
    assert all("base" not in x for x in gap if x["area"] == list(d.gap_area))


def test_R1970_option_errors_are_one_line(cli, tmp_path):
    from ostlab.commands.experiment import parse_options
    from ostlab.spec.errors import InputError

    assert parse_options(("moves=4", "base=centre")) == (("base", "centre"), ("moves", 4))
    for bad, needle in (("colour=red", "must be KEY=VALUE"), ("moves=5", "moves must be one of"),
                        ("base=attic", "base must be one of"), ("sensor_range=x", "must be an integer")):
        with pytest.raises(InputError, match=needle):
            parse_options((bad,))
    r = cli("experiment", "paper", "--option", "moves=5", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "--option: moves must be one of" in r.stderr and "Traceback" not in r.stderr


def test_R1971_replicates_are_seeded_paired_and_row_0_is_the_data():
    a = get_replicate_indices(4, (1, 10), boot=50, seed=3)
    b = get_replicate_indices(4, (1, 10), boot=50, seed=3)
    assert all((a[m] == b[m]).all() for m in a)
    assert (a[1][0] == np.arange(4)).all() and a[1].shape == (51, 4)
    assert not (get_replicate_indices(4, (1, 10), boot=50, seed=4)[1] == a[1]).all()  # control: seed matters


def test_R1972_cell_statistics():
    reps = get_replicate_indices(4, (1,), boot=400, seed=1)[1]
    st = get_cell_stats(np.array([10.0, 12.0, 14.0, 16.0]), reps)
    assert st["mean"] == 13.0 and st["sd"] == pytest.approx(np.std([10, 12, 14, 16], ddof=1))
    assert 10 <= st["ci_low"] < 13 < st["ci_high"] <= 16


def test_R1973_a_claim_that_flips_under_resampling_is_inconclusive():
    assert decide(True, 0.96) == "supported" and decide(False, 0.02) == "refuted"
    assert decide(True, 0.7) == "inconclusive" and decide(False, 0.3) == "inconclusive"
    d = dataclasses.replace(TINY, agents=(2, 4), objects=(1, 3, 5), sets=6, fig6_objects=(1, 3))

    # C below H on average, but by less than the spread: one set has H far below C
    def close(method, n, m, k):
        c = 1000 + 100 * m
        return {"H": c + (60 if k else -250), "G": c, "L": c // 2}.get(method, c)

    claims = {c["id"]: c for c in analyse(d, *_synthetic(d, close), {})["claims"]}
    assert claims["c_le_h"]["supported"] is True and claims["c_le_h"]["verdict"] == "inconclusive"
    assert 0.05 < claims["c_le_h"]["probability"] < 0.95

    def far(method, n, m, k):  # negative control: a clear margin is supported
        c = 1000 + 100 * m + k
        return {"H": 2 * c, "G": c, "L": c // 2}.get(method, c)

    claims = {c["id"]: c for c in analyse(d, *_synthetic(d, far), {})["claims"]}
    assert claims["c_le_h"]["verdict"] == "supported" and claims["c_le_h"]["probability"] == 1.0


@pytest.mark.parametrize("kw", [{}, {"moves": 4}, {"start": "subarea"}, {"sweep": "short"}, {"base": (19, 9)}])
@pytest.mark.parametrize("seed", [0, 1])
def test_R1975_R1976_breakdown_sums_to_the_makespan_and_matches_the_events(kw, seed):
    s = generate_scenario(4, 6, seed, nmax=3, area=Area(40, 20), **kw)
    run = run_scenario_fast(s, RunOptions(protocol="ccp"))
    b = compute_breakdown(s, run)
    assert all(sum(a.values()) == run.summary["makespan"] for a in b["agents"])
    assert all(a[p] >= 0 for a in b["agents"] for p in PARTS)
    sink = BreakdownSink(s)
    run_scenario_fast(s, RunOptions(protocol="ccp", keyframe_interval=0), sink=sink)
    assert sink.result() == b["agents"]
    assert sum(sum_parts(b).values()) == 4 * run.summary["makespan"]
    if kw.get("start") == "subarea":
        assert all(a["walk"] == 0 for a in b["agents"])
    else:
        assert any(a["walk"] > 0 for a in b["agents"])


def test_R1976_negative_control_a_stream_without_the_motion_rows_disagrees():
    s = generate_scenario(4, 6, 0, nmax=3, area=Area(40, 20))
    run = run_scenario_fast(s, RunOptions(protocol="ccp"))

    class Deaf(BreakdownSink):  # drops the HELPING transitions: going to objects counts as waiting
        def emit(self, topic, step, record):
            if not (topic == "fsa" and record.get("to") == "HELPING"):
                super().emit(topic, step, record)

    sink = Deaf(s)
    run_scenario_fast(s, RunOptions(protocol="ccp", keyframe_interval=0), sink=sink)
    assert sink.result() != compute_breakdown(s, run)["agents"]


def test_R1975_method_c_reports_the_breakdown():
    t = {"kind": "method", "method": "C", "agents": 3, "objects": 4, "seed": 7, "nmax": 10, "area": [30, 20]}
    r = compute_task(t)
    assert sum(r["breakdown"].values()) == 3 * r["makespan"] and r["coordination_end"] < r["makespan"]
    assert "breakdown" not in compute_method("H", make_scenario(t))


def test_R1978_both_readings_of_table_1():
    assert PAPER_TABLE1_B[50] == PAPER_TABLE1[150] and 150 not in PAPER_TABLE1_B
    assert PAPER_TABLE1_B[100] == PAPER_TABLE1[100] and len(PAPER_TABLE1_B) == len(PAPER_TABLE1) - 1
    d = dataclasses.replace(TINY, agents=(10, 20, 30, 40, 50), objects=(1, 20, 30, 40, 50, 100, 150, 200),
                            table_objects=(1, 20, 30, 40, 50, 100, 150, 200), sets=2, fig6_agents=10,
                            fig6_objects=(1,), base_agents=10)

    def value(method, n, m, k):  # speedups equal the paper's reading B exactly
        row = PAPER_TABLE1_B.get(m)
        sp = dict(zip((20, 30, 40, 50), row)) if row else {}
        return 100_000 if n == 10 else round(100_000 / (sp.get(n) or n / 10))

    a = analyse(d, *_synthetic(d, value), {})
    r = a["readings"]
    assert r["B"]["rms_log_ratio"] < 1e-4 and r["B"]["inside_ci"] == r["B"]["compared"]
    assert r["A"]["rms_log_ratio"] > 0.005  # control: reading A does not fit these data
    assert any("100 -> 150" in x for x in r["A"]["dips_from_M=40"])
    assert not any("40 -> 50" in x or "50 -> 100" in x for x in r["B"]["dips_from_M=40"])


def test_R1978_a_flat_step_is_not_a_falling_step(monkeypatch):
    """R1978: the falling steps of each column from M = 40 on: a step to an equal value does not fall,
    a step before M = 40 is not counted, an unreadable cell is skipped."""
    reading = {30: (2.5, 3.0, None, 4.0), 40: (2.0, 3.0, None, 4.0), 50: (2.0, 3.1, 3.5, None),
               100: (1.9, 3.1, 3.4, 4.0)}
    monkeypatch.setattr(paper, "READINGS", {"T": reading})
    r = paper._compare_readings(TINY, [], TINY.base_agents)["T"]
    assert r["dips_from_M=40"] == ["N = 20: M = 50 -> 100", "N = 40: M = 50 -> 100"]
    assert r["column_steps"]["30"] == [0.0, 0.1, 0.0]  # the flat steps are there, only not falling


def test_R1980_linear_reason_names_the_n_with_the_lowest_r2():
    """R1980: the linear claim's explanation names the N whose line of mean C against M fits worst."""
    def value(method, n, m, k):  # N = 2 exactly linear in M, N = 4 curved
        return 1000 + (100 * m if n == 2 else 20 * m * m)

    a = analyse(TINY, *_synthetic(TINY, value), {})
    fits = next(c for c in a["claims"] if c["id"] == "linear")["ours"]["fits"]
    assert fits["2"]["r2"]["value"] == pytest.approx(1.0) and fits["4"]["r2"]["value"] < 0.99
    text = " ".join(a["reasons"]["linear"])
    assert text.startswith("The lowest R^2 is at N = 4:") and f"slope {fits['4']['slope']} " in text


def test_R1979_absolute_times_are_the_largest_means_against_the_axis_tops():
    """R1979: Fig. 5's absolute time is our largest mean C over every (N, M), Fig. 6's the largest
    mean of H, C, G, L at N = fig6_agents; each with the paper's axis top over it."""
    base = {"H": 5000, "C": 1000, "G": 3000, "L": 2000}

    def value(method, n, m, k):  # every set of a cell the same: its mean is this value
        return base.get(method, 900) + 7 * m - n

    a = analyse(TINY, *_synthetic(TINY, value), {})["absolute"]
    top5, n5, m5 = max((value("C", n, m, 0), n, m) for n in TINY.agents for m in TINY.objects)
    assert (top5, n5, m5) == (1033, 2, 5)  # the largest M with the smallest N, not the first or last cell
    assert a["fig5"] == {"ours_max": top5, "N": n5, "M": m5, "paper_axis_top": 120_000,
                         "axis_over_ours": round(120_000 / top5, 3)}
    top6, k6, m6 = max((value(k, TINY.fig6_agents, m, 0), k, m) for k in "HCGL" for m in TINY.fig6_objects)
    assert a["fig6"] == {"ours_max": top6, "method": k6, "M": m6, "paper_axis_top": 40_000,
                         "axis_over_ours": round(40_000 / top6, 3)}
    assert (k6, m6) == ("H", 3)


def test_R1979_R1980_absolute_times_and_computed_reasons():
    assert _solve_factor(100, 100, 50, 25, 2.0, (100 + 2 * 100) / (50 + 2 * 25) / 2.0) == pytest.approx(2.0, rel=1e-3)
    # the factor at an end of 1/20..20 is found (the target met exactly there), one past it is None
    assert _solve_factor(100, 100, 50, 25, 2.0, (100 + 20 * 100) / (50 + 20 * 25) / 2.0) == 20.0
    assert _solve_factor(100, 100, 50, 25, 2.0, (100 + 21 * 100) / (50 + 21 * 25) / 2.0) is None
    d = dataclasses.replace(TINY, agents=(10, 50), objects=(1, 20, 30), table_objects=(1, 20), sets=2,
                            fig6_agents=10, fig6_objects=(1, 20), base_agents=10, area=(500, 200))
    tasks = build_tasks(d, {})
    results = [compute_task(t) if t["method"] == "C" else {"makespan": 10 ** 6} for t in tasks]
    a = analyse(d, tasks, results, {})
    assert a["absolute"]["fig5"]["paper_axis_top"] == 120_000
    reasons = " ".join(a["reasons"]["speedup"])
    bd = a["breakdown"]["50/20"]
    assert f"{bd['coordination_end']:.0f} at N = 50" in reasons  # the text carries the computed numbers
    results2 = [dict(r, makespan=r["makespan"] + 500) if t["method"] == "C" else r for t, r in zip(tasks, results)]
    assert " ".join(analyse(d, tasks, results2, {})["reasons"]["speedup"]) != reasons


def test_R1972_R1977_R1981_report_folder_files_and_figures(tmp_path):
    """R1972, R1977, R1981 (byte-identical figures across executors: test_sweeps' R1923 tests)."""
    run_paper_experiment(tmp_path, progress=False, design=TINY)
    names = {p.name for p in tmp_path.iterdir()}
    for stem in ("fig5", "fig6", "table1", "table1_ratio"):
        assert {f"{stem}.png", f"{stem}.svg", f"{stem}.pdf"} <= names
    rows = list(csv.DictReader(io.StringIO((tmp_path / "runs.csv").read_text())))
    c = [r for r in rows if r["method"] == "C"]
    assert len(c) == len(TINY.agents) * len(TINY.objects) * TINY.sets
    assert all(abs(sum(float(r[p]) for p in PARTS) - int(r["makespan"])) < 0.05 for r in c)
    assert {"breakdown.csv", "cells.csv"} <= names
    svg = (tmp_path / "fig5.svg").read_text()
    assert "<dc:date>" not in svg
    report = (tmp_path / "REPORT.md").read_text()
    assert "Reading A" in report and "Reading B" in report and "P(holds)" in report


def test_R1974_cell_run_reuses_the_cache_and_extends_sets(cli, tmp_path):
    out = tmp_path / "o"
    cell = dataclasses.replace(QUICK, agents=(10,), objects=(1,), methods=("C",), gap_instances=0)
    r1, _ = paper.run_cells(out, dataclasses.replace(cell, sets=2), progress=False)
    assert r1.computed == 2
    r2, lines2 = paper.run_cells(out, dataclasses.replace(cell, sets=3), progress=False)
    assert (r2.computed, r2.reused) == (1, 2) and lines2[2].startswith("C 10 1:")
    r = cli("experiment", "paper", "--quick", "--agents", "10", "--objects", "1", "--methods", "C", "--sets", "3",
            "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "0 computed, 3 reused" in r.stdout and r.stdout.splitlines()[2] == lines2[2]
    assert not (out / "REPORT.md").exists()


def test_R1982_R1983_sensitivity_study(tmp_path):
    names = [v.name for v in VARIATIONS]
    assert {"sensor_range=0", "base=centre", "base=subarea", "moves=4", "sweep=short", "ndist=low",
            "ga=80x200"} <= set(names)
    study = dict(build_study(TINY_SENS))
    assert "G" not in study["moves=4"].methods and "G" in study["baseline"].methods
    assert sum(1 for k in study if k.startswith("search:")) == 24
    vs = [v for v in VARIATIONS if v.name in ("baseline", "sensor_range=3", "base=subarea")]
    report, doc = run_sensitivity(tmp_path, design=TINY_SENS, variations=vs, search=False, progress=False)
    assert report.complete
    res = doc["results"]
    assert set(res) == {"baseline", "sensor_range=3", "base=subarea"}
    assert res["baseline"]["speedup"] != res["base=subarea"]["speedup"]
    text = (tmp_path / "SENSITIVITY.md").read_text()
    assert "Which conclusions depend on which choices" in text and "sensor_range=3" in text


def test_R1985_sensitivity_writes_into_a_new_nested_folder(tmp_path):
    """R1985: the study's files are written into the folder given, created with its parents when missing
    (the task store elsewhere, so nothing else makes the folder)."""
    out = tmp_path / "new" / "nested" / "study"
    vs = [v for v in VARIATIONS if v.name == "baseline"]
    report, _ = run_sensitivity(out, design=TINY_SENS, variations=vs, search=False, progress=False,
                                store=tmp_path / "store")
    assert report.complete
    assert {"SENSITIVITY.md", "sensitivity.csv", "results.json"} <= {p.name for p in out.iterdir()}


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                    reason="dask.distributed is not installed (pip install 'ostlab[dask]')")
def test_R1985_sensitivity_on_dask_equals_local_byte_for_byte(tmp_path):
    from distributed import LocalCluster

    vs = [v for v in VARIATIONS if v.name in ("baseline", "moves=4")]
    run_sensitivity(tmp_path / "local", design=TINY_SENS, variations=vs, search=False, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        report, _ = run_sensitivity(tmp_path / "dask", design=TINY_SENS, variations=vs, search=False,
                                    progress=False, scheduler=cluster.scheduler_address)
    assert report.complete and report.computed > 0
    for name in ("SENSITIVITY.md", "sensitivity.csv", "results.json"):
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "dask" / name).read_bytes()


def test_R1986_bench_experiment_times_both_studies(monkeypatch, capsys):
    from ostlab.bench import experiment as bench
    from ostlab.experiments import sensitivity

    monkeypatch.setattr(bench, "QUICK", dataclasses.replace(TINY, sets=1, gap_instances=3))
    small = dataclasses.replace(TINY_SENS, objects=(1, 3), table_objects=(1, 3), fig6_objects=(1,), sets=1)
    monkeypatch.setattr(sensitivity, "SENSITIVITY_QUICK", small)
    monkeypatch.setattr(sensitivity, "VARIATIONS", VARIATIONS[:2])
    bench.main(["--quick", "--sensitivity", "--jobs", "1"])
    out = capsys.readouterr().out
    assert "tiny" in out and small.name in out and "target/wall" in out


def test_R1987_committed_report_reproduces_a_cell():
    """R1987: one cell of docs/experiment recomputed from its seeds gives the committed numbers."""
    folder = ROOT / "docs" / "experiment"
    cells = {(r["method"], r["N"], r["M"]): r for r in csv.DictReader(io.StringIO((folder / "cells.csv").read_text()))}
    runs = [r for r in csv.DictReader(io.StringIO((folder / "runs.csv").read_text()))
            if r["method"] == "C" and r["N"] == "50" and r["M"] == "20"]
    assert len(runs) == 10
    got = []
    for r in runs:
        t = {"kind": "method", "method": "C", "agents": 50, "objects": 20, "seed": int(r["seed"]), "nmax": 10,
             "area": [500, 200]}
        res = compute_task(t)
        assert res["makespan"] == int(r["makespan"])
        assert all(abs(res["breakdown"][p] / 50 - float(r[p])) < 0.006 for p in PARTS)
        got.append(res["makespan"])
    c = cells[("C", "50", "20")]
    assert float(c["mean"]) == pytest.approx(np.mean(got), abs=1e-3)
    assert float(c["sd"]) == pytest.approx(np.std(got, ddof=1), abs=1e-3)
    assert "Reading B" in (folder / "REPORT.md").read_text()


def test_R1984_search_grid_fit_and_the_hypothesis_is_not_a_default():
    from ostlab.experiments import sensitivity as sens
    from ostlab.experiments.methods import SCENARIO_OPTIONS

    study = dict(build_study(TINY_SENS))
    grid = {k: d for k, d in study.items() if k.startswith("search:")}
    assert all(d.methods == ("C",) for d in grid.values())
    assert {dict(d.options)["sensor_range"] for d in grid.values()} == {0, 1, 2, 3}
    d = dataclasses.replace(sens.SENSITIVITY, objects=(1, 200))
    analysis = {"table1": [{"M": 1, "N=30": {"value": 2.07 * np.e ** 0.1}, "N=50": {"value": 2.66 * np.e ** -0.1}}],
                "cells": {"C/10/200": {"mean": 100_000.0}}}
    fit = sens._fit(d, analysis)
    assert fit["table1_rms_A"] == pytest.approx(0.1, abs=1e-4) and fit["table1_cells_A"] == 2
    assert fit["axis_over_C_max"] == 1.2
    assert SCENARIO_OPTIONS == {"sensor_range": 1, "base": "corner", "moves": 8, "sweep": "long", "ndist": "uniform"}


def test_R1971_defaults_are_2000_replicates_of_seed_151971_drawn_per_m_in_order():
    """R1971's numbers stated here (not read from the module): one integers() call per M, in order."""
    got = get_replicate_indices(3, (5, 2))
    rng = np.random.Generator(np.random.PCG64(151971))
    for m in (5, 2):
        want = rng.integers(0, 3, size=(2000, 3))
        assert got[m].shape == (2001, 3) and (got[m][0] == [0, 1, 2]).all() and (got[m][1:] == want).all()
    assert get_replicate_indices(0, (1,), boot=4)[1].shape == (5, 0)


def test_R1972_interval_is_the_central_95_percent_with_linear_interpolation():
    from ostlab.experiments.stats import get_interval

    assert get_interval(np.arange(101.0)) == pytest.approx((2.5, 97.5), abs=1e-9)
    assert get_interval(np.arange(11.0), level=0.8) == pytest.approx((1.0, 9.0), abs=1e-9)
    values = np.array([3.0, 9.0, 4.0, 20.0])
    reps = get_replicate_indices(4, (1,), boot=300, seed=2)[1]
    means = values[reps].mean(axis=1)[1:]  # replicate 0 (the data) is not a replicate
    st = get_cell_stats(values, reps)
    assert (st["ci_low"], st["ci_high"]) == (np.percentile(means, 2.5), np.percentile(means, 97.5))
    assert st["n"] == 4 and st["mean"] == 9.0
    one = get_cell_stats(np.array([7.0]), get_replicate_indices(1, (1,), boot=5, seed=0)[1])
    assert one["sd"] == 0.0 and one["n"] == 1 and one["ci_low"] == one["ci_high"] == 7.0


def test_R1973_the_95_percent_boundary_is_inclusive_on_both_sides():
    assert decide(True, 0.95) == "supported" and decide(True, 0.9499) == "inconclusive"
    assert decide(False, 0.05) == "refuted" and decide(False, 0.0501) == "inconclusive"
    assert decide(True, 0.01) == "inconclusive" and decide(False, 0.99) == "inconclusive"


def test_R1984_report_lists_the_twelve_best_search_configurations(tmp_path):
    """R1984: with the search, SENSITIVITY.md has the grid's table, best Table 1 fit first, 12 rows."""
    from ostlab.experiments.sensitivity import VARIATIONS as ALL, run_sensitivity

    vs = [v for v in ALL if v.name == "baseline"]
    _, doc = run_sensitivity(tmp_path, design=TINY_SENS, variations=vs, search=True, progress=False)
    text = (tmp_path / "SENSITIVITY.md").read_text()
    table = text[text.index("Best Table 1 fit"):].split("\n\n")[1].splitlines()
    assert table[0].startswith("| configuration | table1_rms_A | table1_rms_B |")
    rows = [ln.split(" | ")[0].lstrip("| ") for ln in table[2:]]
    assert len(rows) == 12 and len(set(rows)) == 12 and all(r.startswith("r=") for r in rows)


def _largest_c_over_h(worst: tuple) -> str:
    """The reading of R1980's c_le_h reasons for synthetic makespans where C/H peaks at ``worst`` = (N, M)."""
    d = dataclasses.replace(TINY, sets=6)

    def value(method, n, m, k):
        c = 1000 + 100 * m
        return {"H": c * 5 // 4 if (n, m) == worst else 2 * c, "G": c, "L": c // 2}.get(method, c)

    lines = analyse(d, *_synthetic(d, value), {})["reasons"]["c_le_h"]
    return next(line for line in lines if line.startswith("The largest C/H"))


def test_R1980_the_largest_c_over_h_is_named_with_its_ratio_and_interval():
    """R1980: the c_le_h reasons name the point of the largest C/H and its value, the cell's mean C over
    its mean H (here 4/5 at N = 4, M = 3, every other point 1/2), with its bootstrap interval."""
    assert _largest_c_over_h((4, 3)) == ("The largest C/H is at N = 4, M = 3: 0.8000 [0.8000, 0.8000]; in 0% of "
                                         "the replicates H is below C there, so the claim 'at every point' rests "
                                         "on this point.")
    # negative control: the peak moved to another point moves the sentence with it
    assert _largest_c_over_h((2, 5)).startswith("The largest C/H is at N = 2, M = 5: 0.8000 ")


def test_the_report_counts_each_runs_verdict_once():
    """The analysis's run verdicts (REPORT.md's "Run verdicts") count every task's verdict once per method; H's
    deadlocked runs at one point are counted apart from its finished ones (the negative control: a second kind)."""
    tasks, results = _synthetic(TINY, lambda method, n, m, k: 1000 + m)
    results = [dict(r, verdict="deadlock" if t["method"] == "H" and t["objects"] == 5 else "finished")
               for t, r in zip(tasks, results)]
    want: dict = {}
    for t, r in zip(tasks, results):
        want.setdefault(t["method"], {}).setdefault(r["verdict"], 0)
        want[t["method"]][r["verdict"]] += 1
    got = analyse(TINY, tasks, results, {})["verdicts"]
    assert got == want and set(got["H"]) == {"deadlock", "finished"} and got["C"] == {"finished": len(
        [t for t in tasks if t["method"] == "C"])}
