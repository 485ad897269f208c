"""The command-line fuzz campaign (SPEC.md R2220-R2226): every option, output path and input of every command.

Each *case* is one ``ostlab`` invocation, run in-process (click's ``CliRunner``) in a fresh working
folder holding sentinel files, with a per-case time limit. A case *fails* when it exits 3 (an
internal error), raises past the CLI, prints a traceback or a multi-line error, runs past the time
limit (a hang), or changes a sentinel or a file it was not told to overwrite (lost data). Cases
are grouped in hostile-input *classes*; the report counts, per class, the cases tried, their exit
statuses and the failures.

>>> sorted(CLASSES)[:3]
['conflicting-options', 'deep-nesting', 'duplicate-keys']
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

__all__ = ["CLASSES", "FuzzCase", "build_cases", "run_case", "run_cli_campaign", "format_table", "get_leaf_commands"]

#: R2221: the hostile-input classes, in the order the table lists them.
CLASSES = {
    "numeric-option": "every numeric option given NaN, infinities, huge, negative, zero, empty",
    "text-option": "every text or choice option given empty, NUL, 5,000 characters, a dash",
    "output-path": "every output given an unwritable path, a full device, a folder, an existing file, no extension",
    "stdin": "standard input, wherever '-' is accepted: empty, not UTF-8, garbage, valid",
    "huge-integer": "a 5,000-digit integer in every JSON input",
    "deep-nesting": "JSON nested 100,000 deep in every JSON input",
    "duplicate-keys": "a repeated key in every JSON input",
    "generator-feasibility": "scenario generate at and one past the number of distinct objects",
    "conflicting-options": "options that contradict each other",
    "serve-session": "hostile request lines to serve, then a valid one that must still be answered",
}

#: R2222: per-case time limit in seconds (a case past it is a hang).
CASE_SECONDS = 30.0

SENTINEL_NAME = "KEEP.json"
SENTINEL_BYTES = b'{"format": "ostlab-scenario/1", "agents": 1, "objects": [], "note": "the user\'s file"}\n'
NUMERIC_VALUES = ("nan", "inf", "-inf", "-1", "0", "1e309", str(2 ** 63), "1" + "0" * 30, "")
TEXT_VALUES = ("", "\x00", "x" * 5000, "-")
HUGE = "9" * 5000


@dataclass
class FuzzCase:
    """One invocation: its class, arguments, standard input and what it may write."""

    kind: str
    argv: list[str]
    stdin: bytes | None = None
    #: files (relative to the case folder) the case may change: given with --force, or new outputs
    may_change: tuple[str, ...] = ()
    #: whether the case must be refused with exit 2 (else any of 0, 1, 2, 4, 10-14 is fine)
    must_refuse: bool = False
    #: extra check of the result: returns a problem or None
    check: Callable[[Any], str | None] | None = None
    #: files to create in the case folder before it runs: name -> bytes
    files: dict[str, bytes] = field(default_factory=dict)


class _Hang(BaseException):
    """A case ran past its time limit (a BaseException, so no ``except Exception`` hides it)."""


# -- fixtures ------------------------------------------------------------------------------------
def _make_fixtures(root: str) -> dict[str, str]:
    """Small valid inputs every base invocation uses (absolute paths)."""
    from .recording import record_run
    from .runner import RunRequest
    from .spec.scenario import dump_scenario, generate_scenario
    from .spec.world import Area

    scenario = generate_scenario(2, 2, 3, area=Area(10, 4))
    paths = {name: os.path.join(root, name) for name in ("s.json", "p.json", "f.json", "t.mcap", "r1333.json")}
    with open(paths["s.json"], "w", encoding="utf-8") as fh:
        fh.write(dump_scenario(scenario))
    problem = {"objects": [{"id": 0, "location": [1, 1], "destination": [5, 5], "agents_needed": 2},
                           {"id": 1, "location": [3, 0], "destination": [0, 4], "agents_needed": 1}],
               "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [3, 3], "cost": 7}]}
    with open(paths["p.json"], "w", encoding="utf-8") as fh:
        json.dump(problem, fh)
    with open(paths["f.json"], "w", encoding="utf-8") as fh:
        json.dump({"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": 5}]}, fh)
    with open(paths["r1333.json"], "w", encoding="utf-8") as fh:
        json.dump({"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                   "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                               {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]}, fh)
    record_run(RunRequest(scenario), paths["t.mcap"], force=True)
    return paths


def get_bases(fx: dict[str, str]) -> dict[tuple[str, ...], list[str]]:
    """R2220: a quick valid invocation of each command (the cases vary one option or input of it)."""
    serve = [sys.executable, "-m", "ostlab", "serve"]
    return {
        ("run",): ["run", fx["s.json"], "--no-trace"],
        ("schedule",): ["schedule", fx["p.json"]],
        ("solve",): ["solve", fx["p.json"], "--method", "ga", "--generations", "2"],
        ("scenario", "generate"): ["scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--width", "8",
                                   "--height", "4"],
        ("spec", "draw"): ["spec", "draw"],
        ("replay",): ["replay", fx["t.mcap"]],
        ("diff",): ["diff", fx["t.mcap"], fx["t.mcap"]],
        ("check-trace",): ["check-trace", fx["t.mcap"]],
        ("check",): ["check", "--protocol", "hcp", "--deadlock", "none", "--scenario", fx["r1333.json"]],
        ("campaign", "faults"): ["campaign", "faults", "--runs", "2"],
        ("campaign", "fuzz"): ["campaign", "fuzz", "--inputs", "3", "--only", "mutation"],
        ("conform",): ["conform", "--level", "schedule", "--", *serve],
        ("serve",): ["serve"],
        ("vectors", "build"): ["vectors", "build", "--out", "vec"],
        ("vectors", "coverage"): ["vectors", "coverage", "--min", "1"],
        ("experiment", "paper"): ["experiment", "paper", "--quick", "--jobs", "1"],
        ("experiment", "sensitivity"): ["experiment", "sensitivity", "--quick", "--jobs", "1", "--no-search"],
        ("bench",): ["bench"],
        ("view",): ["view", fx["t.mcap"], "--out", "page.html"],
        ("export", "foxglove"): ["export", "foxglove", fx["t.mcap"], "--out", "fox.mcap"],
    }


#: R2220: commands whose valid runs take minutes; only options that must be refused are tried on them.
SLOW = {("experiment", "paper"), ("experiment", "sensitivity"), ("campaign", "faults"), ("vectors", "build"),
        ("conform",)}

#: R2223: where each command writes (option -> kind: "file" or "folder").
OUTPUTS = {
    ("run",): {"--trace": "file"},
    ("scenario", "generate"): {"--out": "file"},
    ("spec", "draw"): {"--out": "folder"},
    ("check",): {"--counterexample": "file"},
    ("conform",): {"--junit": "file", "--json": "file"},
    ("vectors", "build"): {"--out": "folder"},
    ("experiment", "paper"): {"--out": "folder"},
    ("experiment", "sensitivity"): {"--out": "folder"},
    ("replay",): {"--gif": "file", "--out": "file", "--gantt": "file"},
    ("view",): {"--out": "file"},
    ("export", "foxglove"): {"--out": "file"},
}

#: R2224: where a JSON document is read (command path -> (argv with {} for the file, the document kind)).
JSON_INPUTS = {
    "scenario": [["run", "{}", "--no-trace"], ["check", "--scenario", "{}"]],
    "problem": [["schedule", "{}"], ["solve", "{}", "--method", "ccp"]],
    "faults": [["run", "{s}", "--no-trace", "--faults", "{}"]],
}

#: R2225: commands that read standard input for '-' (argv with '-' in place).
STDIN_COMMANDS = [["run", "-", "--no-trace"], ["schedule", "-"], ["solve", "-", "--method", "ccp"]]


def get_leaf_commands() -> dict[tuple[str, ...], Any]:
    """Every command of the CLI by path (groups opened), discovered from click, so new ones are seen."""
    import click

    from .cli import cli

    out: dict[tuple[str, ...], Any] = {}

    def walk(cmd: Any, path: tuple[str, ...]) -> None:
        if isinstance(cmd, click.Group):
            for name in sorted(cmd.list_commands(None)):
                walk(cmd.get_command(None, name), path + (name,))
        else:
            out[path] = cmd

    walk(cli, ())
    return out


def _is_numeric(param: Any) -> bool:
    import click

    return isinstance(param.type, (click.types.IntParamType, click.types.FloatParamType))


def _option_name(param: Any) -> str:
    return max(param.opts, key=len)


def build_cases(fx: dict[str, str], only: tuple[str, ...] = ()) -> tuple[list[FuzzCase], list[str]]:
    """R2220-R2226: every case of every class (deterministic order); and the commands no base covers."""
    import click

    bases = get_bases(fx)
    leaves = get_leaf_commands()
    uncovered = [" ".join(p) for p in sorted(leaves) if p not in bases]
    cases: list[FuzzCase] = []
    add = cases.append
    for path in sorted(leaves):
        if path not in bases:
            continue
        base, cmd = bases[path], leaves[path]
        for param in cmd.params:
            if not isinstance(param, click.Option) or param.is_flag or param.hidden:
                continue
            name = _option_name(param)
            if name in ("--help", "--version") or name in OUTPUTS.get(path, {}):
                continue
            if _is_numeric(param):
                for value in NUMERIC_VALUES:
                    bad = value in ("nan", "inf", "-inf", "1e309", "")
                    # (on a slow command every value given is one it must refuse or bound: -1, 0 and the huge)
                    add(FuzzCase("numeric-option", _with_option(base, name, value), must_refuse=bad))
            elif not isinstance(param.type, click.Path):
                for value in TEXT_VALUES:
                    if path in SLOW and value == "-":
                        continue
                    add(FuzzCase("text-option", _with_option(base, name, value)))
        for option, what in OUTPUTS.get(path, {}).items():
            for case in _output_cases(path, base, option, what):
                add(case)
    from .bench import list_benchmarks

    for name in list_benchmarks():  # R2213: a benchmark's own options (argparse, not click): refused, one line
        add(FuzzCase("text-option", ["bench", name, "--help"], check=_succeeded))
        add(FuzzCase("text-option", ["bench", name, "--no-such-option"], must_refuse=True))
        for value in ("nan", "-1", "0", "x", ""):
            add(FuzzCase("numeric-option", ["bench", name, "--repeat" if name != "properties" else "--examples",
                                            value], must_refuse=True))
    for kind, invocations in JSON_INPUTS.items():
        for argv in invocations:
            for cls, text in (("huge-integer", None), ("deep-nesting", "[" * 100_000 + "]" * 100_000),
                              ("duplicate-keys", None)):
                doc = _hostile_document(kind, cls, fx) if text is None else text.encode()
                args = [a.replace("{s}", fx["s.json"]) for a in argv]
                add(FuzzCase(cls, [a.replace("{}", "doc.json") for a in args], files={"doc.json": doc},
                             must_refuse=True, check=_mentions(cls)))
    manifest = b'{"format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "vectors": []'
    for cls, doc in (("huge-integer", manifest + b', "n": ' + HUGE.encode() + b"}"),
                     ("deep-nesting", manifest + b', "n": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"),
                     ("duplicate-keys", manifest + b', "vectors": []}')):
        add(FuzzCase(cls, ["conform", "--vectors", "corpus", "--", "true"], files={"corpus/MANIFEST.json": doc},
                     must_refuse=True, check=_mentions(cls)))
        header = doc.replace(manifest, b'{"scenario": {}').replace(b'"vectors": []}', b'"scenario": {}}')
        add(FuzzCase(cls, ["check-trace", "events.jsonl"], must_refuse=True, files={"events.jsonl": header + b"\n"},
                     check=_mentions(cls)))
    for argv in STDIN_COMMANDS:
        kind = "scenario" if argv[0] == "run" else "problem"
        for data, refuse in ((b"", True), (b"\xff\xfe\x00", True), (b"{]", True), (b"null", True),
                             (_hostile_document(kind, "huge-integer", fx), True),
                             (("[" * 100_000).encode(), True), (_hostile_document(kind, "duplicate-keys", fx), True),
                             (open(fx["s.json" if kind == "scenario" else "p.json"], "rb").read(), False)):
            add(FuzzCase("stdin", list(argv), stdin=data, must_refuse=refuse))
    for w, h, n, nmax in ((1, 2, 1, 1), (2, 2, 1, 1), (2, 2, 2, 2), (3, 1, 1, 5), (3, 2, 3, 2)):
        cells = w * h
        k = cells * (cells - 1) * min(nmax, n)  # R208
        for m, refuse in ((k, False), (k + 1, True)):
            add(FuzzCase("generator-feasibility", ["scenario", "generate", "-n", str(n), "-m", str(m), "-s", "0",
                                                   "--width", str(w), "--height", str(h), "--nmax", str(nmax)],
                         must_refuse=refuse, check=None if refuse else _succeeded))
    for argv in (["replay", fx["t.mcap"], "--verify", "--at", "5"], ["run", fx["s.json"], "--no-trace", "--trace", "x.mcap"],
                 ["run", fx["s.json"], "--no-trace", "--foxglove"], ["export", "foxglove", fx["t.mcap"], "--out", fx["t.mcap"]],
                 ["replay", fx["t.mcap"], "--verify", "--render", "3", "--out", "x.png"],
                 ["check", "--scenario", fx["s.json"], "--agents", "2"], ["solve", fx["p.json"], "--method", "ccp",
                                                                          "--generations", "3"]):
        add(FuzzCase("conflicting-options", argv, must_refuse=True))
    init = json.dumps({"id": 9, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule"]}).encode()
    for line in (b'{"id": 1, "type": "schedule", "problem": ' + HUGE.encode() + b"}",
                 b"[" * 100_000, b'{"id": 1, "id": 2, "type": "init"}', b"\xff\xfe", b"{}", b"null",
                 b'{"id": 1, "type": "schedule", "problem": {"objects": [], "agents": [{"id": 0, "location": [0, 0], '
                 b'"cost": 1e999}]}}', b'{"id": 1, "type": "run", "scenario": {}, "options": {"protocol": "ccp", '
                 b'"keyframe_interval": -1}, "trace": "KEEP.json"}'):
        add(FuzzCase("serve-session", ["serve"], stdin=line + b"\n" + init + b"\n", check=_answered_init))
    scenario = open(fx["s.json"], "rb").read().decode("utf-8")
    for trace in ("/dev/full", "/proc/ostlab-fuzz/x.mcap", "KEEP.json", "."):
        run = json.dumps({"id": 1, "type": "run", "scenario": json.loads(scenario), "trace": trace,
                          "options": {"protocol": "ccp", "keyframe_interval": 10}}).encode()
        add(FuzzCase("serve-session", ["serve"], stdin=run + b"\n" + init + b"\n", check=_answered_init))
    if only:
        cases = [c for c in cases if c.kind in only]
    return cases, uncovered


#: R2221: what the refusal of each JSON class must say (so it is refused for the right reason).
_REASONS = {"huge-integer": "digits", "deep-nesting": "nested", "duplicate-keys": "duplicate key"}


def _mentions(cls: str) -> Callable[[Any], str | None]:
    def check(result: Any) -> str | None:
        word = _REASONS[cls]
        return None if word in result.stderr else f"refused, but not for the {cls} ('{word}' not named)"
    return check


def _succeeded(result: Any) -> str | None:
    return None if result.exit_code == 0 else f"exit {result.exit_code}, where the input is valid"


def _answered_init(result: Any) -> str | None:
    lines = [ln for ln in result.stdout.splitlines() if ln.strip()]
    if not lines or '"in_reply_to":9' not in lines[-1] or "init_ok" not in lines[-1]:
        return "serve did not answer the valid request after the hostile one (the session ended)"
    return None


def _with_option(base: list[str], name: str, value: str) -> list[str]:
    """The base invocation with ``name value`` added (before a '--' separator, if any)."""
    if "--" in base:
        k = base.index("--")
        return base[:k] + [name, value] + base[k:]
    return base + [name, value]


def _output_cases(path: tuple[str, ...], base: list[str], option: str, what: str) -> Iterator[FuzzCase]:
    """R2223: an output option given each hostile target."""
    stripped = _drop_option(base, option)
    extra: list[str] = []
    if path == ("run",):
        stripped = [a for a in stripped if a != "--no-trace"]
    if path == ("replay",):
        extra = ["--render", "3"] if option == "--out" else []
    targets: list[tuple[str, tuple[str, ...], dict[str, bytes]]] = [
        ("/proc/ostlab-fuzz/x" + ("" if what == "folder" else ".out"), (), {}),
        ("/dev/full", (), {}),
        ("adir", (), {"adir/" + SENTINEL_NAME: SENTINEL_BYTES}),
        ("noext", ("noext", "noext.png", "noext.mcap"), {}),
    ]
    if what == "file":
        targets.append(("theirs.out", (), {"theirs.out": b"the user's own file\n"}))
    for target, may, files in targets:
        argv = _with_option(stripped + extra, option, target) if "--" in stripped else stripped + extra + [option, target]
        yield FuzzCase("output-path", argv, may_change=may + (target,)
                       if target not in ("theirs.out",) and not target.startswith("adir") else may, files=files)


def _drop_option(base: list[str], option: str) -> list[str]:
    out, skip = [], False
    for a in base:
        if skip:
            skip = False
            continue
        if a == option:
            skip = True
            continue
        out.append(a)
    return out


def _hostile_document(kind: str, cls: str, fx: dict[str, str]) -> bytes:
    """A document of ``kind`` with one hostile value: a 5,000-digit integer or a repeated key."""
    src = {"scenario": "s.json", "problem": "p.json", "faults": "f.json"}[kind]
    text = open(fx[src], "rb").read().decode("utf-8").strip()
    if cls == "huge-integer":
        return (text[:-1].rstrip() + ', "seed": ' + HUGE + "}").encode()
    first = text.index("{") + 1
    key = {"scenario": '"agents": 2, ', "problem": '"objects": [], ', "faults": '"format": "ostlab-faults/1", '}[kind]
    return (text[:first] + key + text[first:]).encode()


# -- running ---------------------------------------------------------------------------------------
@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """R2222: raise :class:`_Hang` in this (main) thread after ``seconds``."""
    if seconds <= 0 or not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _snapshot(folder: str) -> dict[str, bytes]:
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            p = os.path.join(root, name)
            rel = os.path.relpath(p, folder)
            try:
                with open(p, "rb") as fh:
                    out[rel] = fh.read()
            except OSError:
                continue
    return out


def run_case(case: FuzzCase, seconds: float = CASE_SECONDS) -> dict:
    """R2222: run one case in a fresh folder; its exit status and any failure (exit 3, hang, lost file, ...)."""
    from click.testing import CliRunner

    from .cli import cli

    folder = tempfile.mkdtemp(prefix="ostlab-fuzz-case-")
    here = os.getcwd()
    try:
        with open(os.path.join(folder, SENTINEL_NAME), "wb") as fh:
            fh.write(SENTINEL_BYTES)
        for name, data in case.files.items():
            p = os.path.join(folder, name)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(p, "wb") as fh:
                fh.write(data)
        before = _snapshot(folder)
        os.chdir(folder)
        runner = CliRunner()
        failure = None
        code = None
        try:
            with _time_limit(seconds):
                result = runner.invoke(cli, case.argv, input=case.stdin, catch_exceptions=True,
                                       prog_name="ostlab")
        except _Hang:
            failure = f"hang: no answer within {seconds:g} s"
            result = None
        finally:
            os.chdir(here)
        if result is not None:
            code = result.exit_code
            err = result.stderr
            if result.exception is not None and not isinstance(result.exception, SystemExit):
                failure = f"exception past the CLI: {type(result.exception).__name__}: {result.exception}"[:300]
            elif code == 3:
                failure = "exit 3: " + " ".join(err.split())[:240]
            elif "Traceback (most recent call last)" in err + result.stdout:
                failure = "a traceback was printed"
            elif code == 2 and len([ln for ln in err.splitlines() if ln.startswith("ostlab: error")]) != 1:
                failure = "exit 2 without exactly one 'ostlab: error:' line: " + " ".join(err.split())[:200]
            elif code == 2 and len([ln for ln in err.splitlines() if ln.strip() and "%|" not in ln]) > 3:
                failure = f"exit 2 with a {len(err.splitlines())}-line message"
            elif case.must_refuse and code != 2:
                failure = f"exit {code}, where the input must be refused with exit 2"
            elif case.check is not None:
                failure = case.check(result)
        after = _snapshot(folder)
        lost = [name for name, data in before.items() if name not in case.may_change and after.get(name) != data]
        if lost and failure is None:
            failure = "lost data: " + ", ".join(sorted(lost)[:3]) + " changed or removed"
        return {"kind": case.kind, "argv": case.argv, "exit": code, "failure": failure, "lost": bool(lost)}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run_cli_campaign(only: tuple[str, ...] = (), seconds: float = CASE_SECONDS,
                     progress: Callable[[int], None] | None = None, limit: int | None = None,
                     select: Callable[[FuzzCase], bool] | None = None) -> dict:
    """R2220-R2226: build and run every case; the table by class, the failures, the commands not covered."""
    state = tempfile.mkdtemp(prefix="ostlab-fuzz-state-")
    old_state = os.environ.get("OSTLAB_STATE_DIR")
    os.environ["OSTLAB_STATE_DIR"] = state  # the campaign's files never enter the user's ledger
    try:
        fx = _make_fixtures(state)
        cases, uncovered = build_cases(fx, only)
        if select is not None:
            cases = [c for c in cases if select(c)]
        if limit is not None:
            cases = cases[:limit]
        table = {k: Counter() for k in CLASSES}
        failures = []
        for case in cases:
            r = run_case(case, seconds)
            row = table.setdefault(case.kind, Counter())
            row["tried"] += 1
            row[_exit_column(r["exit"])] += 1
            if r["failure"]:
                row["failures"] += 1
                if r["failure"].startswith("hang"):
                    row["hangs"] += 1
                if r["lost"]:
                    row["lost"] += 1
                failures.append({"kind": case.kind, "argv": [_short(a) for a in r["argv"]], "failure": r["failure"]})
            if progress:
                progress(1)
    finally:
        if old_state is None:
            os.environ.pop("OSTLAB_STATE_DIR", None)
        else:
            os.environ["OSTLAB_STATE_DIR"] = old_state
        shutil.rmtree(state, ignore_errors=True)
    columns = ("tried", "exit0", "exit1", "exit2", "exit3", "other", "hangs", "lost", "failures")
    return {"classes": {k: {c: int(v.get(c, 0)) for c in columns} for k, v in table.items()},
            "failures": failures, "uncovered": uncovered, "cases": len(cases)}


def _exit_column(code: int | None) -> str:
    return {0: "exit0", 1: "exit1", 2: "exit2", 3: "exit3"}.get(code, "other") if code is not None else "other"


def _short(arg: str) -> str:
    arg = arg if len(arg) <= 60 else arg[:40] + f"...({len(arg)} chars)"
    return arg.replace(tempfile.gettempdir(), "$TMP")


def format_table(report: dict) -> str:
    """R2226: the table of hostile-input classes: cases tried, exit statuses, hangs, lost files, failures."""
    cols = ("tried", "exit0", "exit1", "exit2", "exit3", "other", "hangs", "lost", "failures")
    lines = [f"  {'class':<22}" + "".join(f"{c:>9}" for c in cols)]
    total = Counter()
    for kind, row in report["classes"].items():
        lines.append(f"  {kind:<22}" + "".join(f"{row[c]:>9}" for c in cols))
        total.update(row)
    lines.append(f"  {'total':<22}" + "".join(f"{total[c]:>9}" for c in cols))
    return "\n".join(lines)
