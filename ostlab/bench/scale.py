"""Benchmark: large fleets on the fast engine (R1954; target N = 1,000, M = 10,000 in under 60 s, under 2 GiB).

Each size of a ladder runs a full CCP run (no sink, what experiments pay) in a fresh child process
on the R206 generator's scenario with the map scaled to the fleet: ``500 * f`` by ``200 * f`` with
``f = sqrt(N / 10)`` (the paper's map for N = 10, the same area per agent).  Per size the table
shows the generator's and the run's CPU time, the run's wall time, the child's peak RSS and the
verdict, repeated ``--repeat`` times (median and spread).  The growth exponents ``a, b`` of
``cpu ~ N^a M^b`` are fitted by least squares on log CPU over the ladder, with a bootstrap 90%
interval over its sizes.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time

from ._util import BenchParser, print_table

#: issue 14: the full CCP run at N = 1,000, M = 10,000 within these
TARGET_SECONDS = 60.0
TARGET_RSS_MIB = 2048.0

#: (N, M): N and M varied apart (for the exponents) up to the target size
LADDER = ((100, 1000), (300, 1000), (100, 3000), (300, 3000), (1000, 3000), (300, 10000), (1000, 10000))
QUICK_LADDER = ((30, 300), (100, 300), (30, 1000), (100, 1000))


def get_scaled_area(n: int) -> tuple[int, int]:
    """The paper's 500 x 200 map for N = 10, scaled to keep the area per agent: (width, height)."""
    f = math.sqrt(n / 10)
    return max(1, round(500 * f)), max(1, round(200 * f))


def run_child(n: int, m: int, seed: int) -> dict:
    """One measured run (called in the child process): CPU and wall of generator and run, the summary."""
    from ..refimpl.engine import RunOptions
    from ..refimpl.fast.engine import run_scenario_fast
    from ..spec.scenario import generate_scenario
    from ..spec.world import Area

    w, h = get_scaled_area(n)
    c0 = time.process_time()
    s = generate_scenario(n, m, seed, area=Area(w, h))
    c1, t1 = time.process_time(), time.perf_counter()
    summary = run_scenario_fast(s, RunOptions(protocol="ccp")).summary
    c2, t2 = time.process_time(), time.perf_counter()
    return {"gen_cpu_s": c1 - c0, "run_cpu_s": c2 - c1, "run_wall_s": t2 - t1, "verdict": summary["verdict"],
            "steps": summary["steps"], "makespan": summary["makespan"], "messages": summary["messages"]["sent"]}


def measure_size(n: int, m: int, seed: int) -> dict:
    """Run one size in a fresh child; its figures and its own peak RSS (MiB, the child's ru_maxrss)."""
    proc = subprocess.Popen([sys.executable, "-m", "ostlab.bench.scale", "--child", str(n), str(m), str(seed)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"ostlab bench scale: N={n} M={m} failed: {err.decode()[-300:]}")
    data = json.loads(out)
    data["peak_rss_mib"] = data.pop("rss_kib") / 1024
    return data


def fit_exponents(rows: list[dict]) -> tuple[float, float]:
    """Least squares of log cpu = c + a log N + b log M; (a, b)."""
    import numpy as np

    x = np.array([[1.0, math.log(r["N"]), math.log(r["M"])] for r in rows])
    y = np.array([math.log(max(r["run_cpu_s"], 1e-6)) for r in rows])
    coef = np.linalg.lstsq(x, y, rcond=None)[0]
    return float(coef[1]), float(coef[2])


def bootstrap_exponents(rows: list[dict], seed: int = 0, rounds: int = 500) -> tuple[tuple, tuple]:
    """90% bootstrap intervals of (a, b), resampling the ladder's sizes (degenerate draws skipped)."""
    import numpy as np

    rng = np.random.Generator(np.random.PCG64(seed))
    a_s, b_s = [], []
    for _ in range(rounds):
        pick = [rows[int(i)] for i in rng.integers(0, len(rows), len(rows))]
        if len({r["N"] for r in pick}) < 2 or len({r["M"] for r in pick}) < 2:
            continue
        a, b = fit_exponents(pick)
        a_s.append(a)
        b_s.append(b)
    if not a_s:
        return (math.nan, math.nan), (math.nan, math.nan)
    q = lambda v: (float(np.quantile(v, 0.05)), float(np.quantile(v, 0.95)))  # noqa: E731
    return q(a_s), q(b_s)


def main(argv: list[str]) -> None:
    if argv[:1] == ["--child"]:
        import resource

        data = run_child(int(argv[1]), int(argv[2]), int(argv[3]))
        data["rss_kib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps(data))
        return
    ap = BenchParser(prog="ostlab bench scale")
    ap.add_argument("--repeat", type=int, default=1, help="Runs per size (median reported).")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="A small ladder (seconds; for a smoke test).")
    ap.add_argument("--size", action="append", default=[], metavar="NxM", help="Measure these sizes instead.")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    try:
        ladder = [tuple(int(v) for v in s.lower().split("x")) for s in args.size] or list(
            QUICK_LADDER if args.quick else LADDER)
    except ValueError:
        ap.error("--size takes NxM, e.g. 1000x10000")
    from ..progress import make_bar

    print(f"full CCP runs on the fast engine, no sink; map 500f x 200f, f = sqrt(N/10); seed {args.seed}; "
          f"{args.repeat} run(s) per size, each in a fresh process")
    rows = []
    with make_bar(len(ladder) * args.repeat, "bench scale", "run") as bar:  # R2215: OSTLAB_PROGRESS or a terminal
        for n, m in ladder:
            runs = []
            for _ in range(args.repeat):
                bar.set_postfix_str(f"N={n} M={m}")
                runs.append(measure_size(n, m, args.seed))
                bar.update()
            cpu = [r["run_cpu_s"] for r in runs]
            w, h = get_scaled_area(n)
            rows.append({"N": n, "M": m, "map": f"{w}x{h}", "verdict": runs[0]["verdict"], "steps": runs[0]["steps"],
                         "gen_cpu_s": statistics.median(r["gen_cpu_s"] for r in runs),
                         "run_cpu_s": statistics.median(cpu), "cpu_spread_s": max(cpu) - min(cpu),
                         "run_wall_s": statistics.median(r["run_wall_s"] for r in runs),
                         "peak_rss_mib": max(r["peak_rss_mib"] for r in runs)})
    for r in rows:
        if (r["N"], r["M"]) == (1000, 10000):
            r["cpu/target"] = r["run_cpu_s"] / TARGET_SECONDS
            r["rss/target"] = r["peak_rss_mib"] / TARGET_RSS_MIB
    print_table(rows, ["N", "M", "map", "verdict", "steps", "gen_cpu_s", "run_cpu_s", "cpu_spread_s", "run_wall_s",
                       "peak_rss_mib", "cpu/target", "rss/target"])
    if len({r["N"] for r in rows}) >= 2 and len({r["M"] for r in rows}) >= 2:
        a, b = fit_exponents(rows)
        (a_lo, a_hi), (b_lo, b_hi) = bootstrap_exponents(rows, seed=args.seed)
        print(f"growth: run cpu ~ N^{a:.2f} (90% bootstrap {a_lo:.2f}..{a_hi:.2f}) "
              f"x M^{b:.2f} (90% bootstrap {b_lo:.2f}..{b_hi:.2f}), over {len(rows)} sizes")
    else:
        print("growth: needs at least two values of N and of M")


if __name__ == "__main__":  # the child of measure_size
    main(sys.argv[1:])
