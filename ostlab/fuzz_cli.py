"""The command-line fuzz campaign (SPEC.md R2220-R2226): every option, output path and input of every command.

Each *case* is one ``ostlab`` invocation, run in-process (click's ``CliRunner``) in a fresh working
folder holding sentinel files, with a per-case time limit. A case *fails* when it exits 3 (an
internal error), raises past the CLI, prints a traceback or a multi-line error, runs past the time
limit (a hang), or changes a sentinel or a file it was not told to overwrite (lost data). Cases
are grouped in hostile-input *classes*; the report counts, per class, the cases tried, their exit
statuses and the failures.

>>> sorted(CLASSES)[:3]
['conflicting-options', 'deep-nesting', 'devices']
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import signal
import stat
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
    "streams": "standard output full, closed or its reader gone; standard input closed (in-process and real)",
    "devices": "FIFOs, devices, folders and /proc files as inputs; FIFOs and devices as outputs; endless stdin",
    "size-bounds": "every JSON input at its size bound (R027) and one byte over it",
    "trace-records": "a trace record of ours with a field null, a string, a fraction, negative, huge, out of range, missing",
    "forged-files": "forged manifests, ledgers and caches: the user's files listed, links, nesting, wrong types",
    "late-file": "a file the user makes at an output while ostlab writes it (before the final step)",
    "signals": "SIGTERM, SIGHUP and SIGINT while a long write is under way (real processes)",
}

#: R2237: Python run before ``ostlab.cli.main`` in a real-process case (a negative control breaks a rule here).
SUBPROCESS_PRELUDE = ""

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
    #: files to create in the case folder before it runs: name -> bytes (or a function making them)
    files: dict[str, bytes | Callable[[], bytes]] = field(default_factory=dict)
    #: R2237: special files to make there: name -> "fifo", "folder" or "link:TARGET"
    specials: dict[str, str] = field(default_factory=dict)
    #: R2237: standard streams of an in-process case: {"stdout": "full"|"closed"|"epipe", "stdin": "closed"|"endless"}
    streams: dict[str, str] = field(default_factory=dict)
    #: R2237: run as a real process: {"stdout": "full"|"closed"|"epipe", "stdin": "closed"|"zero", "signal":
    #: (signum, glob of the file whose appearance triggers it)}; None runs in-process
    process: dict | None = None
    #: the exit statuses allowed (empty: R2222's rules alone)
    exits: tuple[int, ...] = ()
    #: R2237: the ledger (R2205) the case runs with (None: the campaign's own)
    ledger: bytes | None = None
    #: R2237: "late-file": a user's file appears at every output just before its final step (R2228)
    during: str | None = None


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
    paths["big.json"] = os.path.join(root, "big.json")  # R2237: long runs for the signals class
    with open(paths["big.json"], "w", encoding="utf-8") as fh:
        fh.write(dump_scenario(generate_scenario(10, 200, 0)))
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
        ("vectors", "path"): ["vectors", "path"],
        ("examples", "path"): ["examples", "path"],
        ("examples", "copy"): ["examples", "copy", "--out", "ex"],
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
    ("examples", "copy"): {"--out": "folder"},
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
    for build in (_stream_cases, _device_cases, _size_cases, _record_cases, _forged_cases, _late_cases,
                  _signal_cases):
        cases.extend(build(fx, bases))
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


# -- R2237: the classes of issue 21 -------------------------------------------------------------------
#: R2237: invocations that write to standard output, with what they need on standard input.
STDOUT_WRITERS = [(["schedule", "{p}"], None), (["run", "{s}", "--json", "--no-trace"], None),
                  (["scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--width", "8", "--height", "4",
                    "--out", "-"], None),
                  (["conform", "--level", "schedule", "--json", "-", "--", sys.executable, "-m", "ostlab", "serve"],
                   None),
                  (["serve"], "init")]
_INIT = json.dumps({"id": 9, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule"]}).encode()
#: R2237: what reads a trace, and how (the record classes feed each of them).
TRACE_READERS = [["replay", "{t}", "--at", "{last}", "--json"], ["check-trace", "{t}"], ["view", "{t}", "--out", "p.html"],
                 ["diff", "{t0}", "{t}"]]


def _fill(argv: list[str], fx: dict[str, str], **more: str) -> list[str]:
    names = {"p": fx["p.json"], "s": fx["s.json"], "f": fx["f.json"], "t0": fx["t.mcap"], **more}
    return [a.format(**names) if "{" in a else a for a in argv]


def _stream_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R2230-R2232: every quick command with standard output full, closed or unread, in-process; the
    commands that write standard output, and standard input closed, with real descriptors."""
    for path in sorted(bases):
        if path in SLOW:
            continue
        for mode in ("full", "closed", "epipe"):
            stdin = _INIT + b"\n" if path == ("serve",) else None
            yield FuzzCase("streams", list(bases[path]), stdin=stdin, streams={"stdout": mode},
                           check=_stdout_check(mode))
    for argv in STDIN_COMMANDS + [["serve"]]:
        yield FuzzCase("streams", list(argv), streams={"stdin": "closed"}, exits=(2,))
    for argv, stdin in STDOUT_WRITERS:
        for mode, code in (("full", 2), ("closed", 2), ("epipe", 141)):
            yield FuzzCase("streams", _fill(argv, fx), stdin=_INIT + b"\n" if stdin else None,
                           process={"stdout": mode}, exits=(code,))
    for argv in STDIN_COMMANDS + [["serve"]]:
        yield FuzzCase("streams", list(argv), process={"stdin": "closed"}, exits=(2,))


