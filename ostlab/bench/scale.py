"""Benchmark: large fleets on the fast engine (R1954, R1996; issue 22's targets below).

The default run measures two ladders in N (R1996), for CCP and for HCP, each size a full run
without a sink (what experiments pay) in a fresh child process:

* ``one``: N agents on the paper's 500 x 200 map and one object that needs all of them
  (N = 10, 30, 100, ..., 10,000; target for CCP at N = 10,000: under 60 s and 2 GiB);
* ``tenfold``: M = 10 N objects of the R206 generator on the map scaled to the fleet,
  ``500 f x 200 f`` with ``f = sqrt(N / 10)`` (N = 10, 30, ..., 1,000 for CCP, up to 300 for HCP,
  whose N = 1,000 alone takes minutes; ``--max-n 10000`` goes on to N = 10,000, M = 100,000;
  target for CCP at N = 1,000: under 60 s and 2 GiB).

By default each size runs three times (about two minutes in all on a quiet machine); ``--quick``
runs N = 10, 30, 100 only (seconds).

Per size: the generator's and the run's CPU time, the run's wall time, the child's peak RSS, the
memory need R1995 computes before the run (and the peak's share of it: at most 1 if the need is
an estimate from above) and the verdict, repeated ``--repeat`` times (median, and the CPU's spread).  Per
ladder the growth exponents of run CPU and of the run's memory (peak RSS above the child's RSS
once ostlab is loaded) in N are fitted by least squares on the logs, with a bootstrap 90% interval
over the sizes.  ``--ladder nm`` is the earlier table (N and M varied apart, CCP only, exponents
``cpu ~ N^a M^b``).
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time

from ._util import BenchParser, print_table

#: issue 14, issue 22: the full CCP runs at the ladders' target sizes within these
TARGET_SECONDS = 60.0
TARGET_RSS_MIB = 2048.0

#: R1996: the ladders in N (half decades, so each exponent rests on several sizes), the largest N run by
#: default per (ladder, protocol) (HCP's tenfold ladder grows faster than N: its N = 1,000 alone takes
#: minutes, so it stops at 300 unless --max-n says more), the quick ladders' largest N, and the size of
#: each ladder that has a target for CCP
LADDERS = {"one": (10, 30, 100, 300, 1000, 3000, 10000), "tenfold": (10, 30, 100, 300, 1000, 3000, 10000)}
DEFAULT_MAX_N = {("one", "ccp"): 10000, ("one", "hcp"): 10000, ("tenfold", "ccp"): 1000, ("tenfold", "hcp"): 300}
QUICK_MAX_N = 100
TARGETS = {("one", 10000), ("tenfold", 1000)}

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


def get_ladder_scenario(ladder: str, n: int, seed: int):
    """R1996: the scenario of a ladder at N agents (``one``: one object needing all N on 500 x 200;
    ``tenfold``: M = 10 N generated objects on the map scaled to the fleet)."""
    from ..spec.scenario import Scenario, ScenarioObject, generate_scenario
    from ..spec.world import Area

    if ladder == "one":
        return Scenario(agents=n, objects=(ScenarioObject(0, (250, 100), (10, 10), n),), area=Area(500, 200))
    w, h = get_scaled_area(n)
    return generate_scenario(n, 10 * n, seed, area=Area(w, h))


def get_ladder_plan(ladders: tuple[str, ...], protocols: tuple[str, ...], quick: bool = False,
                    max_n: int | None = None) -> list[tuple[str, str, int]]:
    """R1996: the runs of the ladders, (ladder, protocol, N) in order: each ladder's sizes up to ``max_n``,
    else its default largest N for the protocol; ``quick``: at most N = 100."""
    plan = []
    for ladder in ladders:
        for protocol in protocols:
            top = max_n if max_n is not None else DEFAULT_MAX_N[ladder, protocol]
            if quick:
                top = min(top, QUICK_MAX_N)
            plan.extend((ladder, protocol, n) for n in LADDERS[ladder] if n <= top)
    return plan


def run_ladder_child(ladder: str, protocol: str, n: int, seed: int) -> dict:
    """One measured ladder run (in the child): CPU and wall of scenario and run, the summary, R1995's need."""
    from ..refimpl.engine import RunOptions
    from ..refimpl.memory import compute_memory_need
    from ..runner import RunRequest, execute_run

    c0 = time.process_time()
    s = get_ladder_scenario(ladder, n, seed)
    options = RunOptions(protocol=protocol)
    need = compute_memory_need(s, options, "fast")
    c1, t1 = time.process_time(), time.perf_counter()
    summary = execute_run(RunRequest(s, options, "fast"), max_memory="none").summary  # as ostlab run --no-trace
    c2, t2 = time.process_time(), time.perf_counter()
    return {"gen_cpu_s": c1 - c0, "run_cpu_s": c2 - c1, "run_wall_s": t2 - t1, "verdict": summary["verdict"],
            "steps": summary["steps"], "M": len(s.objects), "map": f"{s.area.width}x{s.area.height}",
            "need_mib": need.total / 2**20}


