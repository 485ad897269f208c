"""Benchmark: time per instance of Optimal-OST (R1530-R1535) and G (R1520-R1525), with their answers.

Optimal-OST on random M x N instances up to M = 7, N = 5 (target: each solved in seconds; the
figure shown is the worst instance against a 10 s target), and G with its default parameters on
problems of the paper's sizes (N = 10, M up to 60). For each row: time per instance (mean and
worst), the mean makespan ratio to CCP and, where known, to the optimum and the provable bound.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ..refimpl.baselines import compute_ga_schedule, compute_optimal_schedule, compute_problem_lower_bound
from ..refimpl.fastcoord import compute_schedule_fast
from ..spec.coordination import Problem, ProblemAgent, ProblemObject
from ._util import print_table

OPTIMAL_TARGET_S = 10.0


def random_problem(rng: np.random.Generator, m: int, n: int, nmax: int = 10, width: int = 500,
                   height: int = 200) -> Problem:
    """A random problem: objects as R206 draws them, agents anywhere with CA_j in [0, 300]."""
    objects = [ProblemObject(i, (int(rng.integers(width)), int(rng.integers(height))),
                             (int(rng.integers(width)), int(rng.integers(height))),
                             int(rng.integers(1, min(n, nmax) + 1))) for i in range(m)]
    agents = [ProblemAgent(j, (int(rng.integers(width)), int(rng.integers(height))), int(rng.integers(301)))
              for j in range(n)]
    return Problem.build(objects, agents)


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(prog="ostlab bench baselines")
    ap.add_argument("--instances", type=int, default=5, help="Instances per size.")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="Fewer and smaller sizes.")
    args = ap.parse_args(argv)
    rng = np.random.Generator(np.random.PCG64(args.seed))
    rows = []
    sizes = [(5, 3), (6, 4), (7, 5)] if not args.quick else [(5, 3), (7, 5)]
    for m, n in sizes:
        times, vs_ccp, vs_lb, ga_gap, nodes, proven = [], [], [], [], [], 0
        for _ in range(args.instances):
            p = random_problem(rng, m, n)
            r, dt = _timed(lambda: compute_optimal_schedule(p))
            times.append(dt)
            nodes.append(r.nodes)
            proven += r.proven
            ccp = compute_schedule_fast(p).makespan
            vs_ccp.append(ccp / r.makespan)
            vs_lb.append(r.makespan / max(1, compute_problem_lower_bound(p)))
            ga_gap.append(compute_ga_schedule(p, seed=0).makespan / r.makespan)
        rows.append({"method": "optimal", "M": m, "N": n, "instances": args.instances,
                     "proven": f"{proven}/{args.instances}", "mean_s": float(np.mean(times)),
                     "worst_s": max(times), "nodes_max": max(nodes), "ccp/opt": float(np.mean(vs_ccp)),
                     "ga/opt": float(np.mean(ga_gap)), "opt/bound": float(np.mean(vs_lb)),
                     "target_s": OPTIMAL_TARGET_S, "target/worst": OPTIMAL_TARGET_S / max(times)})
        print(f"optimal M={m} N={n} done", file=sys.stderr)
    for m in ([20, 40, 60] if not args.quick else [20]):
        n = 10
        times, vs_ccp, vs_lb = [], [], []
        for k in range(args.instances):
            p = random_problem(rng, m, n)
            g, dt = _timed(lambda: compute_ga_schedule(p, seed=k))
            times.append(dt)
            ccp = compute_schedule_fast(p).makespan
            vs_ccp.append(g.makespan / ccp)
            vs_lb.append(g.makespan / max(1, compute_problem_lower_bound(p)))
        rows.append({"method": "ga", "M": m, "N": n, "instances": args.instances, "proven": "-",
                     "mean_s": float(np.mean(times)), "worst_s": max(times), "nodes_max": None,
                     "ccp/opt": None, "ga/ccp": float(np.mean(vs_ccp)), "ga/bound": float(np.mean(vs_lb)),
                     "target_s": None, "target/worst": None})
        print(f"ga M={m} N={n} done", file=sys.stderr)
    cols = ["method", "M", "N", "instances", "proven", "mean_s", "worst_s", "nodes_max", "ccp/opt", "ga/opt",
            "opt/bound", "ga/ccp", "ga/bound", "target_s", "target/worst"]
    print_table(rows, cols)
    print("GA defaults: population 40, generations 100 (R1521); ratios are means over the instances.")
