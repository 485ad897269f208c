"""Benchmark: the CLI's start (R1950, R1951): ``ostlab --help`` and ``ostlab schedule`` beside ``import click``.

Each case runs as a fresh ``python`` process, the cases interleaved round by round so that the
machine's load falls on all of them alike; the table shows the median and best wall time and the
median CPU time (user + system of the child) per case, and each case's ratio to ``python -c
"import click"`` (target: at most 2.5x, issue 14).  The heavy modules each path loads (numpy,
matplotlib, jsonschema, networkx, mcap, and ostlab's engine and trace packages) are listed from one
``-X importtime`` run per case.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

from ._util import BenchParser, print_table

#: issue 14: ``ostlab --help`` and ``ostlab schedule`` (small problem) within this factor of ``import click``
TARGET_RATIO = 2.5

#: modules whose loading the CLI's start should avoid (R1950)
HEAVY_MODULES = ("numpy", "matplotlib", "jsonschema", "networkx", "mcap", "orjson", "tqdm",
                 "ostlab.refimpl.engine", "ostlab.refimpl.fast.engine", "ostlab.traces.reader", "ostlab.traces.writer")


def write_small_problem(path: str) -> None:
    """The coordination problem of the default scenario (N = 10, M = 20), all agents at the base."""
    from ..cli import dump_json
    from ..spec.coordination import Problem, ProblemAgent, ProblemObject, problem_to_json
    from ..spec.scenario import get_default_scenario

    s = get_default_scenario()
    p = Problem.build([ProblemObject(o.id, o.location, o.destination, o.agents_needed) for o in s.objects],
                      [ProblemAgent(j, s.base, 0) for j in range(s.agents)])
    with open(path, "w", encoding="utf-8") as f:
        f.write(dump_json(problem_to_json(p)))


def run_once(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU time (s) of one child process running ``argv`` (its output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"ostlab bench cli: {' '.join(argv)} failed: {proc.stderr.decode()[-300:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def get_heavy_imports(argv: list[str]) -> list[str]:
    """The modules of HEAVY_MODULES that ``argv`` (a python command) imports, from ``-X importtime``."""
    proc = subprocess.run([argv[0], "-X", "importtime", *argv[1:]], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, check=False, text=True)
    loaded = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    return [m for m in HEAVY_MODULES if m in loaded]


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench cli")
    ap.add_argument("--repeat", type=int, default=9, help="Rounds; each runs every case once (median reported).")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    py = sys.executable
    env_note = f"python {sys.version.split()[0]}, PYTHONHASHSEED={os.environ.get('PYTHONHASHSEED', 'unset')}"
    with tempfile.TemporaryDirectory(prefix="ostlab-bench-cli-") as tmp:
        problem = os.path.join(tmp, "problem.json")
        write_small_problem(problem)
        cases = {
            'python -c "import click"': [py, "-c", "import click"],
            "ostlab --help": [py, "-m", "ostlab", "--help"],
            "ostlab schedule (N=10, M=20)": [py, "-m", "ostlab", "schedule", problem],
            "ostlab run --no-trace (default)": [py, "-m", "ostlab", "run", "--no-trace"],
        }
        for a in cases.values():  # warm the file cache; not timed
            run_once(a)
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for label, a in cases.items():
                times[label].append(run_once(a))
        heavy = {label: get_heavy_imports(a) for label, a in cases.items()}
    print(f"{args.repeat} rounds, cases interleaved; {env_note}")
    base_label = next(iter(cases))
    base = statistics.median(w for w, _ in times[base_label])
    base_cpu = statistics.median(c for _, c in times[base_label])
    rows = []
    for label in cases:
        walls = sorted(w for w, _ in times[label])
        cpu = statistics.median(c for _, c in times[label])
        med = statistics.median(walls)
        targeted = label.startswith(("ostlab --help", "ostlab schedule"))
        rows.append({"case": label, "median_s": med, "best_s": walls[0], "worst_s": walls[-1], "cpu_median_s": cpu,
                     "ratio": med / base, "cpu_ratio": cpu / base_cpu if base_cpu else None,
                     "target": TARGET_RATIO if targeted else None,
                     "ok": (med / base <= TARGET_RATIO) if targeted else None,
                     "heavy imports": ",".join(heavy[label]) or "none"})
    print_table(rows, list(rows[0]))