#: R1995: the probe runs of ``--memory``: (what, engine, protocol, ladder or map, N, faults, recorded)
MEMORY_PROBES = (
    ("fast, the fleet's tables", "fast", "ccp", "one", 3000, False, False),
    ("fast, the fleet's tables", "fast", "hcp", "one", 3000, False, False),
    ("fast, the fleet's tables", "fast", "ccp-coordinator", "one", 3000, False, False),
    ("fast, the fleet's tables", "fast", "ccp", "tenfold", 300, False, False),
    ("fast, long sweeps (r = 0)", "fast", "ccp", "wide", 100, False, False),
    ("fast, ccp-batch's own tables", "fast", "ccp-batch", "one", 1000, False, False),
    ("step engine", "step", "ccp", "one", 600, False, False),
    ("step engine", "step", "hcp", "one", 600, False, False),
    ("step engine", "step", "ccp", "tenfold", 50, False, False),
    ("fast under faults", "fast", "ccp", "one", 600, True, False),
    ("fast under faults", "fast", "hcp", "one", 600, True, False),
    ("fast, recorded", "fast", "ccp", "one", 600, False, True),
    ("fast, recorded", "fast", "ccp", "tenfold", 30, False, True),
)


def run_memory_child(engine: str, protocol: str, ladder: str, n: int, faulty: bool, recorded: bool) -> dict:
    """One probe of ``--memory`` (in the child): the run and R1995's need for it."""
    import os
    import tempfile

    from ..refimpl.engine import RunOptions
    from ..refimpl.memory import compute_memory_need
    from ..runner import RunRequest, execute_run
    from ..spec.faults import parse_fault_schedule
    from ..spec.scenario import Scenario, ScenarioObject
    from ..spec.world import Area

    if ladder == "wide":  # long sweeps: r = 0 on the largest map R205 allows
        s = Scenario(agents=n, objects=(ScenarioObject(0, (50_000, 50_000), (1, 1), n),), area=Area(100_000, 100_000),
                     sensor_range=0)
    else:
        s = get_ladder_scenario(ladder, n, 0)
    delayed = "help" if protocol == "hcp" else "select"  # a faulty channel: the first such copy one step late
    faults = parse_fault_schedule({"format": "ostlab-faults/1", "delay": [{"kind": delayed, "by": 1, "nth": 0}]}) \
        if faulty else None
    request = RunRequest(s, RunOptions(protocol=protocol, faults=faults), engine)
    need = compute_memory_need(s, request.options, engine, recorded)
    if recorded:
        from ..recording import record_run

        fd, path = tempfile.mkstemp(suffix=".mcap", prefix="ostlab-bench-scale-")
        os.close(fd)
        try:
            summary = record_run(request, path, force=True, max_memory="none").summary
        finally:
            os.unlink(path)
    else:
        summary = execute_run(request, max_memory="none").summary
    return {"verdict": summary["verdict"], "M": len(s.objects), "need_mib": need.total / 2**20,
            "largest": need.terms[0][0]}


