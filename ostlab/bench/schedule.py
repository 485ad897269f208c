"""Benchmark: ``ostlab schedule`` (the fast coordination algorithm, R1506) from M = 100 to 10,000.

Prints, per (M, N): the algorithm's time and peak memory, the whole command's time (read the
file, validate, schedule, print) for the target sizes, the spec's ``compute_schedule`` time and
the speedup where the spec is feasible, the fitted growth exponents in M and N, and the ratios
to the targets (M = 2,000, N = 200 under 2 s; M = 10,000, N = 1,000 under 10 s).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

from ..refimpl.fast.coord import compute_schedule_fast
from ..spec.coordination import Problem, ProblemAgent, ProblemObject, compute_schedule, problem_to_json
from ._util import BenchParser, measure, print_table

TARGETS = {(2000, 200): 2.0, (10000, 1000): 10.0}
#: The spec's reference is O(M^2 N) in pure Python; run it only below this M * M * N.
SPEC_LIMIT = 4_000_000


def generate_problem(m: int, n: int, seed: int = 0, nmax: int = 10, width: int = 500, height: int = 200) -> Problem:
    """A random coordination problem like CCP's (R206 object attributes; agents anywhere, CA_j = 1000)."""
    rng = np.random.Generator(np.random.PCG64(seed))
    seen, objects = set(), []
    while len(objects) < m:
        lx, ly, dx, dy = (int(v) for v in rng.integers(0, [width, height, width, height]))
        need = int(rng.integers(1, min(nmax, n) + 1))
        key = (lx, ly, dx, dy, need)
        if key in seen or (lx, ly) == (dx, dy):
            continue
        seen.add(key)
        objects.append(ProblemObject(len(objects), (lx, ly), (dx, dy), need))
    agents = [ProblemAgent(j, (int(rng.integers(width)), int(rng.integers(height))), 1000) for j in range(n)]
    return Problem.build(objects, agents)


def fit_exponents(rows: list[dict], column: str) -> tuple[float, float]:
    """Least-squares fit of log t = a + b log M + c log N over the rows' ``column``; returns (b, c)."""
    pts = [(math.log(r["M"]), math.log(r["N"]), math.log(r[column])) for r in rows if r[column] > 0.01]
    if len(pts) < 3:
        return float("nan"), float("nan")
    a = np.array([[1.0, x, y] for x, y, _ in pts])
    t = np.array([z for _, _, z in pts])
    coef = np.linalg.lstsq(a, t, rcond=None)[0]
    return float(coef[1]), float(coef[2])


def _cpu_and_wall(fn) -> tuple[float, float, object]:
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - t0, out


def time_command(problem: Problem) -> tuple[float, float]:
    """Wall and CPU time of ``python -m ostlab schedule FILE`` in a fresh process (start-up included)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "problem.json")
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(problem_to_json(problem), fh)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ostlab", "schedule", path, "--json"], check=True, capture_output=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return wall, cpu


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench schedule")
    ap.add_argument("--quick", action="store_true", help="M up to 2,000 and N up to 200 only.")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    ms = [100, 300, 1000, 2000] + ([] if args.quick else [3000, 10000])
    ns = [10, 100] + ([] if args.quick else [1000])
    sizes = sorted({(m, n) for m in ms for n in ns} | ({(2000, 200)} | ({(10000, 1000)} if not args.quick else set())))
    print(f"machine: {os.cpu_count()} cores, 1-minute load average {os.getloadavg()[0]:.1f} at start "
          "(wall times include waiting for the CPU; cpu_s does not)")
    rows = []
    for m, n in sizes:
        p = generate_problem(m, n, args.seed)
        best = None
        for _ in range(max(1, args.repeat)):
            cpu, wall, result = _cpu_and_wall(lambda: compute_schedule_fast(p))
            best = (cpu, wall) if best is None or wall < best[1] else best
        tracemalloc.start()
        compute_schedule_fast(p)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        row = {"M": m, "N": n, "fast_s": best[1], "cpu_s": best[0], "peak_MiB": peak, "spec_s": None,
               "speedup": None, "command_s": None, "command_cpu_s": None, "target_s": None,
               "target/actual": None}
        if m * m * n <= SPEC_LIMIT:
            spec = measure(lambda: compute_schedule(p), repeat=1)
            if spec["result"] != result:
                raise SystemExit("fast schedule differs from the spec's: a bug in ostlab")
            row["spec_s"] = spec["best"]
            row["speedup"] = spec["best"] / best[1]
        if (m, n) in TARGETS:
            row["command_s"], row["command_cpu_s"] = time_command(p)
            row["target_s"] = TARGETS[(m, n)]
            row["target/actual"] = TARGETS[(m, n)] / row["command_s"]
        rows.append(row)
        print(f"M={m} N={n}: {best[1]:.3f} s", file=sys.stderr)
    print_table(rows, list(rows[0]))
    for column in ("fast_s", "cpu_s"):
        b, c = fit_exponents(rows, column)
        print(f"fitted growth ({column}): time ~ M^{b:.2f} N^{c:.2f}")
    print("paper's statement: O(M N^2); the spec's reference compute_schedule is O(M^2 N) here")
    print("command_s: `python -m ostlab schedule FILE --json` in a fresh process (start-up, parsing, output included)")
