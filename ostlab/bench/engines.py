"""Benchmark: the step engine and the fast engine side by side (target: fast >= 50x step).

On the paper's N = 10, M = 200 scenario by default.  Two rows per engine: without a sink (what
experiments use: only the summary is needed) and with a ListSink (the full event stream, which
both engines must build).  Both runs' summaries and streams are checked equal first.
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
    args = ap.parse_args(argv)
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
