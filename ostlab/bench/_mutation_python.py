"""Benchmark: the mutation score of ostlab's own tests on its Python source (SPEC.md R2601-R2608).

``ostlab bench mutation --python`` draws a seeded sample of mutants per package (R2605), records
once which test runs which function (R2603), runs each mutant against the tests that run its
function, and prints per mutant its outcome, then per package killed / timeout / survived /
uncovered / equivalent and the score killed / (sampled - equivalent) with its 95% Wilson interval
(R2607), and the control run's verdict on the killing tests (R2608).
"""

from __future__ import annotations

import json
import sys
import time

from ..pymutation import (
    EQUIVALENTS_FILE,
    PACKAGES,
    compute_mutants,
    compute_package_scores,
    load_equivalents,
    run_campaign,
    select_mutants,
)
from ._util import BenchParser, print_table


def main(argv: list[str]) -> None:
    p = BenchParser(prog="ostlab bench mutation --python", description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0, help="the sample's seed (default 0)")
    p.add_argument("--per-package", type=int, default=20, help="mutants drawn per package (default 20)")
    p.add_argument("--package", action="append", choices=list(PACKAGES), default=None,
                   help="only this package (repeatable; default all)")
    p.add_argument("--mutant", action="append", default=None, metavar="ID",
                   help="run only this mutant instead of the sample (repeatable)")
    p.add_argument("--jobs", type=int, default=1, help="mutants run at a time (default 1)")
    p.add_argument("--equivalents", default=str(EQUIVALENTS_FILE), help="the reviewed equivalent mutants")
    p.add_argument("--timeout-factor", type=int, default=10,
                   help="a mutant's time limit: this many times its covering tests' time, plus 60 s (default 10)")
    p.add_argument("--tests", action="append", default=None, help="pytest arguments of the probe run (default tests)")
    p.add_argument("--list", action="store_true", help="print the sample and exit without running")
    p.add_argument("--no-control", action="store_true", help="skip re-running the killing tests unmutated")
    p.add_argument("--no-cache", action="store_true", help="probe again even when a record of these files exists")
    p.add_argument("--stale-probe", action="store_true",
                   help="use the newest probe record even if the files changed since (tests added since cover nothing)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    args = p.parse_args(argv)
    equivalents = load_equivalents(args.equivalents)
    if args.list:
        sample = select_mutants(compute_mutants(), seed=args.seed, per_package=args.per_package, packages=args.package)
        print_table([{"mutant": m.id, "line": m.line, "change": m.change} for m in sample], ["mutant", "line", "change"])
        return
    from ..progress import make_bar

    t0 = time.perf_counter()
    with make_bar(None, "mutants", "mutant") as bar:
        campaign = run_campaign(seed=args.seed, per_package=args.per_package, packages=args.package, jobs=args.jobs,
                                equivalents=equivalents, mutant_ids=args.mutant, control=not args.no_control, reuse_probe=not args.no_cache,
                                stale_probe=args.stale_probe,
                                test_args=args.tests or ["tests"], timeout_factor=float(args.timeout_factor),
                                progress=lambda r: bar.update(), log=lambda s: print(s, file=sys.stderr))
    wall = time.perf_counter() - t0
    scores = compute_package_scores(campaign)
    if args.json:
        print(json.dumps({"seed": args.seed, "per_package": args.per_package, "scores": scores,
                          "mutants": [r.to_json() for r in campaign.results],
                          "stale_equivalents": campaign.stale_equivalents, "unsure_killers": campaign.unsure_killers,
                          "tests_failing_unmutated": campaign.tests_failing_unmutated}, sort_keys=True, indent=1))
        return
    by_id = {m.id: m for m in campaign.mutants}
    rows = [{"mutant": r.id, "line": by_id[r.id].line, "change": by_id[r.id].change, "result": r.outcome,
             "tests": r.tests, "killed by / note": r.killer or r.note or (r.equivalent and "argued equivalent") or ""}
            for r in campaign.results]
    if rows:
        print_table(rows, list(rows[0]))
        print()
    table = [{"package": s["package"], "mutants": s["mutants_in_all"], "sampled": s["sampled"], "killed": s["killed"],
              "timeout": s["timeout"], "survived": s["survived"], "uncovered": s["uncovered"], "error": s["error"],
              "equivalent": s["equivalent"], "score": s["score"],
              "95% Wilson": "-" if s["ci95"] is None else f"[{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}]"}
             for s in scores]
    print_table(table, list(table[0]))
    total = scores[-1]
    print(f"\nmutation score: {total['killed'] + total['timeout']} killed (timeouts included) of "
          f"{total['sampled'] - total['equivalent']} not equivalent; {total['equivalent']} argued equivalent; "
          f"seed {args.seed}, {args.per_package} per package; {wall:.0f} s wall with --jobs {args.jobs}")
    for label, items in (("argued equivalent but killed (the argument is wrong)", [i for s in scores[:-1] for i in s["wrongly_equivalent"]]),
                         ("equivalence entries that no longer match the code", campaign.stale_equivalents),
                         ("killing tests that fail unmutated when run alone (their kills are unsure)", campaign.unsure_killers),
                         ("tests failing unmutated in the probe run (never used to kill)", campaign.tests_failing_unmutated)):
        if items:
            print(f"{label}: {len(items)}")
            for i in items[:20]:
                print(f"  {i}")