def _stdout_check(mode: str) -> Callable[[Any], str | None]:
    def check(result: Any) -> str | None:
        tried = getattr(result, "stdout_tried", False)
        if tried and mode == "epipe" and result.exit_code != 141:
            return f"exit {result.exit_code} after standard output's reader went away (R2231: 141)"
        if tried and mode != "epipe" and result.exit_code == 0:
            return f"exit 0 although standard output ({mode}) took nothing (R2230: the output was lost)"
        return None
    return check


#: R2237: what stands in for a file that a command requires (R028): special files and devices.
DEVICE_INPUTS = ("in.fifo", "/dev/zero", "/dev/urandom", "/dev/null", "adir", "/proc/self/status")


def _device_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R028, R2234: FIFOs, devices, folders and size-0 /proc files where a file is read; FIFOs and devices
    where one is written; an endless standard input; serve asked to write a trace into a FIFO or device."""
    specials = {"in.fifo": "fifo", "adir": "folder", "out.fifo": "fifo"}
    readers = [argv for argvs in JSON_INPUTS.values() for argv in argvs] + [
        ["replay", "{}"], ["check-trace", "{}"], ["diff", "{t0}", "{}"], ["view", "{}", "--out", "p.html"],
        ["conform", "--vectors", "{}", "--", "true"]]
    for argv in readers:
        for target in DEVICE_INPUTS:
            filled = _fill([target if a == "{}" else a for a in argv], fx)
            yield FuzzCase("devices", filled, specials=specials, must_refuse=True)
    for path, outs in sorted(OUTPUTS.items()):
        if path in SLOW or path not in bases:
            continue
        for option, what in outs.items():
            for target in ("out.fifo", "/dev/null"):
                argv = list(_output_argv(path, bases[path], option, target))
                yield FuzzCase("devices", argv, specials=specials, must_refuse=target == "out.fifo" or None,
                               may_change=("noext",))
    for argv in STDIN_COMMANDS:
        yield FuzzCase("devices", list(argv), streams={"stdin": "endless"}, must_refuse=True, check=_mentions_rule("R027"))
    yield FuzzCase("devices", ["run", "-", "--no-trace"], process={"stdin": "zero"}, exits=(2,))
    scenario = json.loads(open(fx["s.json"], "rb").read())
    for trace in ("out.fifo", "/dev/zero", "/dev/null", "adir"):
        run = json.dumps({"id": 1, "type": "run", "scenario": scenario, "trace": trace,
                          "options": {"protocol": "ccp", "keyframe_interval": 10}}).encode()
        yield FuzzCase("devices", ["serve"], stdin=run + b"\n" + _INIT + b"\n", specials=specials,
                       check=_answered_init)


def _output_argv(path: tuple[str, ...], base: list[str], option: str, target: str) -> list[str]:
    """A base invocation writing its output ``option`` to ``target`` (as R2223's cases do)."""
    stripped = _drop_option(base, option)
    if path == ("run",):
        stripped = [a for a in stripped if a != "--no-trace"]
    if path == ("replay",) and option == "--out":
        stripped = stripped + ["--render", "3"]
    return _with_option(stripped, option, target) if "--" in stripped else stripped + [option, target]


def _mentions_rule(rule: str) -> Callable[[Any], str | None]:
    def check(result: Any) -> str | None:
        return None if rule in result.stderr else f"refused, but not by {rule}"
    return check


def _padded(data: bytes, size: int) -> bytes:
    """A JSON document of exactly ``size`` bytes: ``data`` and trailing white space."""
    data = data.rstrip()
    return data + b" " * (size - len(data))


def _pad_later(data: bytes, size: int) -> Callable[[], bytes]:
    return lambda: _padded(data, size)


def _size_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R027, R030: each JSON input at its bound (read) and one byte over (refused, naming R027)."""
    from .spec.reading import MAX_DOCUMENT_BYTES, MAX_EVENTS_FILE_BYTES, MAX_REQUEST_LINE_BYTES

    docs = {"scenario": fx["s.json"], "problem": fx["p.json"], "faults": fx["f.json"]}
    for kind, argvs in JSON_INPUTS.items():
        raw = open(docs[kind], "rb").read()
        argv = [a.replace("{s}", fx["s.json"]).replace("{}", "doc.json") for a in argvs[0]]
        for over in (0, 1):
            yield FuzzCase("size-bounds", argv, files={"doc.json": _pad_later(raw, MAX_DOCUMENT_BYTES + over)},
                           must_refuse=bool(over), check=_mentions_rule("R027") if over else _read_whole)
    raw = open(fx["s.json"], "rb").read()
    for over in (0, 1):
        yield FuzzCase("size-bounds", ["run", "-", "--no-trace"], stdin=_padded(raw, MAX_DOCUMENT_BYTES + over),
                       must_refuse=bool(over), check=_mentions_rule("R027") if over else _succeeded)
    problem = json.loads(open(fx["p.json"], "rb").read())
    request = json.dumps({"id": 1, "type": "schedule", "problem": problem}).encode()
    for over in (0, 1):
        line = _padded(request, MAX_REQUEST_LINE_BYTES + over)
        yield FuzzCase("size-bounds", ["serve"], stdin=line + b"\n" + _INIT + b"\n",
                       check=_answered(over == 0))
    manifest = b'{"format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "spec_version": "2.0.0", "vectors": []}'
    yield FuzzCase("size-bounds", ["conform", "--vectors", "corpus", "--", "true"], must_refuse=True,
                   files={"corpus/MANIFEST.json": _pad_later(manifest, (16 << 20) + 1)}, check=_mentions_rule("R027"))
    head = json.dumps({"scenario": json.loads(raw)}).encode()
    yield FuzzCase("size-bounds", ["check-trace", "events.jsonl"], must_refuse=True,
                   files={"events.jsonl": _pad_later(head, MAX_EVENTS_FILE_BYTES + 1)}, check=_mentions_rule("R027"))


def _read_whole(result: Any) -> str | None:
    """R027: a document at its bound is read (the run may end in any verdict), never refused."""
    return None if result.exit_code in (0, 1) else f"exit {result.exit_code}: a document at its bound was refused"


def _answered(schedule_too: bool) -> Callable[[Any], str | None]:
    def check(result: Any) -> str | None:
        problem = _answered_init(result)
        if problem is None and schedule_too and "schedule_ok" not in result.stdout:
            return "a request line at the bound (R030) was not answered"
        if problem is None and not schedule_too and "R030" not in result.stdout:
            return "a request line over the bound was not refused by R030"
        return problem
    return check


def _get_trace_messages(path: str) -> list:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return list(make_reader(fh).iter_messages())


def rewrite_trace(src: str, edits: dict[int, bytes]) -> bytes:
    """R2237: the MCAP trace ``src`` with message ``k``'s data replaced by ``edits[k]`` (k counts every message),
    its header, run metadata, scenario attachment and summary metadata kept; a valid MCAP file."""
    import io

    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        metadata = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
        messages = list(reader.iter_messages())
    out = io.BytesIO()
    w = Writer(out)
    w.start(header.profile, header.library)
    for m in metadata:
        if m.name == "ostlab.run":
            w.add_metadata(m.name, dict(m.metadata))
    for a in attachments:
        w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    for k, (schema, channel, message) in enumerate(messages):
        if schema.id not in schemas:
            schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channels:
            channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, schemas[schema.id])
        w.add_message(channels[channel.id], message.log_time, edits.get(k, message.data), message.publish_time,
                      message.sequence)
    for m in metadata:
        if m.name != "ostlab.run":
            w.add_metadata(m.name, dict(m.metadata))
    w.finish()
    return out.getvalue()


def _get_mutations(value: Any) -> list[tuple[str, Any]]:
    """R2237: the type confusions tried on one field (the last, "missing", removes it)."""
    out: list[tuple[str, Any]] = [("null", None)]
    if isinstance(value, bool):
        out += [("string", json.dumps(value)), ("integer", 1)]
    elif isinstance(value, int):
        out += [("string", str(value)), ("fraction", value + 0.5), ("negative", -1), ("huge", 2**64),
                ("out-of-range", 10**6)]
    elif isinstance(value, str):
        out += [("integer", 7), ("unknown", "no-such-" + value[:10])]
    elif isinstance(value, list):
        out += [("string", json.dumps(value)[:20]), ("empty", []), ("object", {})]
    elif isinstance(value, dict):
        out += [("array", []), ("empty", {})]
    return out + [("missing", _MISSING_FIELD)]


_MISSING_FIELD = object()


def _record_fields(record: dict) -> Iterator[tuple[tuple, Any]]:
    """The fields confused: every top-level field; the first element's fields of a list of objects; a pair's first."""
    for key in sorted(record):
        value = record[key]
        yield (key,), value
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for sub in sorted(value[0]):
                yield (key, 0, sub), value[0][sub]
        elif isinstance(value, list) and value and not isinstance(value[0], (dict, list)):
            yield (key, 0), value[0]


def _set_field(record: Any, path: tuple, value: Any) -> Any:
    import copy

    out = copy.deepcopy(record)
    parent = out
    for p in path[:-1]:
        parent = parent[p]
    if value is _MISSING_FIELD:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return out


def _record_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """TRACE.md R1234: the first record of every channel of the fixture trace, each field confused in turn,
    read by every command that reads events; a record its schema refuses must be refused (exit 2)."""
    from .traces.records import get_record_problem

    messages = _get_trace_messages(fx["t.mcap"])
    last = None
    seen: set[str] = set()
    k_of: list[tuple[int, str, dict]] = []
    for k, (_, channel, message) in enumerate(messages):
        if channel.topic.startswith("/"):
            continue
        record = json.loads(message.data)
        if channel.topic == "summary":
            last = str(record["steps"])
        if channel.topic not in seen:
            seen.add(channel.topic)
            k_of.append((k, channel.topic, record))
    n = 0
    for k, topic, record in k_of:
        for path, value in _record_fields(record):
            for name, bad in _get_mutations(value):
                changed = _set_field(record, path, bad)
                data = json.dumps(changed, sort_keys=True, separators=(",", ":")).encode()
                blob = rewrite_trace(fx["t.mcap"], {k: data})
                refuse = get_record_problem(changed, topic) is not None
                readers = TRACE_READERS if name in ("null", "string") else [TRACE_READERS[n % len(TRACE_READERS)]]
                n += 1
                for argv in readers:
                    yield FuzzCase("trace-records", _fill(argv, fx, t="bad.mcap", last=last or "1"),
                                   files={"bad.mcap": blob}, must_refuse=refuse,
                                   check=_mentions_rule("R1234") if refuse else None, may_change=("p.html",))


def _forged_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R029, R2227, R2229: manifests and ledgers forged to list the user's file, to lead out through links,
    to nest deep, to be huge or of the wrong types; the user's file must survive and nothing may exit 3."""
    import hashlib

    keep = hashlib.sha256(SENTINEL_BYTES).hexdigest()
    head = '{"format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "spec_version": "2.0.0", '
    manifests = {
        "lists-keep": head + f'"vectors": [{{"file": "../{SENTINEL_NAME}", "sha256": "{keep}"}}]}}',
        "lists-copy": head + f'"vectors": [{{"file": "{SENTINEL_NAME}", "sha256": "{keep}"}}]}}',
        "lists-link": head + f'"vectors": [{{"file": "link.json", "sha256": "{keep}"}}]}}',
        "lists-fifo": head + f'"vectors": [{{"file": "v.fifo", "sha256": "{keep}"}}]}}',
        "wrong-types": head + '"vectors": 5, "invalid": {"file": 1}}',
        "entry-types": head + '"vectors": [{"file": ["x"], "sha256": 1}, 7, null]}',
        "deep": head + '"vectors": ' + "[" * 100_000 + "]" * 100_000 + "}",
    }
    raws = {name: text.encode() for name, text in manifests.items()}
    raws["not-utf8"] = head.encode() + b'"vectors": [], "x": "\xff"}'
    for name, raw in raws.items():
        files = {"corpus/MANIFEST.json": raw, f"corpus/{SENTINEL_NAME}": SENTINEL_BYTES}
        specials = {"corpus/link.json": f"link:../{SENTINEL_NAME}", "corpus/v.fifo": "fifo"}
        yield FuzzCase("forged-files", ["conform", "--vectors", "corpus", "--", "true"], files=files,
                       specials=specials, must_refuse=True)
        vec = {k.replace("corpus/", "vec/"): v for k, v in files.items()}
        vspecials = {k.replace("corpus/", "vec/"): v for k, v in specials.items()}
        yield FuzzCase("forged-files", ["vectors", "build", "--out", "vec"], files=vec, specials=vspecials)
        if name in ("lists-keep", "lists-link"):  # R2229: even with --force, nothing outside the folder goes
            yield FuzzCase("forged-files", ["vectors", "build", "--out", "vec", "--force"], files=vec,
                           specials=vspecials, may_change=("vec/MANIFEST.json", f"vec/{SENTINEL_NAME}"))
    ledgers = {"deep": b"[" * 100_000 + b"\n", "long": b'{"path": "' + b"x" * (1 << 20) + b'"}\n',
               "not-utf8": b"\xff\xfe\n", "wrong-types": b'{"path": ["x"], "sha256": 5}\n{"path": null}\n5\n',
               "torn": b'{"path": "/', "nul": b"\x00" * 100}
    for name, ledger in ledgers.items():
        yield FuzzCase("forged-files", ["scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--width", "8",
                                        "--height", "4", "--out", SENTINEL_NAME], ledger=ledger, must_refuse=True)
        yield FuzzCase("forged-files", ["run", fx["s.json"], "--trace", "t.mcap"], ledger=ledger, check=_succeeded,
                       may_change=("t.mcap",))
    cache = b"[" * 100_000 + b"]" * 100_000
    yield FuzzCase("forged-files", ["experiment", "paper", "--quick", "--jobs", "1", "--out", "rep"],
                   files={"rep/tasks/00/forged.json": cache})


def _late_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R2228: every quick output given a target at which the user's file appears just before the final step."""
    for path, outs in sorted(OUTPUTS.items()):
        if path not in bases:
            continue
        for option, what in outs.items():
            ext = {"--trace": ".mcap", "--counterexample": ".mcap", "--gif": ".gif", "--gantt": ".svg",
                   "--junit": ".xml", "--json": ".json"}.get(option, ".html" if path == ("view",) else
                                                             ".png" if path == ("replay",) else ".json")
            target = "late" if what == "folder" else "late" + ext
            yield FuzzCase("late-file", _output_argv(path, bases[path], option, target), during="late-file",
                           exits=(2,))


def _signal_cases(fx: dict[str, str], bases: dict) -> Iterator[FuzzCase]:
    """R2233: a termination signal while a long write is under way, once its temporary file exists."""
    import signal as sig

    run = ["run", fx["big.json"], "--engine", "step", "--trace", "sig.mcap", "--no-progress"]
    for name in ("SIGTERM", "SIGHUP", "SIGINT"):
        num = getattr(sig, name)
        yield FuzzCase("signals", run, process={"signal": (num, ".sig.mcap.*.ostlab-tmp")}, exits=(128 + num,))
    scenario = json.loads(open(fx["big.json"], "rb").read())
    request = json.dumps({"id": 1, "type": "run", "scenario": scenario, "trace": "sig.mcap",
                          "options": {"protocol": "ccp", "keyframe_interval": 10}}).encode()
    for name in ("SIGTERM", "SIGHUP"):
        num = getattr(sig, name)
        yield FuzzCase("signals", ["serve"], stdin=request + b"\n",
                       process={"signal": (num, ".sig.mcap.*.ostlab-tmp")}, exits=(128 + num,))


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
                if not stat.S_ISREG(os.lstat(p).st_mode):
                    out[rel] = b"<special>"  # (a FIFO is never opened: that would wait for a writer)
                    continue
                with open(p, "rb") as fh:
                    out[rel] = fh.read()
            except OSError:
                continue
    return out


class _Stand:
    """R2237: a stand-in standard stream: full (ENOSPC), its reader gone (EPIPE), or endless zeros."""

    encoding, errors = "utf-8", "strict"

    def __init__(self, mode: str):
        self.mode, self.tried = mode, False
        self.buffer = self

    def write(self, data: Any) -> int:
        import errno

        self.tried = self.tried or bool(data)
        if not data:
            return 0
        if self.mode == "epipe":
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")
        raise OSError(errno.ENOSPC, "No space left on device")

    def flush(self) -> None:
        if self.tried:
            self.write(b"x")

    def read(self, n: int = -1) -> bytes:
        return b"\0" * (n if n is not None and n >= 0 else 1 << 20)

    def readline(self, n: int = -1) -> bytes:
        return self.read(n)

    def isatty(self) -> bool:
        return False

    def fileno(self) -> int:
        import io

        raise io.UnsupportedOperation("fileno")


class _StreamCli:
    """R2237: the CLI, called inside the runner's isolation with the case's standard streams swapped in."""

    def __init__(self, cli: Any, streams: dict[str, str]):
        self.cli, self.streams, self.name, self.stands = cli, streams, cli.name, []

    def main(self, *args: Any, **kwargs: Any) -> Any:
        saved = sys.stdin, sys.stdout
        for name, mode in self.streams.items():
            stand = None if mode == "closed" else _Stand(mode)
            self.stands.append(stand)
            setattr(sys, name, stand)
        try:
            return self.cli.main(*args, **kwargs)
        finally:
            sys.stdin, sys.stdout = saved


def _make_specials(folder: str, specials: dict[str, str]) -> None:
    for name, kind in specials.items():
        p = os.path.join(folder, name)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        if kind == "fifo":
            os.mkfifo(p)
        elif kind == "folder":
            os.makedirs(p, exist_ok=True)
        elif kind.startswith("link:"):
            os.symlink(kind[5:], p)


@contextlib.contextmanager
def _late_files(made: list[str], folder: str) -> Iterator[None]:
    """R2228: a user's file appears at every output in ``folder`` just before ostlab's final step puts it there."""
    from . import outputs

    commit = outputs._commit
    top = os.path.realpath(folder)

    def late(tmp: str, real: str, force: bool, shown: str) -> str:
        if os.path.commonpath([top, os.path.realpath(real)]) == top and not os.path.lexists(real):
            with open(real, "wb") as fh:
                fh.write(LATE_BYTES)
            made.append(real)
        return commit(tmp, real, force, shown)

    outputs._commit = late
    try:
        yield
    finally:
        outputs._commit = commit


LATE_BYTES = b"the user's file, made while ostlab wrote\n"


@contextlib.contextmanager
def _case_ledger(ledger: bytes | None) -> Iterator[None]:
    """R2237: the case runs with this ledger (R2205); the campaign's own comes back afterwards."""
    if ledger is None:
        yield
        return
    from .outputs import get_ledger_path

    path = get_ledger_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    old = path.read_bytes() if path.is_file() else None
    path.write_bytes(ledger)
    try:
        yield
    finally:
        if old is None:
            path.unlink(missing_ok=True)
        else:
            path.write_bytes(old)


class _ProcessResult:
    """What a real-process case gave (the attributes of click's Result that run_case reads)."""

    def __init__(self, code: int, stdout: bytes, stderr: bytes):
        self.exit_code, self.exception = code, None
        self.stdout = stdout.decode("utf-8", "replace")
        self.stderr = stderr.decode("utf-8", "replace")


def _prepare_child(closes: list[int]) -> None:
    """In the case's process before it starts: the descriptors the case closes closed, and SIGHUP at its
    default (a campaign started under ``nohup`` would else hand its ignored SIGHUP on, which R2233 keeps
    ignored, and the signals class would judge the wrong thing)."""
    for fd in closes:
        os.close(fd)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _run_process(case: FuzzCase, folder: str, seconds: float) -> _ProcessResult | None:
    """R2237: run the case as ``python -c 'ostlab main' ARGS`` with real descriptors; None when it hung."""
    import glob
    import subprocess
    import time

    spec = case.process or {}
    closes: list[int] = []
    opened: list[Any] = []
    stdout: Any = subprocess.PIPE
    stdin: Any = subprocess.PIPE if case.stdin is not None else subprocess.DEVNULL
    if spec.get("stdout") == "full":
        stdout = open("/dev/full", "wb")
        opened.append(stdout)
    elif spec.get("stdout") == "closed":
        closes.append(1)
    elif spec.get("stdout") == "epipe":
        r, w = os.pipe()
        os.close(r)
        stdout = w
    if spec.get("stdin") == "closed":
        closes.append(0)
        stdin = subprocess.DEVNULL
    elif spec.get("stdin") == "zero":
        stdin = open("/dev/zero", "rb")
        opened.append(stdin)
    code = SUBPROCESS_PRELUDE + "\nfrom ostlab.cli import main\nmain()\n"
    env = dict(os.environ, OSTLAB_PROGRESS="0")
    proc = subprocess.Popen([sys.executable, "-c", code, *case.argv], cwd=folder, stdin=stdin, stdout=stdout,
                            stderr=subprocess.PIPE, env=env, start_new_session=True,
                            preexec_fn=functools.partial(_prepare_child, closes))
    if isinstance(stdout, int) and stdout != subprocess.PIPE:
        with contextlib.suppress(OSError):
            os.close(stdout)
    for fh in opened:
        fh.close()
    deadline = time.monotonic() + seconds
    try:
        if spec.get("signal"):
            num, pattern = spec["signal"]
            if case.stdin is not None:
                proc.stdin.write(case.stdin)
                proc.stdin.flush()
            while not glob.glob(os.path.join(folder, pattern)) and proc.poll() is None:
                if time.monotonic() > deadline:
                    raise subprocess.TimeoutExpired(case.argv, seconds)
                time.sleep(0.005)
            if proc.poll() is None:
                proc.send_signal(num)
            out, err = proc.communicate(timeout=max(0.1, deadline - time.monotonic()))
        else:
            out, err = proc.communicate(case.stdin, timeout=seconds)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.communicate()
        return None
    return _ProcessResult(proc.returncode, out or b"", err or b"")


def run_case(case: FuzzCase, seconds: float = CASE_SECONDS) -> dict:
    """R2222, R2237: run one case in a fresh folder; its exit status and any failure (exit 3, hang, lost file,
    a temporary file left, the user's late file lost, ...)."""
    from click.testing import CliRunner

    from .cli import cli

    folder = tempfile.mkdtemp(prefix="ostlab-fuzz-case-")
    here = os.getcwd()
    made: list[str] = []
    try:
        with open(os.path.join(folder, SENTINEL_NAME), "wb") as fh:
            fh.write(SENTINEL_BYTES)
        for name, data in case.files.items():
            p = os.path.join(folder, name)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(p, "wb") as fh:
                fh.write(data() if callable(data) else data)  # (a large file is made only when its case runs)
        _make_specials(folder, case.specials)
        before = _snapshot(folder)
        failure = None
        code = None
        with _case_ledger(case.ledger):
            if case.process is not None:
                result = _run_process(case, folder, seconds)
                if result is None:
                    failure = f"hang: no end within {seconds:g} s"
            else:
                os.chdir(folder)
                runner = CliRunner()
                target = _StreamCli(cli, case.streams) if case.streams else cli
                try:
                    with _time_limit(seconds), (_late_files(made, folder) if case.during == "late-file"
                                                else contextlib.nullcontext()):
                        result = runner.invoke(target, case.argv, input=case.stdin, catch_exceptions=True,
                                               prog_name="ostlab")
                    if case.streams and target.stands:
                        result.stdout_tried = any(s is not None and s.tried for s in target.stands)
                except _Hang:
                    failure = f"hang: no answer within {seconds:g} s"
                    result = None
                finally:
                    os.chdir(here)
        if result is not None:
            code = result.exit_code
            err = result.stderr
            lines = [ln for ln in err.splitlines() if ln.strip() and "%|" not in ln]
            if result.exception is not None and not isinstance(result.exception, SystemExit):
                failure = f"exception past the CLI: {type(result.exception).__name__}: {result.exception}"[:300]
            elif code == 3:
                failure = "exit 3: " + " ".join(err.split())[:240]
            elif "Traceback (most recent call last)" in err + result.stdout:
                failure = "a traceback was printed"
            elif code == 2 and len([ln for ln in lines if ln.startswith("ostlab: error")]) != 1:
                failure = "exit 2 without exactly one 'ostlab: error:' line: " + " ".join(err.split())[:200]
            elif code == 2 and len(lines) != 1:
                failure = f"exit 2 with a {len(lines)}-line message (R2236): " + " | ".join(lines)[:200]
            elif case.must_refuse and code != 2:
                failure = f"exit {code}, where the input must be refused with exit 2"
            elif case.exits and code not in case.exits:
                failure = f"exit {code}, where it must be {' or '.join(map(str, case.exits))}"
            elif case.check is not None:
                failure = case.check(result)
        after = _snapshot(folder)
        lost = [name for name, data in before.items() if name not in case.may_change and after.get(name) != data]
        lost += [os.path.relpath(p, folder) for p in made if _read_or_none(p) != LATE_BYTES]
        left = sorted(name for name in after if name.endswith((".ostlab-tmp", ".ostlab-rm", ".old")))
        if lost and failure is None:
            failure = "lost data: " + ", ".join(sorted(lost)[:3]) + " changed or removed"
        if left and failure is None:
            failure = "temporary files left: " + ", ".join(left[:3])
        return {"kind": case.kind, "argv": case.argv, "exit": code, "failure": failure, "lost": bool(lost)}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _read_or_none(path: str) -> bytes | None:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return None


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