def main_memory(args) -> None:
    """R1995: the memory need against the measured peak of runs in every regime (the constants' check)."""
    from ..progress import make_bar

    print("R1995's memory need against each run's measured peak RSS (a fresh process per run; peak/need at most 1 "
          "means the need is an estimate from above)")
    rows = []
    with make_bar(len(MEMORY_PROBES), "bench scale --memory", "run") as bar:  # R2215
        for what, engine, protocol, ladder, n, faulty, recorded in MEMORY_PROBES:
            n = max(10, n // 10) if args.quick else n  # --quick: the same regimes at a tenth of the fleet
            bar.set_postfix_str(f"{engine} {protocol} {ladder} N={n}")
            args_ = ["--child-memory", engine, protocol, ladder, str(n), str(int(faulty)), str(int(recorded))]
            proc = subprocess.run([sys.executable, "-m", "ostlab.bench.scale", *args_], capture_output=True)
            if proc.returncode != 0:
                raise SystemExit(f"ostlab bench scale --memory: {what} failed: {proc.stderr.decode()[-300:]}")
            data = json.loads(proc.stdout)
            peak = data["rss_kib"] / 1024
            rows.append({"regime": what, "engine": engine, "protocol": protocol, "scenario": ladder, "N": n,
                         "M": data["M"], "verdict": data["verdict"], "peak_rss_mib": peak,
                         "need_mib": data["need_mib"], "largest_term": data["largest"],
                         "peak/need": peak / data["need_mib"]})
            bar.update()
    print_table(rows, ["regime", "engine", "protocol", "scenario", "N", "M", "verdict", "peak_rss_mib", "need_mib",
                       "largest_term", "peak/need"])
    worst = max(r["peak/need"] for r in rows)
    print(f"the largest peak/need is {worst:.2f}" + (" (every need is from above)" if worst <= 1
                                                     else " (R1995's constants need raising)"))


def measure_size(n: int, m: int, seed: int, ladder: str | None = None, protocol: str = "ccp") -> dict:
    """Run one size in a fresh child; its figures and its own peak RSS (MiB, the child's ru_maxrss), and
    for a ladder the RSS once ostlab and numpy are loaded (``base_rss_mib``)."""
    args = ["--child", str(n), str(m), str(seed)] if ladder is None else ["--child-ladder", ladder, protocol, str(n),
                                                                            str(seed)]
    proc = subprocess.Popen([sys.executable, "-m", "ostlab.bench.scale", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"ostlab bench scale: N={n} M={m} {ladder or ''} {protocol} failed: {err.decode()[-300:]}")
    data = json.loads(out)
    data["peak_rss_mib"] = data.pop("rss_kib") / 1024
    if "base_kib" in data:
        data["base_rss_mib"] = data.pop("base_kib") / 1024
    return data


def fit_power(xs: list[float], ys: list[float]) -> float:
    """Least squares of log y = c + a log x; a."""
    import numpy as np

    x = np.array([[1.0, math.log(v)] for v in xs])
    y = np.array([math.log(max(v, 1e-6)) for v in ys])
    return float(np.linalg.lstsq(x, y, rcond=None)[0][1])


def bootstrap_power(xs: list[float], ys: list[float], seed: int = 0, rounds: int = 500) -> tuple[float, float]:
    """90% bootstrap interval of :func:`fit_power`'s exponent, resampling the sizes (draws with one x skipped)."""
    import numpy as np

    rng = np.random.Generator(np.random.PCG64(seed))
    out = []
    for _ in range(rounds):
        pick = [int(i) for i in rng.integers(0, len(xs), len(xs))]
        if len({xs[i] for i in pick}) < 2:
            continue
        out.append(fit_power([xs[i] for i in pick], [ys[i] for i in pick]))
    if not out:
        return math.nan, math.nan
    return float(np.quantile(out, 0.05)), float(np.quantile(out, 0.95))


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
    if argv[:1] in (["--child"], ["--child-ladder"], ["--child-memory"]):
        import resource

        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        if argv[0] == "--child-memory":
            data = run_memory_child(argv[1], argv[2], argv[3], int(argv[4]), argv[5] == "1", argv[6] == "1")
        elif argv[0] == "--child":
            data = run_child(int(argv[1]), int(argv[2]), int(argv[3]))
        else:
            import numpy  # noqa: F401  (loaded before the baseline, as every run loads it)

            from ..refimpl.fast import engine  # noqa: F401
            base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            data = run_ladder_child(argv[1], argv[2], int(argv[3]), int(argv[4]))
            data["base_kib"] = base
        data["rss_kib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps(data))
        return
    ap = BenchParser(prog="ostlab bench scale")
    ap.add_argument("--repeat", type=int, default=3, help="Runs per size (median and spread reported).")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true",
                    help="Small ladders (N = 10, 30, 100; seconds; a smoke test); with --memory a tenth of each fleet.")
    ap.add_argument("--ladder", choices=("one", "tenfold", "both", "nm"), default="both",
                    help="one: one object needing all N; tenfold: M = 10 N; both (default); nm: N and M apart (CCP).")
    ap.add_argument("--protocol", choices=("ccp", "hcp", "both"), default="both", help="Protocol(s) of the ladders.")
    ap.add_argument("--max-n", type=int, default=None,
                    help="Largest N of the ladders (default: 10000 for one; for tenfold 1000 with CCP, 300 with HCP).")
    ap.add_argument("--size", action="append", default=[], metavar="NxM", help="--ladder nm: these sizes instead.")
    ap.add_argument("--memory", action="store_true",
                    help="R1995's memory need against measured peaks, for every engine and regime (a few minutes).")
    args = ap.parse_args(argv)
    if args.memory:
        return main_memory(args)
    if args.ladder == "nm" or args.size:
        return main_nm(ap, args)
    ladders = ("one", "tenfold") if args.ladder == "both" else (args.ladder,)
    protocols = ("ccp", "hcp") if args.protocol == "both" else (args.protocol,)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    plan = get_ladder_plan(ladders, protocols, args.quick, args.max_n)
    if not plan:
        ap.error("--max-n leaves no size of the ladders (the smallest N is 10)")
    from ..progress import make_bar

    print(f"full runs on the fast engine, no sink, seed {args.seed}; {args.repeat} run(s) per size, each in a fresh "
          f"process; one: one object needing all N on 500x200; tenfold: M = 10 N on 500f x 200f, f = sqrt(N/10)")
    rows = []
    with make_bar(len(plan) * args.repeat, "bench scale", "run") as bar:  # R2215: OSTLAB_PROGRESS or a terminal
        for ladder, protocol, n in plan:
            runs = []
            for _ in range(args.repeat):
                bar.set_postfix_str(f"{ladder} {protocol} N={n}")
                runs.append(measure_size(n, 0, args.seed, ladder, protocol))
                bar.update()
            cpu = [r["run_cpu_s"] for r in runs]
            peak = max(r["peak_rss_mib"] for r in runs)
            row = {"ladder": ladder, "protocol": protocol, "N": n, "M": runs[0]["M"], "map": runs[0]["map"],
                   "verdict": runs[0]["verdict"], "steps": runs[0]["steps"],
                   "gen_cpu_s": statistics.median(r["gen_cpu_s"] for r in runs),
                   "run_cpu_s": statistics.median(cpu), "cpu_spread_s": max(cpu) - min(cpu),
                   "run_wall_s": statistics.median(r["run_wall_s"] for r in runs), "peak_rss_mib": peak,
                   "run_mib": max(r["peak_rss_mib"] - r["base_rss_mib"] for r in runs),
                   "need_mib": runs[0]["need_mib"], "peak/need": peak / runs[0]["need_mib"]}
            if protocol == "ccp" and (ladder, n) in TARGETS:
                row["wall/target"] = row["run_wall_s"] / TARGET_SECONDS
                row["rss/target"] = peak / TARGET_RSS_MIB
            rows.append(row)
    print_table(rows, ["ladder", "protocol", "N", "M", "map", "verdict", "steps", "gen_cpu_s", "run_cpu_s",
                       "cpu_spread_s", "run_wall_s", "peak_rss_mib", "run_mib", "need_mib", "peak/need",
                       "wall/target", "rss/target"])
    for ladder in ladders:
        for protocol in protocols:
            part = [r for r in rows if r["ladder"] == ladder and r["protocol"] == protocol]
            if len(part) < 2:
                print(f"growth {ladder} {protocol}: needs at least two sizes")
                continue
            ns = [r["N"] for r in part]
            parts = []
            for name, key in (("run cpu", "run_cpu_s"), ("run memory", "run_mib")):
                ys = [max(r[key], 1e-3) for r in part]
                a = fit_power(ns, ys)
                if len(ns) < 3:  # two points fit exactly: resampling them gives no interval
                    parts.append(f"{name} ~ N^{a:.2f} (two sizes: no interval)")
                    continue
                lo, hi = bootstrap_power(ns, ys, seed=args.seed)
                parts.append(f"{name} ~ N^{a:.2f} (90% bootstrap {lo:.2f}..{hi:.2f})")
            print(f"growth {ladder} {protocol}: " + ", ".join(parts) + f", over N = {min(ns)}..{max(ns)}")
    worst = max(r["peak/need"] for r in rows)
    print(f"memory need (R1995) against the measured peak: the peak is at most {worst:.2f} of the need"
          + ("" if worst <= 1 else " (an estimate below the peak: R1995's constants need raising)"))


def main_nm(ap, args) -> None:
    """The (N, M) table of R1954: CCP runs with N and M varied apart, and the exponents of cpu ~ N^a M^b."""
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
