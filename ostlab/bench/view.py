"""Benchmark: ``ostlab view``, ``replay --gantt`` and ``replay --gif`` on the issue's run (N = 10, M = 200).

Each command runs in a fresh process (start-up, reading, reconstruction, drawing and writing all
included) and is timed by wall clock and by the CPU time of the process (steadier on a shared
machine). With ``--against DIR`` (a source checkout of another ostlab, e.g. the previous commit:
``git worktree add /tmp/ostlab-prev HEAD~1``) the same commands of that checkout run on the same
trace, alternately with this one's, so both see the same load; the table gives each side's best
and median and the ratio other / this (above 1: this one is faster). The trace is recorded by the
other checkout when one is given (so both can read it), else by this one.
"""

from __future__ import annotations

import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from ..spec.errors import InputError
from ._util import PROGRESS, BenchParser, print_table

COMMANDS = {
    "view": lambda trace, out: ["view", trace, "--out", os.path.join(out, "page.html"), "--force"],
    "gantt": lambda trace, out: ["replay", trace, "--gantt", os.path.join(out, "chart.png"), "--force"],
    "gif": lambda trace, out: ["replay", trace, "--gif", os.path.join(out, "run.gif"), "--force"],
}
#: issue 24 item 5: ``ostlab view`` of N = 10, M = 200 at least this many times faster than before
TARGET_VIEW = 3.0


def get_package_farm(checkout: str, into: str) -> str:
    """A folder holding ``ostlab/`` as the checkout's pyproject maps it (its ``package-dir``), made of
    symbolic links, so that ``sys.path = [folder]`` imports that checkout without installing it."""
    import tomllib

    try:
        with open(os.path.join(checkout, "pyproject.toml"), "rb") as fh:
            mapping = tomllib.load(fh).get("tool", {}).get("setuptools", {}).get("package-dir", {})
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise InputError(f"not an ostlab checkout (no readable pyproject.toml: {err})", field="--against") from None
    root = os.path.join(checkout, mapping.get("ostlab", "ostlab"))
    if not os.path.isfile(os.path.join(root, "__main__.py")):
        raise InputError(f"not an ostlab checkout (no {os.path.join(root, '__main__.py')})", field="--against")
    pkg = os.path.join(into, "ostlab")
    os.makedirs(pkg)
    for name in sorted(os.listdir(root)):
        if name != "__pycache__":
            os.symlink(os.path.join(root, name), os.path.join(pkg, name))
    for name, path in sorted(mapping.items()):
        parts = name.split(".")
        if len(parts) == 2 and parts[0] == "ostlab":  # deeper packages lie inside their parent's folder
            link = os.path.join(pkg, parts[1])
            if os.path.lexists(link):
                os.remove(link)
            os.symlink(os.path.join(checkout, path), link)
    return into


def _command(farm: str | None) -> list[str]:
    if farm is None:
        return [sys.executable, "-m", "ostlab"]
    boot = (f"import sys, runpy; sys.path.insert(0, {farm!r}); import ostlab, ostlab.traces.view as v; "
            f"assert ostlab.__file__.startswith({farm!r}) and v.__file__.startswith({farm!r}), v.__file__; "
            "sys.argv[0] = 'ostlab'; runpy.run_module('ostlab', run_name='__main__')")
    return [sys.executable, "-c", boot]


