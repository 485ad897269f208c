"""Benchmark: the mutation score of the corpus against examples/js-coordination (CONFORMANCE.md R1893).

Runs every mutant of ``examples/js-coordination/mutants.json`` (R1890) on the vectors of its levels
and protocols, ``--jobs`` suites at a time, and prints per mutant whether the corpus killed it
(some vector failed) or only detected it (a run vector's trace was ``valid`` but not ``exact``),
then the scores killed / (total - equivalent) and detected / (total - equivalent), overall, per
level and per protocol, and the wall time.  With ``--python``, the campaign on ostlab's own Python
source instead (SPEC.md R2601-R2608, ``ostlab/bench/_mutation_python.py``).
"""

from __future__ import annotations

import json
import time


from ..progress import make_bar
from ..mutation import MUTANTS_FILE, compute_score, js_unavailable, load_mutants, run_mutants
from ..spec.errors import InputError
from ._util import BenchParser, print_table


def main(argv: list[str]) -> None:
    if "--python" in argv:  # SPEC.md R2601-R2608: the campaign on ostlab's own Python source
        from ._mutation_python import main as main_python
        return main_python([a for a in argv if a != "--python"])
    p = BenchParser(prog="ostlab bench mutation", description=__doc__.splitlines()[0],
                    epilog="With --python: the mutation campaign on ostlab's own Python source "
                           "(`ostlab bench mutation --python --help`, SPEC.md chapter 26).")
    p.add_argument("--jobs", type=int, default=2, help="suites run at a time (default 2)")
    p.add_argument("--mutants", default=str(MUTANTS_FILE), help="the mutants file")
    p.add_argument("--vectors", default=None, help="the corpus folder (default: the built-in corpus)")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    args = p.parse_args(argv)
    why = js_unavailable()
    if why:
        raise InputError(f"the JavaScript implementation cannot run: {why}", field="bench mutation")
    if args.jobs < 1:
        raise InputError("must be at least 1", field="--jobs")
    mutants = load_mutants(args.mutants)
    t0 = time.perf_counter()
    with make_bar(len(mutants), "mutants", "mutant") as bar:  # R2215: OSTLAB_PROGRESS or a terminal
        results = run_mutants(mutants, jobs=args.jobs, vectors_dir=args.vectors, progress=lambda r: bar.update())
    wall = time.perf_counter() - t0
    score = compute_score(mutants, results)
    if args.json:
        print(json.dumps({"score": score, "mutants": [r.to_json() for r in results], "wall_s": wall},
                         sort_keys=True, indent=1))
        return
    rows = []
    for m, r in zip(mutants, results):
        verdict = "equivalent" if m.equivalent else "killed" if r.killed else "detected" if r.detected else "SURVIVED"
        rows.append({"mutant": m.id, "category": m.category, "levels": ",".join(m.levels), "result": verdict,
                     "vectors": r.vectors, "failed": r.failed})
    print_table(rows, list(rows[0]))
    print()
    summary = [{"scope": "all", **_fmt(score["all"])}]
    summary += [{"scope": f"level {k}", **_fmt(v)} for k, v in score["levels"].items()]
    summary += [{"scope": f"protocol {k}", **_fmt(v)} for k, v in score["protocols"].items()]
    print_table(summary, list(summary[0]))
    print(f"\nmutation score: killed {score['all']['killed']} / {score['all']['mutants'] - score['all']['equivalent']}"
          f" (detected {score['all']['detected']}); {score['all']['equivalent']} equivalent; "
          f"{len(mutants)} mutants in {wall:.1f} s wall with --jobs {args.jobs}")


def _fmt(t: dict) -> dict:
    live = t["mutants"] - t["equivalent"]
    return {"mutants": t["mutants"], "equivalent": t["equivalent"], "killed": f"{t['killed']}/{live}",
            "detected": f"{t['detected']}/{live}",
            "kill_score": "-" if t["score"] is None else f"{t['score']:.3f}",
            "detect_score": "-" if t["detection_score"] is None else f"{t['detection_score']:.3f}"}
