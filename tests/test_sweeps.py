"""Sweeps: resumable, failure-tolerant, and identical byte for byte on every executor (R1920-R1925)."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from ostlab.experiments.paper import QUICK, run_paper_experiment
from ostlab.experiments.sweep import ResultStore, get_task_key, run_sweep

TINY = dataclasses.replace(QUICK, name="tiny", agents=(2, 4), objects=(1, 3, 5), sets=2, fig6_agents=2,
                           fig6_objects=(1, 3), table_objects=(1, 3, 5), gap_instances=4,
                           area=(40, 30), gap_area=(30, 20))


def _echo_tasks(n):
    return [{"kind": "echo", "value": i} for i in range(n)]


def _folder_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


def test_R1921_task_key_is_a_content_hash():
    """R1921: equal tasks share a key whatever their key order; different tasks do not."""
    assert get_task_key({"kind": "echo", "value": 1}) == get_task_key({"value": 1, "kind": "echo"})
    assert get_task_key({"kind": "echo", "value": 1}) != get_task_key({"kind": "echo", "value": 2})


def test_a_sweep_leaves_its_finished_bar_on_standard_error(tmp_path, capsys):
    """A sweep's bar (R2215's experiment tasks) stays on standard error when it is done: the last thing
    written is the whole bar, then a newline. This is ostlab's choice for its long sweeps, so that the
    count of tasks can still be read after the run; no rule requires it (R2215 says only when a bar is
    shown)."""
    run_sweep(_echo_tasks(3), ResultStore(tmp_path), progress=True, desc="sweep")
    err = capsys.readouterr().err
    assert err.endswith("\n") and "3/3" in err.rstrip("\n").split("\r")[-1]


def test_R1922_rerun_recomputes_only_missing_results(tmp_path):
    """R1922: delete some stored results; a rerun computes exactly those and returns the same."""
    store = ResultStore(tmp_path)
    tasks = _echo_tasks(12)
    first = run_sweep(tasks, store, progress=False)
    assert first.computed == 12 and first.reused == 0
    for t in tasks[3:6]:
        store.path(get_task_key(t)).unlink()
    again = run_sweep(tasks, store, progress=False)
    assert (again.computed, again.reused) == (3, 9)
    assert again.results == first.results == [{"value": i} for i in range(12)]


def test_R1922_corrupt_result_file_is_recomputed(tmp_path):
    """R1922: a damaged result file counts as missing (never as a result)."""
    store = ResultStore(tmp_path)
    tasks = _echo_tasks(3)
    run_sweep(tasks, store, progress=False)
    store.path(get_task_key(tasks[1])).write_text('{"task": ', encoding="utf-8")
    again = run_sweep(tasks, store, progress=False)
    assert again.computed == 1 and again.results[1] == {"value": 1}


@pytest.mark.parametrize("jobs", [1, 2])
def test_R1922_failing_task_does_not_lose_the_others(tmp_path, jobs):
    """R1922: a task that raises is reported; every other result is kept on disk."""
    store = ResultStore(tmp_path)
    tasks = _echo_tasks(6)
    tasks[2] = {"kind": "echo", "value": 2, "fail": True}
    report = run_sweep(tasks, store, jobs=jobs, progress=False)
    assert [t for t, _ in report.failures] == [tasks[2]] and "asked to fail" in report.failures[0][1]
    assert report.results[2] is None and all(report.results[i] == {"value": i} for i in (0, 1, 3, 4, 5))
    assert run_sweep(tasks[:2] + tasks[3:], store, progress=False).computed == 0


def test_R1922_killed_worker_does_not_lose_finished_results(tmp_path):
    """R1922: a worker process that dies breaks the pool; finished results stay, a rerun resumes."""
    store = ResultStore(tmp_path)
    tasks = _echo_tasks(4)
    run_sweep(tasks, store, progress=False)  # finished before the crash
    more = tasks + [{"kind": "die", "value": 99}] + _echo_tasks(8)[4:]
    report = run_sweep(more, store, jobs=2, progress=False)
    assert report.failures and any(t["kind"] == "die" for t, _ in report.failures)
    assert report.results[:4] == [{"value": i} for i in range(4)]
    healthy = [t for t in more if t["kind"] != "die"]
    final = run_sweep(healthy, store, progress=False)
    assert final.complete and final.results == [{"value": i} for i in range(8)]
    assert final.reused >= 4


def test_R1922_worker_dying_mid_chunk_keeps_the_results_it_finished(tmp_path):
    """R1922: tasks travel in chunks; a worker that dies keeps what it finished of its chunk."""
    from ostlab.experiments.sweep import MAX_CHUNK

    store = ResultStore(tmp_path)
    tasks = _echo_tasks(40)
    tasks.insert(5, {"kind": "die", "value": 99})  # 41 tasks on 2 workers: chunks of 2, [4, die]
    assert 41 // (2 * 8) == 2 <= MAX_CHUNK
    report = run_sweep(tasks, store, jobs=2, progress=False)
    assert any(t["kind"] == "die" for t, _ in report.failures)
    assert report.results[4] == {"value": 4} and store.get(tasks[4]) == {"value": 4}
    assert all(r is None or r == {"value": t["value"]} for t, r in zip(tasks, report.results))
    healthy = [t for t in tasks if t["kind"] != "die"]
    final = run_sweep(healthy, store, progress=False)
    assert final.complete and final.reused >= 5 and final.results == [{"value": i} for i in range(40)]


def test_R1922_chunks_cover_every_task_once_costliest_first():
    """R1922: chunks are consecutive tasks, at most MAX_CHUNK long, each task once, costliest first."""
    from ostlab.experiments.sweep import MAX_CHUNK, get_chunks

    tasks = [{"kind": "echo", "value": i} for i in range(500)]
    todo = list(range(0, 500, 3))
    chunks = get_chunks(tasks, todo, 2, cost=lambda t: t["value"] % 7)
    assert sorted(i for c in chunks for i in c) == todo
    assert all(0 < len(c) <= MAX_CHUNK and c == todo[todo.index(c[0]):todo.index(c[0]) + len(c)] for c in chunks)
    totals = [sum(tasks[i]["value"] % 7 for i in c) for c in chunks]
    assert totals == sorted(totals, reverse=True)
    assert get_chunks(tasks, todo, 2) == sorted(chunks)  # without a cost: task order


def test_R1923_cost_hint_changes_nothing_but_the_order_of_work(tmp_path):
    """R1923: a sweep with a cost estimate returns exactly what the plain sweep returns."""
    tasks = _echo_tasks(60)
    plain = run_sweep(tasks, ResultStore(tmp_path / "a"), jobs=2, progress=False)
    hinted = run_sweep(tasks, ResultStore(tmp_path / "b"), jobs=2, progress=False, cost=lambda t: -t["value"])
    assert plain.results == hinted.results == [{"value": i} for i in range(60)]


def test_R1923_process_pool_equals_serial_byte_for_byte(tmp_path):
    """R1923: the report folder is the same byte for byte with 1 or 2 worker processes."""
    run_paper_experiment(tmp_path / "serial", jobs=1, progress=False, design=TINY)
    run_paper_experiment(tmp_path / "pool", jobs=2, progress=False, design=TINY)
    a, b = _folder_bytes(tmp_path / "serial"), _folder_bytes(tmp_path / "pool")
    assert set(a) >= {"results.json", "REPORT.md", "table1.csv", "table1.md", "fig5.png", "fig6.png"}
    assert a == b


def test_R1922_experiment_rerun_after_deleting_results_recomputes_only_those(tmp_path):
    """R1922: the experiment resumes: only deleted task results are computed again."""
    out = tmp_path / "exp"
    first, _ = run_paper_experiment(out, progress=False, design=TINY)
    before = _folder_bytes(out)
    files = sorted((out / "tasks").rglob("*.json"))
    for p in files[:5]:
        p.unlink()
    again, _ = run_paper_experiment(out, progress=False, design=TINY)
    assert again.computed == 5 and again.reused == len(first.results) - 5
    assert _folder_bytes(out) == before


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                    reason="dask.distributed is not installed (pip install 'ostlab[dask]')")
def test_R1924_dask_local_cluster_equals_serial_byte_for_byte(tmp_path):
    """R1923-R1924: a real distributed.LocalCluster on loopback gives the same report folder."""
    from distributed import LocalCluster

    run_paper_experiment(tmp_path / "serial", jobs=1, progress=False, design=TINY)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        report, _ = run_paper_experiment(tmp_path / "dask", scheduler=cluster.scheduler_address,
                                         progress=False, design=TINY)
    assert report.complete and report.computed == len(report.results)
    assert _folder_bytes(tmp_path / "serial") == _folder_bytes(tmp_path / "dask")


@pytest.mark.parametrize("args,needle", [
    (["--scheduler", "localhost:8786"], "--scheduler: must look like tcp://HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler: cannot connect"),
    (["--jobs", "0"], "--jobs: must be at least 1"),
])
def test_R1924_bad_sweep_options_are_one_line_errors(cli, tmp_path, args, needle):
    """R1924: bad executor options give one line naming the option, exit 2."""
    r = cli("experiment", "paper", "--quick", "--no-progress", "--out", str(tmp_path / "o"), *args)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("ostlab:")]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr
