"""Benchmark: property-test families (examples per second) and the model checker (states per second).

Families: drawing scenarios; the chapter 16 predicates on reference runs of generated scenarios,
per protocol; each predicate alone on the paper's default run (N = 10, M = 20); the stateful
CCPProtocolModel walk; and ``explore`` on the CI configurations of R1709. Targets (Choice):
a property-test family at >= 20 examples/s keeps a 25-example ``ci`` test near one second;
the checker at >= 2,000 states/s explores every CI configuration in seconds.
"""

from __future__ import annotations

import argparse
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ..properties import MODELS, PROPERTIES, CCPModel, build_instance, check_all, explore, scenarios
from ..refimpl.engine import RunOptions, run_scenario
from ..spec.events import ListSink
from ..spec.machines import PROTOCOLS
from ..spec.scenario import get_default_scenario, parse_scenario, scenario_to_json
from ._util import BenchParser, print_table

EXAMPLES_TARGET = 20.0
STATES_TARGET = 2000.0
CI_CONFIGS = [(1, 2, 1), (2, 2, 1), (2, 2, 2), (2, 3, 2), (3, 2, 1), (3, 3, 1), (3, 2, 2)]


def _examples_per_second(strategy, body, n: int) -> tuple[int, float]:
    count = [0]

    @settings(max_examples=n, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def run(x):
        count[0] += 1
        body(x)

    t0 = time.perf_counter()
    run()
    return count[0], time.perf_counter() - t0


def _options(protocol: str) -> RunOptions:
    return RunOptions(protocol=protocol, keyframe_interval=4,
                      extra=(("deadlock", "priority"),) if protocol == "hcp" else ())


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench properties")
    ap.add_argument("--examples", type=int, default=50, help="Examples per property-test family.")
    ap.add_argument("--quick", action="store_true", help="Fewer examples and checker configurations.")
    ap.add_argument("--checker-only", action="store_true",
                    help="Only the model checker's targets (SPEC R1723): engines side by side, reductions, reach.")
    ap.add_argument("--repeat", type=int, default=3, help="Runs of each timed checker case (median and range).")
    args = ap.parse_args(argv)
    if args.checker_only:
        print_checker_targets(quick=args.quick, repeat=args.repeat)
        return
    n = 10 if args.quick else args.examples
    rows = []
    gen = scenarios(max_agents=4, max_objects=4, max_width=10, max_height=6)
    count, secs = _examples_per_second(gen, lambda s: None, n)
    rows.append({"family": "draw scenarios", "examples": count, "seconds": secs, "per_s": count / secs,
                 "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})
    for protocol in sorted(PROTOCOLS):
        def body(s, protocol=protocol):
            sink = ListSink()
            run_scenario(s, _options(protocol), sink)
            bad = {k: v for k, v in check_all(sink.events, s).items() if v}
            if bad:
                raise AssertionError(f"{protocol}: {bad}")
        count, secs = _examples_per_second(gen, body, n)
        rows.append({"family": f"run + all predicates: {protocol}", "examples": count, "seconds": secs,
                     "per_s": count / secs, "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})

    def walk(seed: int) -> None:  # the stateful family: random interleavings to the end
        import numpy as np

        rng = np.random.Generator(np.random.PCG64(seed))
        s = build_instance(3, 3, seed=seed % 20, latency=2)
        model = CCPModel(s, max_delay=2)
        state = model.initial()
        while model.is_terminal(state) is False:
            acts = model.actions(state)
            state, bad = model.apply(state, acts[int(rng.integers(len(acts)))])
            if bad is not None:
                raise AssertionError(bad)

    count, secs = _examples_per_second(st.integers(0, 10_000), walk, n)
    rows.append({"family": "stateful walk: CCPProtocolModel", "examples": count, "seconds": secs,
                 "per_s": count / secs, "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})
    print("property-test families")
    print_table(rows, list(rows[0]))

    s = get_default_scenario()
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    prow = []
    for name, fn in PROPERTIES.items():
        t0 = time.perf_counter()
        found = fn(sink.events, s)
        secs = time.perf_counter() - t0
        prow.append({"predicate": name, "events": len(sink.events), "seconds": secs,
                     "events_per_s": len(sink.events) / secs, "violations": len(found)})
    print()
    print("predicates on the paper's default run (N=10, M=20, ccp)")
    print_table(prow, list(prow[0]))

    mrow = []
    configs = CI_CONFIGS[:4] if args.quick else CI_CONFIGS + [(3, 3, 2)]
    for protocol in sorted(MODELS):
        for agents, objects, delay in configs:
            inst = build_instance(agents, objects, seed=0, latency=delay)
            extra = {"batch_size": 1} if protocol == "ccp-batch" else {}
            r = explore(MODELS[protocol](inst, max_delay=delay, **extra))
            rate = r.generated / r.seconds if r.seconds else float("inf")
            mrow.append({"protocol": protocol, "N": agents, "M": objects, "D": delay, "verdict": r.verdict,
                         "generated": r.generated,
                         "distinct": r.distinct, "depth": r.depth, "seconds": r.seconds, "states_per_s": rate,
                         "target_per_s": STATES_TARGET, "ratio": rate / STATES_TARGET})
    r1333 = parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                            "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                                        {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]})
    for scheme in ("none", "priority", "timeout"):
        for delay in ((1,) if args.quick else (1, 2)):
            inst = parse_scenario({**scenario_to_json(r1333), "latency": delay})
            r = explore(MODELS["hcp"](inst, max_delay=delay, deadlock=scheme))
            rate = r.generated / r.seconds if r.seconds else float("inf")
            mrow.append({"protocol": f"hcp/{scheme} R1333", "N": 2, "M": 2, "D": delay, "verdict": r.verdict,
                         "generated": r.generated, "distinct": r.distinct, "depth": r.depth, "seconds": r.seconds,
                         "states_per_s": rate, "target_per_s": STATES_TARGET, "ratio": rate / STATES_TARGET})
    print()
    print("model checker (ostlab check; ccp-batch with --batch-size 1; hcp with --deadlock priority unless named)")
    print_table(mrow, list(mrow[0]))


#: R1723: the checker's targets (issue 25): the rate ratio, and the reach with --reduction por.
RATE_TARGET = 10.0
REACH_SECONDS = 600.0
REACH_BYTES = 4 * 2**30


def _check_json_process(args: list[str]) -> dict:
    """One ``ostlab check ... --json`` in a fresh process (so its peak memory is its own)."""
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "ostlab", "check", *args, "--json", "--timings", "--no-progress"],
                       capture_output=True, text=True)
    if r.returncode not in (0, 4, 10, 11, 12, 13, 14):
        raise RuntimeError(f"ostlab check {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()}")
    return json.loads(r.stdout)


def _spread(values: list[float]) -> str:
    values = sorted(values)
    return f"{values[len(values) // 2]:.3g} [{values[0]:.3g}, {values[-1]:.3g}]"


def print_checker_targets(quick: bool = False, repeat: int = 3, speed: list[str] | None = None,
                          reach: list[tuple] | None = None, grid: list[int] | None = None, run=None) -> None:
    """R1723: today's search and the compact one side by side, the reduction factor, and the reach.

    ``speed``, ``reach``, ``grid`` and ``run`` (how one check is run) replace the built-in cases.
    """
    _check_json = run or _check_json_process
    if speed is None:
        speed = ["-n", "3", "-m", "3", "--max-delay", "2"] if quick else ["-n", "4", "-m", "3", "--max-delay", "2"]
    runs = {"reference": [], "compact": [], "compact --visited fingerprint": []}
    flags = {"reference": ["--engine", "reference"], "compact": [], "compact --visited fingerprint":
             ["--visited", "fingerprint"]}
    for _ in range(1 if quick else repeat):
        for name in runs:  # interleaved, so load on the machine falls on every engine alike
            runs[name].append(_check_json(speed + flags[name]))
    base = [r["timings"]["states_per_second"] for r in runs["reference"]]
    rows = []
    for name, results in runs.items():
        rates = [r["timings"]["states_per_second"] for r in results]
        ratios = [a / b for a, b in zip(rates, base)]
        rows.append({"engine": name, "distinct": results[0]["states_distinct"],
                     "generated": results[0]["states_generated"], "verdict": results[0]["verdict"],
                     "seconds": _spread([r["timings"]["seconds"] for r in results]),
                     "distinct_per_s": _spread(rates), "ratio_to_reference": _spread(ratios),
                     "target": RATE_TARGET if name != "reference" else None,
                     "peak_MiB": _spread([r["timings"]["peak_memory_bytes"] / 2**20 for r in results])})
    print(f"model checker engines side by side (R1716; median [min, max] of {len(base)} interleaved runs): "
          f"ostlab check {' '.join(speed)} --engine reference|compact [--visited fingerprint]")
    print_table(rows, list(rows[0]))
    none = runs["compact"][0]["states_distinct"]
    por = _check_json(speed + ["--reduction", "por"])
    print()
    print(f"reduction factor on states (R1718): {none} / {por['states_distinct']} = "
          f"{none / por['states_distinct']:.1f} (verdicts {runs['compact'][0]['verdict']} / {por['verdict']}); "
          f"ostlab check {' '.join(speed)} --reduction por")
    if reach is None:
        reach = [("ccp", 5, 5, 2, ()), ("hcp", 3, 3, 2, ("--deadlock", "priority"))] if quick else \
            [("ccp", 5, 5, 2, ()), ("ccp", 6, 6, 2, ()), ("ccp", 8, 8, 2, ()), ("ccp", 4, 4, 3, ()),
             ("ccp", 5, 5, 3, ()), ("hcp", 4, 4, 2, ("--deadlock", "priority")),
             ("hcp", 4, 4, 2, ("--deadlock", "timeout")), ("hcp", 5, 5, 2, ("--deadlock", "priority"))]
    rows = []
    for protocol, n, m, d, extra in reach:
        cmd = ["--protocol", protocol, *extra, "-n", str(n), "-m", str(m), "--max-delay", str(d), "--reduction", "por",
               "--max-seconds", str(int(REACH_SECONDS))]
        r = _check_json(cmd)
        rows.append({"command": "ostlab check " + " ".join(cmd), "verdict": r["verdict"],
                     "distinct": r["states_distinct"], "seconds": r["timings"]["seconds"],
                     "peak_MiB": round(r["timings"]["peak_memory_bytes"] / 2**20),
                     "within_targets": r["verdict"] == "ok" and r["timings"]["seconds"] < REACH_SECONDS
                     and r["timings"]["peak_memory_bytes"] < REACH_BYTES})
    if not quick and run is None:  # the unreduced HCP search on the same instance, for comparison
        cmd = ["--protocol", "hcp", "--deadlock", "priority", "-n", "4", "-m", "4", "--max-delay", "2",
               "--max-seconds", str(int(REACH_SECONDS))]
        r = _check_json(cmd)
        rows.append({"command": "ostlab check " + " ".join(cmd), "verdict": r["verdict"],
                     "distinct": r["states_distinct"], "seconds": r["timings"]["seconds"],
                     "peak_MiB": round(r["timings"]["peak_memory_bytes"] / 2**20),
                     "within_targets": r["verdict"] == "ok" and r["timings"]["seconds"] < REACH_SECONDS})
    print()
    print(f"reach with --reduction por (R1723; targets: complete, < {REACH_SECONDS:.0f} s, < 4 GiB)")
    print_table(rows, list(rows[0]))
    if grid is None:
        grid = [2, 3, 4, 5] if quick else [2, 3, 4, 5, 6, 7, 8]
    sizes = {}
    for n in grid:
        for m in grid:
            if n == m or n == grid[-1] or m == grid[-1] or n == 5 or m == 5 or len(grid) < 3:
                sizes[n, m] = _check_json(["-n", str(n), "-m", str(m), "--max-delay", "2", "--reduction", "por",
                                           "--max-seconds", str(REACH_SECONDS)])["states_distinct"]
    rows = []
    for (n, m), size in sorted(sizes.items()):
        rows.append({"N": n, "M": m, "distinct (ccp, D=2, por)": size,
                     "x per added agent": round(size / sizes[n - 1, m], 2) if (n - 1, m) in sizes else None,
                     "x per added object": round(size / sizes[n, m - 1], 2) if (n, m - 1) in sizes else None})
    print()
    print("growth of the reduced state space (R1723): ostlab check -n N -m M --max-delay 2 --reduction por")
    print_table(rows, list(rows[0]))
