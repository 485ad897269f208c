"""Benchmark: the step engine and the fast engine side by side (target: fast >= 50x step).

On the paper's N = 10, M = 200 scenario by default.  Two rows per engine: without a sink (what
experiments use: only the summary is needed) and with a ListSink (the full event stream, which
both engines must build).  Both runs' summaries and streams are checked equal first.

``--faults`` benchmarks faulty runs instead (R1913-R1918): one row per fault case (a random-rate
schedule, the same with ``--reliable``, crashes with ``--recover``, crashes alone, misses), without
a sink, each checked stream-identical first.
"""

from __future__ import annotations

import argparse
import json

from ..refimpl.engine import RunOptions, run_scenario
from ..refimpl.fastengine import is_fast_supported, run_scenario_fast
from ..spec.events import ListSink
from ..spec.scenario import generate_scenario
from ._util import measure, print_table

TARGET_RATIO = 50.0


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(prog="ostlab bench engines")
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--objects", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", default="ccp")
    ap.add_argument("--repeat", type=int, default=3, help="Repeats of the step engine (fast: 5x as many).")
    ap.add_argument("--faults", action="store_true", help="Benchmark faulty runs (one row per fault case).")
    args = ap.parse_args(argv)
    if args.faults:
        return main_faults(args)
    s = generate_scenario(args.agents, args.objects, args.seed)
    o = RunOptions(protocol=args.protocol)
    if not is_fast_supported(args.protocol):
        print(f"note: the fast engine has no fast logic for {args.protocol!r} and runs the step engine")
    sinks = [run(s, o, ListSink()) for run in (run_scenario, run_scenario_fast)]
    same = sinks[0].summary == sinks[1].summary
    print(f"scenario N={args.agents} M={args.objects} seed={args.seed}, {sinks[0].summary['steps']} steps; "
          f"summaries equal: {same}")
    rows = []
    for label, make_sink in (("none", lambda: None), ("list", ListSink)):
        step = measure(lambda: run_scenario(s, o, make_sink()), repeat=args.repeat)
        fast = measure(lambda: run_scenario_fast(s, o, make_sink()), repeat=5 * args.repeat)
        ratio = step["best"] / fast["best"]
        rows.append({"sink": label, "step_s": step["best"], "fast_s": fast["best"],
                     "step_median_s": step["median"], "fast_median_s": fast["median"],
                     "ratio": ratio, "target": TARGET_RATIO, "ratio/target": ratio / TARGET_RATIO})
    print_table(rows, list(rows[0]))
    a, b = ListSink(), ListSink()
    run_scenario(s, o, a)
    run_scenario_fast(s, o, b)
    dump = lambda sink: [json.dumps(e, sort_keys=True) for e in sink.events]  # noqa: E731
    print(f"event streams identical: {dump(a) == dump(b)} ({len(a.events)} events)")


def get_fault_cases(protocol: str) -> list[tuple[str, dict, tuple]]:
    """The faulty runs benchmarked: (label, fault schedule document, protocol options)."""
    rates = {"random": {"seed": 1, "loss": 0.05, "duplicate": 0.05, "delay_max": 2, "reorder": 0.2}}
    crashes = {"crash": [{"agent": 3, "step": 900}, {"agent": 7, "step": 1400}]}
    cases = [("random rates", rates, ()), ("crashes", crashes, ()),
             ("misses", {"miss": [{"agent": 0, "object": 0}]}, ())]
    if protocol == "ccp":  # R2057: the fault-tolerance options are CCP's
        cases += [("random rates --reliable", rates, (("reliable", True),)),
                  ("crashes --recover", crashes, (("recover", True),))]
    return cases


def main_faults(args: argparse.Namespace) -> None:
    """R1913-R1918: step vs fast engine on faulty runs, figures and ratios side by side."""
    from ..spec.faults import parse_fault_schedule

    s = generate_scenario(args.agents, args.objects, args.seed)
    owner = next(j for j, r in enumerate(s.subareas) if r.contains(s.objects[0].location)) if s.objects else 0
    print(f"scenario N={args.agents} M={args.objects} seed={args.seed}, protocol {args.protocol}; no sink")
    rows = []
    for label, doc, extra in get_fault_cases(args.protocol):
        if "miss" in doc:
            if not s.objects:
                continue
            doc = {"miss": [{"agent": owner, "object": 0}]}
        o = RunOptions(protocol=args.protocol, extra=extra,
                       faults=parse_fault_schedule({"format": "ostlab-faults/1", **doc}))
        a, b = ListSink(), ListSink()
        summary = run_scenario(s, o, a).summary
        run_scenario_fast(s, o, b)
        dump = lambda sink: [json.dumps(e, sort_keys=True) for e in sink.events]  # noqa: E731
        step = measure(lambda: run_scenario(s, o), repeat=max(1, args.repeat // 3))
        fast = measure(lambda: run_scenario_fast(s, o), repeat=args.repeat)
        ratio = step["best"] / fast["best"]
        rows.append({"faults": label, "verdict": summary["verdict"], "steps": summary["steps"],
                     "events": len(a.events), "identical": dump(a) == dump(b), "step_s": step["best"],
                     "fast_s": fast["best"], "ratio": ratio, "target": TARGET_RATIO,
                     "ratio/target": ratio / TARGET_RATIO})
    print_table(rows, list(rows[0]))
