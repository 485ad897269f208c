"""Benchmark (R1986): the whole paper reproduction (C and H for every N and M, L, G for N = 10) vs 2 minutes.

Runs the paper design's tasks (without the optimality-gap study, which the target leaves out) in a
fresh temporary store on a local pool, and prints the wall time, the CPU time of all processes, and
the CPU time per method, beside the 120 s target.  On a loaded machine the wall time overstates the
cost; CPU / workers is what an idle machine with that many cores would take.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import tempfile
import time

from ..experiments.methods import estimate_method_cost, get_unavailable
from ..experiments.paper import PAPER, QUICK, build_tasks
from ..experiments.sweep import ResultStore, compute_task, run_sweep
from ._util import BenchParser, print_table

TARGET_SECONDS = 120.0


def _cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench experiment")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="The --quick design instead of the paper's.")
    ap.add_argument("--per-method", action="store_true", help="Also time each method serially (slow).")
    ap.add_argument("--sensitivity", action="store_true",
                    help="R1986: also time the sensitivity study at its reduced sets (with --quick: its quick design).")
    args = ap.parse_args(argv)
    design = dataclasses.replace(QUICK if args.quick else PAPER, gap_instances=0)
    tasks = build_tasks(design, get_unavailable())
    with tempfile.TemporaryDirectory() as tmp:
        c0, t0 = _cpu(), time.perf_counter()
        report = run_sweep(tasks, ResultStore(tmp), jobs=args.jobs, progress=True, desc="bench experiment",
                           cost=estimate_method_cost)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
    rows = [{"design": design.name, "tasks": len(tasks), "failed": len(report.failures), "jobs": args.jobs,
             "wall_s": wall, "cpu_s": cpu, "cpu/jobs_s": cpu / args.jobs, "target_s": TARGET_SECONDS,
             "target/wall": TARGET_SECONDS / wall, "target/(cpu/jobs)": TARGET_SECONDS / (cpu / args.jobs)}]
    if args.sensitivity:
        from ..experiments.sensitivity import SENSITIVITY, SENSITIVITY_QUICK, run_sensitivity

        sd = SENSITIVITY_QUICK if args.quick else SENSITIVITY
        with tempfile.TemporaryDirectory() as tmp:
            c0, t0 = _cpu(), time.perf_counter()
            rep, _ = run_sensitivity(tmp, design=sd, jobs=args.jobs, progress=True)
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
        rows.append({"design": sd.name, "tasks": len(rep.results), "failed": len(rep.failures), "jobs": args.jobs,
                     "wall_s": wall, "cpu_s": cpu, "cpu/jobs_s": cpu / args.jobs, "target_s": None,
                     "target/wall": None, "target/(cpu/jobs)": None})
    print_table(rows, list(rows[0]))
    if args.per_method:
        per: dict[str, list[float]] = {}
        for t in tasks:
            a = time.process_time()
            compute_task(t)
            per.setdefault(t["method"], []).append(time.process_time() - a)
        print_table([{"method": k, "tasks": len(v), "cpu_s": sum(v), "max_task_s": max(v)} for k, v in per.items()],
                    ["method", "tasks", "cpu_s", "max_task_s"])