def _timed(argv: list[str], cwd: str) -> tuple[float, float]:
    """Wall and CPU seconds of one fresh process running ``argv`` in ``cwd`` (a folder without an
    ``ostlab/`` of its own, so each side imports the ostlab it means to)."""
    env = dict(os.environ, OSTLAB_PROGRESS="0")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=cwd)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise InputError(f"{' '.join(argv[-6:])} failed: {done.stderr.decode('utf-8', 'replace').strip()[-300:]}",
                         field="bench view")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench view", description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default=None, metavar="DIR",
                    help="A source checkout of another ostlab (e.g. the previous commit) to time beside this one.")
    ap.add_argument("--repeat", type=int, default=3, help="Runs of each command on each side (default 3).")
    ap.add_argument("--only", default="view,gantt,gif", help="Commands to time, comma-separated: view,gantt,gif.")
    ap.add_argument("--agents", "-n", type=int, default=10)
    ap.add_argument("--objects", "-m", type=int, default=200)
    ap.add_argument("--seed", "-s", type=int, default=3)
    args = ap.parse_args(argv)
    only = [c for c in args.only.split(",") if c]
    if not only or any(c not in COMMANDS for c in only):
        ap.error(f"--only takes a comma-separated subset of {','.join(COMMANDS)}, got {args.only!r:.60}")
    if args.against is not None and not os.path.isdir(args.against):
        raise InputError("no such folder", source=args.against, field="--against")
    tmp = tempfile.mkdtemp(prefix="ostlab-bench-view-")
    try:
        farm = get_package_farm(os.path.abspath(args.against), os.path.join(tmp, "other")) if args.against else None
        sides = [("this", _command(None))] + ([("other", _command(farm))] if farm else [])
        recorder = sides[-1][1]
        scen, trace = os.path.join(tmp, "s.json"), os.path.join(tmp, "t.mcap")
        _timed(recorder + ["scenario", "generate", "-n", str(args.agents), "-m", str(args.objects), "-s",
                           str(args.seed), "--out", scen], tmp)
        _timed(recorder + ["run", scen, "--trace", trace], tmp)
        times: dict[tuple[str, str], list[tuple[float, float]]] = {}
        sizes: dict[str, int] = {}
        for _ in range(args.repeat):  # alternate the sides, so a drifting load hits both alike
            for name in only:
                for side, cmd in sides:
                    out = os.path.join(tmp, side)
                    os.makedirs(out, exist_ok=True)
                    argv_ = COMMANDS[name](trace, out)
                    times.setdefault((name, side), []).append(_timed(cmd + argv_, tmp))
                    for bar in PROGRESS:
                        bar.update(1)
                    if side == "this" and name == "view":
                        sizes["this"] = os.path.getsize(argv_[3])
                    elif name == "view":
                        sizes["other"] = os.path.getsize(argv_[3])
        rows = []
        for name in only:
            row: dict = {"command": name}
            for side, _ in sides:
                walls = sorted(w for w, _ in times[(name, side)])
                cpus = sorted(c for _, c in times[(name, side)])
                row[f"{side}_wall_best"], row[f"{side}_wall_med"] = walls[0], statistics.median(walls)
                row[f"{side}_cpu_best"], row[f"{side}_cpu_med"] = cpus[0], statistics.median(cpus)
            if farm:
                row["ratio_cpu_best"] = row["other_cpu_best"] / row["this_cpu_best"]
                row["ratio_cpu_med"] = row["other_cpu_med"] / row["this_cpu_med"]
                row["ratio_wall_best"] = row["other_wall_best"] / row["this_wall_best"]
                row["ratio_cpu_range"] = (f"{min(c for _, c in times[(name, 'other')]) / max(c for _, c in times[(name, 'this')]):.2f}"
                                          f"..{max(c for _, c in times[(name, 'other')]) / min(c for _, c in times[(name, 'this')]):.2f}")
            rows.append(row)
        print(f"ostlab bench view: N={args.agents} M={args.objects} seed {args.seed}, {args.repeat} run(s) of each "
              f"command per side, each a fresh process (seconds; cpu = the process's user + system time)")
        if farm:
            print(f"other = {os.path.abspath(args.against)}; ratio = other / this (above 1: this is faster); "
                  f"ratio_cpu_range = worst..best pairing of the runs")
        cols = ["command"] + [f"{s}_{m}" for s, _ in sides for m in ("wall_best", "wall_med", "cpu_best", "cpu_med")]
        if farm:
            cols += ["ratio_cpu_best", "ratio_cpu_med", "ratio_wall_best", "ratio_cpu_range"]
        print_table(rows, cols)
        if sizes:
            print("page size: " + ", ".join(f"{side} {n / 1e6:.2f} MB" for side, n in sorted(sizes.items())))
        if farm and "view" in only:
            r = next(r for r in rows if r["command"] == "view")["ratio_cpu_best"]
            print(f"target: view at least {TARGET_VIEW:.0f}x faster than the other: {r:.2f}x "
                  f"({'met' if r >= TARGET_VIEW else 'NOT met'})")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])
