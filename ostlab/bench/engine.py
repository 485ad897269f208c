"""Benchmark: the step engine on the paper's N = 10, M = 200 scenario (target: under 10 s)."""

from __future__ import annotations

import argparse

from ..refimpl.engine import RunOptions, run_scenario
from ..spec.scenario import generate_scenario
from ._util import BenchParser, measure, print_table

TARGET_SECONDS = 10.0


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench engine")
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--objects", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    s = generate_scenario(args.agents, args.objects, args.seed)
    m = measure(lambda: run_scenario(s, RunOptions()), repeat=args.repeat)
    steps = m["result"].summary["steps"]
    rows = [{"engine": "step", "N": args.agents, "M": args.objects, "steps": steps,
             "wall_s": m["best"], "median_s": m["median"], "steps_per_s": steps / m["best"],
             "target_s": TARGET_SECONDS, "target/actual": TARGET_SECONDS / m["best"]}]
    print_table(rows, list(rows[0]))
