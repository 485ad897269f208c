"""Benchmark: trace sizes, recording overhead and diff speed (spec/TRACE.md; issue targets).

0. Sizes (R1266, R1271): the ``ostlab-trace/2`` file of a run beside the ``/1`` file of the same run
   (written side by side in this process by the ``/1`` writer kept for it, R1271) and the Foxglove
   export (R1270), for the default run and for N = 10, M = 200; target: /2 at least 5x smaller.
   Also a recorded default ``ostlab run`` against ``--no-trace`` (wall time; target at most 1.5x).
1. Recording: the paper's N = 10, M = 200 run with and without a trace, measured alternately
   (wall and CPU time, best and median of ``--repeat``); target: recording costs at most 25 %
   more. Also the trace's size.
3. Record checks on read (TRACE.md R1237): every event of the N = 10, M = 200 trace read with and
   without the checks, alternately; ``--checks`` prints only this.
2. Diff: two N = 50, M = 200 traces (recorded with ``--engine``, default ``fast`` when present)
   compared by ``diff_traces``: wall time, events per second, and peak Python memory (tracemalloc)
   next to the traces' sizes, to show that diff streams instead of loading them.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import tracemalloc

from ..recording import record_run
from ..refimpl.engine import RunOptions
from ..runner import ENGINES, RunRequest, execute_run
from ..spec.scenario import generate_scenario
from ..traces import diff_traces, open_trace
from ._util import BenchParser, print_table

TARGET_OVERHEAD = 1.25
#: issue 22: the /2 trace of a run at least this many times smaller than its /1 trace
TARGET_SHRINK = 5.0
#: issue 22: a recorded default `ostlab run` at most this many times the wall time of `--no-trace`
TARGET_DEFAULT_RUN = 1.5


def _timed(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def bench_recording(agents: int, objects: int, seed: int, repeat: int, engine: str, tmp: str) -> list[dict]:
    request = RunRequest(generate_scenario(agents, objects, seed), RunOptions(), engine)
    path = os.path.join(tmp, "rec.mcap")
    plain, traced = [], []
    for _ in range(repeat):  # alternate, so drifting load hits both alike
        plain.append(_timed(lambda: execute_run(request)))
        traced.append(_timed(lambda: record_run(request, path)))
    size = os.path.getsize(path)
    events = sum(n for t, n in open_trace(path).channel_counts().items() if not t.startswith("/"))
    rows = []
    for label, idx in (("wall", 0), ("cpu", 1)):
        p = sorted(x[idx] for x in plain)
        t = sorted(x[idx] for x in traced)
        ratio_best = t[0] / p[0]
        ratio_med = t[len(t) // 2] / p[len(p) // 2]
        rows.append({"what": f"record N={agents} M={objects} ({label})", "engine": engine,
                     "no_trace_s": p[0], "trace_s": t[0], "ratio_best": ratio_best, "ratio_median": ratio_med,
                     "target": TARGET_OVERHEAD, "target/ratio": TARGET_OVERHEAD / ratio_best,
                     "events": events, "file_MiB": size / 2**20})
    return rows


def _write_version(request: RunRequest, path: str, version: int, foxglove: bool = False) -> int:
    from ..recording import build_run_config
    from ..spec.scenario import scenario_to_json
    from ..traces import TraceWriter

    with TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                     keyframe_interval=request.options.keyframe_interval, version=version, foxglove=foxglove) as w:
        execute_run(request, w)
    return os.path.getsize(path)


def bench_sizes(seed: int, engine: str, tmp: str) -> list[dict]:
    """R1266, R1271: /1, /2 and the Foxglove export of the same runs, side by side."""
    from ..inputs import resolve_scenario

    rows = []
    for label, scenario in (("default run (N=10 M=20)", resolve_scenario(None)),
                            ("N=10 M=200", generate_scenario(10, 200, seed))):
        request = RunRequest(scenario, RunOptions(), engine)
        v1 = _write_version(request, os.path.join(tmp, "v1.mcap"), 1)
        v2 = _write_version(request, os.path.join(tmp, "v2.mcap"), 2)
        fox = _write_version(request, os.path.join(tmp, "fox.mcap"), 2, foxglove=True)
        same = diff_traces(os.path.join(tmp, "v1.mcap"), os.path.join(tmp, "v2.mcap")).equivalent
        rows.append({"what": f"trace size, {label}", "v1_KB": v1 / 1e3, "v2_KB": v2 / 1e3, "foxglove_KB": fox / 1e3,
                     "v1/v2": v1 / v2, "target": TARGET_SHRINK, "ratio/target": v1 / v2 / TARGET_SHRINK,
                     "v1_v2_equivalent": same})
    return rows


def bench_default_run(repeat: int, tmp: str) -> list[dict]:
    """The default ``ostlab run`` as a command (a new process each time, as a user runs it), recorded
    (``--trace``) against ``--no-trace``, alternated: wall time, best and median of ``repeat`` (at least 5)."""
    import subprocess
    import sys

    base = [sys.executable, "-m", "ostlab", "run", "--json"]
    env = dict(os.environ, OSTLAB_STATE_DIR=os.path.join(tmp, "state"))

    def once(extra):
        def go():
            subprocess.run(base + extra, check=True, capture_output=True, cwd=tmp, env=env, timeout=600)
        return go
    plain, traced = [], []
    for _ in range(max(repeat, 5)):
        plain.append(_timed(once(["--no-trace"]))[0])
        traced.append(_timed(once(["--trace", os.path.join(tmp, "default.mcap"), "--force"]))[0])
    plain.sort()
    traced.sort()
    ratio = traced[0] / plain[0]
    return [{"what": "`ostlab run` (default) recorded vs --no-trace, wall", "no_trace_s": plain[0],
             "trace_s": traced[0], "ratio_best": ratio, "ratio_median": traced[len(traced) // 2] / plain[len(plain) // 2],
             "target": TARGET_DEFAULT_RUN, "target/ratio": TARGET_DEFAULT_RUN / ratio}]


def bench_diff(agents: int, objects: int, seed: int, engine: str, tmp: str) -> list[dict]:
    request = RunRequest(generate_scenario(agents, objects, seed), RunOptions(), engine)
    a, b = os.path.join(tmp, "a.mcap"), os.path.join(tmp, "b.mcap")
    record_run(request, a)
    record_run(request, b)
    events = sum(n for t, n in open_trace(a).channel_counts().items() if not t.startswith("/"))
    size = os.path.getsize(a) + os.path.getsize(b)
    wall, cpu = _timed(lambda: diff_traces(a, b))
    tracemalloc.start()
    report = diff_traces(a, b)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    decoded = sum(len(raw) for _, _, raw in open_trace(a).raw_events())
    return [{"what": f"diff 2 x N={agents} M={objects}", "engine": engine, "events_each": events,
             "files_MiB": size / 2**20, "json_MiB_each": decoded / 2**20, "wall_s": wall, "cpu_s": cpu,
             "events_per_s": 2 * events / wall, "peak_MiB": peak / 2**20,
             "peak/json_each": peak / decoded, "equivalent": report.equivalent}]


def bench_record_checks(agents: int, objects: int, seed: int, repeat: int, engine: str, tmp: str) -> list[dict]:
    """TRACE.md R1234-R1237: reading every event of the paper's N = 10, M = 200 trace with and without the
    record checks, alternately (so drifting load hits both alike): seconds and the ratio."""
    from ..traces import reader as trace_reader

    path = os.path.join(tmp, "checks.mcap")
    record_run(RunRequest(generate_scenario(agents, objects, seed), RunOptions(), engine), path)
    check = trace_reader.check_record

    def read() -> int:
        with open_trace(path) as r:
            return sum(1 for _ in r.events())

    plain, checked = [], []
    try:
        for _ in range(repeat):
            trace_reader.check_record = lambda *a, **k: None
            plain.append(_timed(read)[0])
            trace_reader.check_record = check
            checked.append(_timed(read)[0])
    finally:
        trace_reader.check_record = check
    p, c = sorted(plain), sorted(checked)
    ratios = sorted(x / y for x, y in zip(checked, plain))
    return [{"what": f"read: record checks N={agents} M={objects}", "records": read(), "plain_s": p[0],
             "checked_s": c[0], "extra_s": c[0] - p[0], "ratio_best": c[0] / p[0],
             "ratio_min": ratios[0], "ratio_max": ratios[-1]}]


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench traces")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--record-engine", default="step", help="Engine for the recording benchmark.")
    ap.add_argument("--diff-engine", default="fast" if "fast" in ENGINES else "step",
                    help="Engine that records the two traces for the diff benchmark.")
    ap.add_argument("--skip-diff", action="store_true")
    ap.add_argument("--sizes-only", action="store_true", help="Only the sizes and the default run (part 0).")
    ap.add_argument("--checks", action="store_true", help="Only the record checks on read (TRACE.md R1237).")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ostlab-bench-traces-") as tmp:
        if args.checks:
            rows = bench_record_checks(10, 200, args.seed, max(args.repeat, 3), args.diff_engine, tmp)
            print_table(rows, list(rows[0]))
            return
        rows = bench_sizes(args.seed, "fast", tmp)
        print_table(rows, list(rows[0]))
        print()
        rows = bench_default_run(args.repeat, tmp)
        print_table(rows, list(rows[0]))
        if args.sizes_only:
            return
        print()
        rows = bench_record_checks(10, 200, args.seed, max(args.repeat, 3), args.diff_engine, tmp)
        print_table(rows, list(rows[0]))
        print()
        rows = bench_recording(10, 200, args.seed, args.repeat, args.record_engine, tmp)
        print_table(rows, list(rows[0]))
        if not args.skip_diff:
            print()
            rows = bench_diff(50, 200, args.seed, args.diff_engine, tmp)
            print_table(rows, list(rows[0]))
