"""``ostlab bench spec``: what reading SPEC.md's tables costs a process (R615).

Each case runs in fresh Python processes, one after another, so that each pays its own imports:
after ``import ostlab`` (which imports the loader but parses nothing): nothing, the first ``get_protocol`` with an empty table cache
(markdown-it-py parses SPEC.md and writes the cache), and with a warm cache (the tables are read
back). Prints the median and SD of ``--runs`` processes per case and the ratios.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile

from ._util import BenchParser

__all__ = ["main"]

# ``import ostlab`` already imports the loader (through the engine): time what follows it.
_TIMER = "import ostlab, time; t = time.perf_counter(); {code}; print(time.perf_counter() - t)"
CASES = (
    ("nothing (the timer alone)", "pass", "warm"),
    ("first get_protocol, empty cache (parse)", "import ostlab.spec.machines as m; m.get_protocol('ccp')", "cold"),
    ("first get_protocol, warm cache", "import ostlab.spec.machines as m; m.get_protocol('ccp')", "warm"),
)


def _time(code: str, cache: str) -> float:
    env = {**os.environ, "OSTLAB_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", _TIMER.format(code=code)], capture_output=True, text=True,
                         env=env, check=True).stdout
    return float(out.split()[-1])


def main(argv: list[str]) -> None:
    """R615: print the cost of the loader, a cold parse and a cached parse, side by side."""
    ap = BenchParser(prog="ostlab bench spec", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="processes per case (default 7)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as warm:
        _time(CASES[1][1], warm)  # fill the warm cache
        figures = {}
        for label, code, kind in CASES:
            times = []
            for _ in range(args.runs):
                with tempfile.TemporaryDirectory() as cold:
                    times.append(_time(code, warm if kind == "warm" else cold))
            figures[label] = (statistics.median(times), statistics.stdev(times) if len(times) > 1 else 0.0)
    for label, (med, sd) in figures.items():
        print(f"{label:42s} median {med * 1000:8.1f} ms  SD {sd * 1000:6.1f} ms  ({args.runs} processes)")
    base, cold, warm = (figures[c[0]][0] for c in CASES)
    print(f"cold / warm: {cold / warm:.1f}x; over the bare import: parse {(cold - base) * 1000:+.1f} ms, "
          f"cache {(warm - base) * 1000:+.1f} ms")
