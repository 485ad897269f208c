"""Benchmark: time per instance of Optimal-OST (R1530-R1535) and G (R1520-R1525), with their answers.

Optimal-OST on random M x N instances up to M = 7, N = 5 (target: each solved in seconds; the
figure shown is the worst instance against a 10 s target), and G with its default parameters on
problems of the paper's sizes (N = 10, M up to 60). For each row: time per instance (mean and
worst), the mean makespan ratio to CCP and, where known, to the optimum and the provable bound.

``--ga-speed`` (also part of the default run) times G per run on the two kinds of instance the
paper experiment gives it (CCP's problem of generated scenarios: N = 10, M = 20..60 on 500x200,
and the gap study's N = 2..5, M = 2..7 on 60x40) beside a fixed reference measured in the same
run: the old scheme's floor, i.e. the old pure-Python tabulated decoder (kept here as
:func:`make_old_makespan_decoder`; it agrees with ``compute_order_makespan``, which is slower still)
on the same distinct orders G evaluated plus the old per-child scalar RNG calls (two
``integers(0, P, size=2)``, two ``random()``, ``choice(M + 1, 2, replace=False)`` and
``choice(M, 2, replace=False)`` per child). The old G spent at least that much (it also ran its
operators in Python), so floor / G is a lower bound on the speed-up. Target: 4x.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ..refimpl.baselines import (compute_ga_schedule, compute_optimal_schedule, compute_order_makespan,
                                 compute_problem_lower_bound, get_ccp_problem)
from ..refimpl.baselines.ga import GA_DEFAULTS, evolve_orders
from ..refimpl.fast.coord import compute_schedule_fast
from ..spec.coordination import Problem, ProblemAgent, ProblemObject
from ..spec.scenario import generate_scenario
from ..spec.world import Area
from ._util import BenchParser, print_table

OPTIMAL_TARGET_S = 10.0
GA_SPEEDUP_TARGET = 4.0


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


def make_old_makespan_decoder(problem: Problem):
    """R1510, as G decoded before R1513 (pure Python, distances tabulated): the benchmark's fixed reference."""
    objs = problem.objects
    n = len(problem.agents)
    cells = sorted(set([a.location for a in problem.agents] + [o.destination for o in objs]))
    cell_index = {c: k for k, c in enumerate(cells)}
    table = {o.id: [max(abs(c[0] - o.location[0]), abs(c[1] - o.location[1])) for c in cells] for o in objs}
    info = {o.id: (table[o.id], o.agents_needed,
                   max(abs(o.location[0] - o.destination[0]), abs(o.location[1] - o.destination[1])),
                   cell_index[o.destination]) for o in objs}
    ca0 = [a.cost for a in problem.agents]
    pos0 = [cell_index[a.location] for a in problem.agents]
    agents = range(n)

    def decode(order) -> int:
        ca, pos = list(ca0), list(pos0)
        for oid in order:
            row, k, carry, dest = info[oid]
            c = [ca[j] + row[pos[j]] for j in agents]
            top = sorted(agents, key=c.__getitem__)[:k]
            finish = c[top[-1]] + carry
            for j in top:
                ca[j] = finish
                pos[j] = dest
        return max(ca)

    return decode


def _old_draws(rng: np.random.Generator, children: int, pop_size: int, m: int) -> None:
    """The old R1523's random calls for ``children`` children, one scalar call at a time (the reference)."""
    for _ in range(children):
        rng.integers(0, pop_size, size=2)
        rng.integers(0, pop_size, size=2)
        rng.random()
        rng.choice(m + 1, size=2, replace=False)
        rng.random()
        rng.choice(m, size=2, replace=False)


def _ga_speed_row(kind: str, instances: list[tuple[Problem, int]]) -> dict:
    """G's CPU time per run on ``instances`` beside the old scheme's floor measured on the same runs."""
    pop, gens = GA_DEFAULTS["population"], GA_DEFAULTS["generations"]
    ga_s = decode_s = draws_s = 0.0
    evals = 0
    for p, seed in instances:
        t0 = time.process_time()
        compute_ga_schedule(p, seed=seed)
        ga_s += time.process_time() - t0
        cache = evolve_orders(p, seed=seed)[2]
        ids = sorted(o.id for o in p.objects)
        orders = [[ids[k] for k in np.frombuffer(key, dtype=np.int64)] for key in cache]
        evals += len(orders)
        t0 = time.process_time()
        old = make_old_makespan_decoder(p)
        values = [old(order) for order in orders]
        decode_s += time.process_time() - t0
        if values[:3] != [compute_order_makespan(p, o) for o in orders[:3]]:
            raise AssertionError("the reference decoder disagrees with compute_order_makespan")
        t0 = time.process_time()
        if len(ids) >= 2:
            _old_draws(np.random.Generator(np.random.PCG64(seed)), (pop - GA_DEFAULTS["elite"]) * gens, pop, len(ids))
        draws_s += time.process_time() - t0
    k = len(instances)
    floor = (decode_s + draws_s) / k
    return {"kind": kind, "runs": k, "evals/run": evals / k, "G_ms": 1000 * ga_s / k,
            "ref_decode_ms": 1000 * decode_s / k, "ref_draws_ms": 1000 * draws_s / k, "floor_ms": 1000 * floor,
            "floor/G": floor / (ga_s / k), "target": GA_SPEEDUP_TARGET}


def ga_speed(instances: int, quick: bool) -> None:
    """Print G's time per run on paper-sized and gap-sized instances beside the old scheme's floor."""
    paper, gap = [], []
    for k in range(instances):
        for m in ((20, 60) if quick else (20, 40, 60)):
            s = generate_scenario(agents=10, objects=m, seed=60_000 + 100 * m + k, area=Area(500, 200))
            paper.append((get_ccp_problem(s), 60_000 + 100 * m + k))
    for i in range(4 * instances if quick else 24 * instances):  # N 2..5 x M 2..7, as the gap study cycles
        n, m, seed = 2 + i % 4, 2 + (i // 4) % 6, 900_000 + i
        gap.append((get_ccp_problem(generate_scenario(agents=n, objects=m, seed=seed, area=Area(60, 40))), seed))
    rows = [_ga_speed_row("paper N=10 M=20..60 500x200", paper), _ga_speed_row("gap N=2..5 M=2..7 60x40", gap)]
    print_table(rows, ["kind", "runs", "evals/run", "G_ms", "ref_decode_ms", "ref_draws_ms", "floor_ms", "floor/G",
                       "target"])
    print("CPU ms per run. floor = the old tabulated decoder on the run's distinct orders + the old per-child scalar "
          "draws: a lower bound on the old G's time (which also ran its operators in Python).")


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench baselines")
    ap.add_argument("--instances", type=int, default=5, help="Instances per size.")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="Fewer and smaller sizes.")
    ap.add_argument("--ga-speed", action="store_true", help="Only G's time per run against the old scheme's floor.")
    args = ap.parse_args(argv)
    if args.ga_speed:
        ga_speed(args.instances, args.quick)
        return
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
    print()
    ga_speed(args.instances, args.quick)
