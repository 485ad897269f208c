"""Benchmark: the step engine and the fast engine side by side, per protocol (target: fast >= 50x step for CCP).

On the paper's N = 10, M = 200 scenario by default, one row per protocol and sink: without a
sink (what experiments use: only the summary is needed) and with a ListSink (the full event
stream, which both engines must build).  ``--protocol NAME`` runs one protocol only.  For every
protocol the two engines' summaries and event streams are checked equal first, and whether the
fast engine runs the protocol natively (R1906) is shown.
"""

from __future__ import annotations

import argparse
import json

from ..refimpl.engine import RunOptions, run_scenario
from ..refimpl.fastengine import is_fast_supported, run_scenario_fast
from ..spec.events import ListSink
from ..spec.machines import PROTOCOLS
from ..spec.scenario import generate_scenario
from ._util import measure, print_table

#: The issue's target ratio, for CCP on N = 10, M = 200; the other protocols are shown against it too.
TARGET_RATIO = 50.0


def _dump(sink: ListSink) -> list[str]:
    return [json.dumps(e, sort_keys=True, separators=(",", ":")) for e in sink.events]


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(prog="ostlab bench engines")
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--objects", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", default="all", choices=["all", *sorted(PROTOCOLS)],
                    help="One protocol, or all (the default: one row per protocol and sink).")
    ap.add_argument("--repeat", type=int, default=3, help="Repeats of the step engine (fast: 5x as many).")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    protocols = sorted(PROTOCOLS) if args.protocol == "all" else [args.protocol]
    s = generate_scenario(args.agents, args.objects, args.seed)
    print(f"scenario N={args.agents} M={args.objects} seed={args.seed}")
    rows = []
    for protocol in protocols:
        o = RunOptions(protocol=protocol)
        last: dict = {}  # (engine, sink label) -> the last measured run's (result, sink)

        def timed(engine, run, label, make_sink):
            def once():
                sink = make_sink()
                last[engine, label] = (run(s, o, sink), sink)
            return once

        for label, make_sink in (("none", lambda: None), ("list", ListSink)):
            step = measure(timed("step", run_scenario, label, make_sink), repeat=args.repeat)
            fast = measure(timed("fast", run_scenario_fast, label, make_sink), repeat=5 * args.repeat)
            ratio = step["best"] / fast["best"]
            rows.append({"protocol": protocol, "sink": label, "step_s": step["best"], "fast_s": fast["best"],
                         "step_median_s": step["median"], "fast_median_s": fast["median"],
                         "ratio": ratio, "target": TARGET_RATIO, "ratio/target": ratio / TARGET_RATIO})
        summary = last["fast", "none"][0].summary
        streams = [_dump(last[engine, "list"][1]) for engine in ("step", "fast")]
        print(f"{protocol}: {summary['steps']} steps, verdict {summary['verdict']}; "
              f"native fast logic: {is_fast_supported(protocol)}; "
              f"summaries equal: {summary == last['step', 'none'][0].summary}; "
              f"event streams identical: {streams[0] == streams[1]} ({len(streams[0])} events)")
    print_table(rows, list(rows[0]))
