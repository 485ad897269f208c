"""The project's own mutation campaign on the Python side (SPEC.md chapter 26, R2601-R2608).

``ostlab bench mutation --python`` plants one small bug at a time in ostlab's own source and runs
the tests that execute the mutated function; a mutant is *killed* when one of them fails.

- R2601: the packages and their files; R2602: the mutation operators and each mutant's id;
- R2603: no file is edited: the mutant's module is compiled from a mutated syntax tree and put in
  place by an import hook (``ostlab/_pymutation_hook.py``) in pytest's process and in every Python
  process a test starts; a probe run of the suite records which test runs which function;
- R2604: outcomes (killed, timeout, survived, uncovered, equivalent, error); R2605: the seeded, stratified
  sample; R2606: the reviewed list of equivalent mutants; R2607: the score per package with its
  Wilson interval; R2608: the control run that re-runs every killing test unmutated.
"""

from __future__ import annotations

import ast
import hashlib
import json
import marshal
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from . import _pymutation_hook as hook
from .spec.errors import InputError

__all__ = ["ROOT", "PACKAGES", "OPERATORS", "EQUIVALENTS_FILE", "Mutant", "MutantResult", "Campaign",
           "get_package_files", "compute_mutants", "compute_mutant_code", "select_mutants",
           "load_equivalents", "run_probe", "get_covering_tests", "run_mutant", "run_campaign",
           "compute_wilson_interval", "compute_package_scores"]

#: the checkout ostlab runs from (the folders of pyproject's package-dir)
ROOT = Path(__file__).resolve().parent.parent

#: R2601: each package of the campaign and its files (globs relative to the root; ``!`` excludes)
PACKAGES: dict[str, tuple[str, ...]] = {
    "spec": ("spec/*.py", "!spec/jsontext.py"),
    "jsontext": ("spec/jsontext.py",),
    "refimpl": ("refimpl/*.py", "refimpl/baselines/*.py"),
    "fast": ("refimpl/fast/*.py",),
    "traces": ("traces/*.py",),
    "properties": ("properties/*.py",),
    "harness": ("ostlab/harness/*.py",),
    "experiments": ("ostlab/experiments/*.py",),
    "outputs": ("ostlab/outputs.py",),
}

#: R2602: the operators (the strata of R2605's sample)
OPERATORS = ("arith", "bool", "call", "cmp", "const", "delete", "negate", "return")

#: R2606: the reviewed list of equivalent mutants, each with its argument
EQUIVALENTS_FILE = ROOT / "tests" / "data" / "mutants-python-equivalent.json"
EQUIVALENTS_FORMAT = "ostlab-pymutants-equivalent/1"
PROBE_FORMAT = "ostlab-pymutation-probe/1"

_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq, ast.In: ast.NotIn, ast.NotIn: ast.In, ast.Is: ast.IsNot, ast.IsNot: ast.Is}
_ARITH = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Mult,
          ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult, ast.LShift: ast.RShift, ast.RShift: ast.LShift,
          ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd, ast.BitXor: ast.BitAnd}
_CALLS = {"min": "max", "max": "min", "any": "all", "all": "any"}


@dataclass(frozen=True)
class Mutant:
    """R2602: one planted bug: ``FILE:SCOPE:OPERATOR#K`` (the K-th site of the operator in SCOPE)."""

    id: str
    package: str
    file: str
    scope: str
    operator: str
    line: int
    change: str  # "original -> mutated", the source text of the node


@dataclass
class MutantResult:
    """R2604: what the covering tests said of one mutant."""

    id: str
    package: str
    outcome: str  # killed | timeout | survived | uncovered | equivalent | error
    tests: int = 0
    seconds: float = 0.0
    killer: str | None = None
    note: str | None = None
    equivalent: str | None = None  # R2606: the argument, when listed

    def to_json(self) -> dict:
        return asdict(self)


# --- R2601: the files ---------------------------------------------------------------------------

def get_package_files(root: Path = ROOT, packages: dict | None = None) -> dict[str, list[str]]:
    """R2601: each package's files (paths relative to the root, sorted); a package may be empty."""
    out = {}
    for name, globs in (PACKAGES if packages is None else packages).items():
        chosen: set[str] = set()
        for g in globs:
            found = {p.relative_to(root).as_posix() for p in root.glob(g.lstrip("!")) if p.is_file()}
            chosen = chosen - found if g.startswith("!") else chosen | found
        out[name] = sorted(chosen)
    return out


# --- R2602: the operators -----------------------------------------------------------------------

def _is_docstring(stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _is_skipped_block(stmt) -> bool:
    """``__all__``, ``if TYPE_CHECKING:`` and ``if __name__ == "__main__":`` are not mutated."""
    if isinstance(stmt, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
        targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
        return any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets)
    if isinstance(stmt, ast.If):
        t = stmt.test
        if isinstance(t, ast.Name) and t.id == "TYPE_CHECKING":
            return True
        if isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING":
            return True
        return isinstance(t, ast.Compare) and isinstance(t.left, ast.Name) and t.left.id == "__name__"
    return False


def _iter_nodes(tree: ast.Module) -> Iterator[tuple[str, ast.AST, ast.AST | None, str | None, int | None]]:
    """Every mutable node with its scope key (R2603's probe keys), parent, field and index, in order."""
    def body(stmts, parent, fname, prefix, cover):
        for i, s in enumerate(stmts):
            if (i == 0 and _is_docstring(s)) or _is_skipped_block(s):
                continue
            yield from visit(s, parent, fname, i, prefix, cover)

    def visit(node, parent, fname, idx, prefix, cover):
        if isinstance(node, ast.JoinedStr):
            return
        yield cover, node, parent, fname, idx
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            name = prefix + node.name
            for i, d in enumerate(node.decorator_list):
                yield from visit(d, node, "decorator_list", i, prefix, cover)
            for i, d in enumerate(node.args.defaults):
                yield from visit(d, node.args, "defaults", i, prefix, cover)
            for i, d in enumerate(node.args.kw_defaults):
                if d is not None:
                    yield from visit(d, node.args, "kw_defaults", i, prefix, cover)
            yield from body(node.body, node, "body", f"{name}.<locals>.", name)
            return
        if isinstance(node, ast.ClassDef):
            for fname2 in ("decorator_list", "bases"):
                for i, d in enumerate(getattr(node, fname2)):
                    yield from visit(d, node, fname2, i, prefix, cover)
            yield from body(node.body, node, "body", f"{prefix}{node.name}.", cover)
            return
        for fname2, value in ast.iter_fields(node):
            if fname2 in ("annotation", "returns", "type_comment"):
                continue
            if isinstance(value, list):
                if value and isinstance(value[0], ast.stmt):
                    yield from body(value, node, fname2, prefix, cover)
                else:
                    for i, c in enumerate(value):
                        if isinstance(c, ast.AST):
                            yield from visit(c, node, fname2, i, prefix, cover)
            elif isinstance(value, ast.AST):
                yield from visit(value, node, fname2, None, prefix, cover)

    yield from body(tree.body, tree, "body", "", hook.MODULE_KEY)


def _replace(parent, fname, idx, new):
    old = getattr(parent, fname) if idx is None else getattr(parent, fname)[idx]
    if idx is None:
        setattr(parent, fname, new)
    else:
        getattr(parent, fname)[idx] = new
    return old


def _is_stringish(node) -> bool:
    return isinstance(node, ast.JoinedStr) or (isinstance(node, ast.Constant) and isinstance(node.value, (str, bytes)))


def _iter_sites(tree: ast.Module):
    """R2602: ``(scope, operator, line, shown node, apply)`` for every site; ``apply()`` mutates the
    tree in place and returns the node to show and a function that undoes the mutation."""
    for cover, node, parent, fname, idx in _iter_nodes(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in _CMP:
                    def apply(node=node, i=i):
                        old = node.ops[i]
                        node.ops[i] = _CMP[type(old)]()
                        return node, lambda: node.ops.__setitem__(i, old)
                    yield cover, "cmp", line, node, apply
        elif isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in _ARITH:
            left = node.left if isinstance(node, ast.BinOp) else node.target
            right = node.right if isinstance(node, ast.BinOp) else node.value
            if not (_is_stringish(left) or _is_stringish(right)):
                def apply(node=node):
                    old = node.op
                    node.op = _ARITH[type(old)]()
                    return node, lambda: setattr(node, "op", old)
                yield cover, "arith", line, node, apply
        elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
            def apply(node=node):
                node.value = not node.value
                return node, lambda: setattr(node, "value", not node.value)
            yield cover, "bool", line, node, apply
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and parent is not None:
            for delta in (1, -1):
                def apply(node=node, delta=delta):
                    old = node.value
                    node.value = old + delta
                    return node, lambda: setattr(node, "value", old)
                yield cover, "const", line, node, apply
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            def apply(node=node, parent=parent, fname=fname, idx=idx):
                _replace(parent, fname, idx, node.operand)
                return node.operand, lambda: _replace(parent, fname, idx, node)
            yield cover, "bool", line, node, apply
        elif isinstance(node, ast.BoolOp):
            def apply(node=node):
                old = node.op
                node.op = ast.Or() if isinstance(old, ast.And) else ast.And()
                return node, lambda: setattr(node, "op", old)
            yield cover, "bool", line, node, apply
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _CALLS:
            def apply(node=node):
                old = node.func
                node.func = ast.copy_location(ast.Name(_CALLS[old.id], ast.Load()), old)
                return node, lambda: setattr(node, "func", old)
            yield cover, "call", line, node, apply
        if isinstance(node, (ast.If, ast.While, ast.IfExp)):
            def apply(node=node):
                old = node.test
                node.test = ast.copy_location(ast.UnaryOp(ast.Not(), old), old)
                return node.test, lambda: setattr(node, "test", old)
            yield cover, "negate", line, node.test, apply
        if isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            def apply(node=node):
                old = node.value
                node.value = ast.copy_location(ast.Constant(None), old)
                return node, lambda: setattr(node, "value", old)
            yield cover, "return", line, node, apply
        if isinstance(node, ast.stmt) and idx is not None and (
                (isinstance(node, ast.Expr) and isinstance(node.value, (ast.Call, ast.Await)))
                or isinstance(node, (ast.AugAssign, ast.Raise, ast.Continue, ast.Break))
                or (isinstance(node, ast.Assign) and all(isinstance(t, (ast.Attribute, ast.Subscript)) for t in node.targets))):
            def apply(node=node, parent=parent, fname=fname, idx=idx):
                new = ast.copy_location(ast.Pass(), node)
                _replace(parent, fname, idx, new)
                return new, lambda: _replace(parent, fname, idx, node)
            yield cover, "delete", line, node, apply


def _short(node) -> str:
    text = " ".join(ast.unparse(node).split())
    return text if len(text) <= 70 else text[:67] + "..."


def _parse(root: Path, rel: str) -> tuple[str, ast.Module]:
    path = root / rel
    try:
        src = path.read_text(encoding="utf-8")
        return src, ast.parse(src, str(path))
    except (OSError, SyntaxError, ValueError) as err:
        raise InputError(f"cannot parse: {err}", source=str(path)) from None


def compute_mutants(root: Path = ROOT, packages: dict | None = None) -> dict[str, list[Mutant]]:
    """R2602: every mutant of every package, in file and source order."""
    out: dict[str, list[Mutant]] = {}
    for pkg, files in get_package_files(root, packages).items():
        found: list[Mutant] = []
        for rel in files:
            _, tree = _parse(root, rel)
            counts: dict[tuple[str, str], int] = {}
            for scope, op, line, shown, apply in list(_iter_sites(tree)):
                k = counts.get((scope, op), 0)
                counts[(scope, op)] = k + 1
                before = _short(shown)
                node, undo = apply()
                after = _short(node)
                undo()
                found.append(Mutant(f"{rel}:{scope}:{op}#{k}", pkg, rel, scope, op, line, f"{before} -> {after}"))
        out[pkg] = found
    return out


def _nth_site(tree, scope, op, k):
    n = 0
    for s, o, line, shown, apply in _iter_sites(tree):
        if s == scope and o == op:
            if n == k:
                return shown, apply
            n += 1
    raise InputError(f"no site {op}#{k} in {scope} (the code moved: enumerate again)", field="mutant")


def compute_mutant_code(root: Path, mutant: Mutant):
    """R2603: the code object of the mutant's module: its tree with the one site mutated."""
    _, tree = _parse(root, mutant.file)
    _nth_site(tree, mutant.scope, mutant.operator, int(mutant.id.rsplit("#", 1)[1]))[1]()
    ast.fix_missing_locations(tree)
    return compile(tree, str(root / mutant.file), "exec", dont_inherit=True)


# --- R2605: the sample --------------------------------------------------------------------------

def select_mutants(mutants: dict[str, list[Mutant]], *, seed: int, per_package: int,
                   packages: list[str] | None = None) -> list[Mutant]:
    """R2605: per package, ``per_package`` mutants drawn without replacement, round-robin over the
    operators in name order, each operator's mutants in an order shuffled by a generator seeded with
    (seed, crc32 of the package's name)."""
    import numpy as np

    if per_package < 1:
        raise InputError("must be at least 1", field="--per-package")
    chosen: list[Mutant] = []
    for pkg in packages if packages is not None else list(mutants):
        if pkg not in mutants:
            raise InputError(f"unknown package {pkg!r}; known: {', '.join(mutants)}", field="--package")
        rng = np.random.Generator(np.random.PCG64([seed, zlib.crc32(pkg.encode())]))
        strata = []
        for op in OPERATORS:
            group = sorted((m for m in mutants[pkg] if m.operator == op), key=lambda m: m.id)
            strata.append([group[i] for i in rng.permutation(len(group))])
        picked: list[Mutant] = []
        while len(picked) < per_package and any(strata):
            for s in strata:
                if s and len(picked) < per_package:
                    picked.append(s.pop(0))
        chosen += sorted(picked, key=lambda m: m.id)
    return chosen


# --- R2606: the equivalent mutants --------------------------------------------------------------

def load_equivalents(path: Path = EQUIVALENTS_FILE) -> dict[str, dict]:
    """R2606: the reviewed list: id -> {change, argument}; malformed is bad input naming the field."""
    src = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as err:
        raise InputError(f"cannot read the equivalent mutants: {err}", source=src) from None
    if not isinstance(doc, dict) or doc.get("format") != EQUIVALENTS_FORMAT:
        raise InputError(f"format: must be {EQUIVALENTS_FORMAT!r}", source=src)
    out = {}
    for k, e in enumerate(doc.get("mutants", [])):
        if not isinstance(e, dict) or set(e) != {"id", "change", "argument"} or not all(
                isinstance(e[f], str) and e[f].strip() for f in e):
            raise InputError("must have exactly the non-empty strings id, change, argument", source=src,
                             field=f"mutants[{k}]")
        if e["id"] in out:
            raise InputError(f"{e['id']!r} repeats", source=src, field=f"mutants[{k}].id")
        out[e["id"]] = e
    return out


# --- R2603: the probe run and the mutant runs ---------------------------------------------------

_SITE = """import importlib.util as _u, sys as _s
_spec = _u.spec_from_file_location("_ostlab_mutpy_hook", {hook!r})
_m = _u.module_from_spec(_spec)
_s.modules["_ostlab_mutpy_hook"] = _m
_spec.loader.exec_module(_m)
_m.install()
"""

_PLUGIN = """import pytest
import _ostlab_mutpy_hook as _h


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _h.start_test(item.nodeid)
    try:
        return (yield)
    finally:
        _h.finish_test(item.nodeid)


def pytest_runtest_logreport(report):
    _h.record_report(report.nodeid, report.when, report.passed, report.failed)


def pytest_sessionfinish(session, exitstatus):
    _h.write_probe()
"""


def _hook_dir() -> str:
    d = tempfile.mkdtemp(prefix="ostlab-mutpy-")
    Path(d, "sitecustomize.py").write_text(_SITE.format(hook=hook.__file__), encoding="utf-8")
    Path(d, "_ostlab_mutpy_plugin.py").write_text(_PLUGIN, encoding="utf-8")
    return d


def _env(hook_dir: str | None, extra: dict, pythonpath: list[str]) -> dict:
    """The suite's environment: the user's, with the hook folder first on ``PYTHONPATH`` (none for
    unmutated runs); the campaign's own progress bar (R2215) and the hook's variables are not the suite's."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OSTLAB_MUTPY_") and k != "OSTLAB_PROGRESS"}
    path = [*filter(None, [hook_dir]), *pythonpath, *filter(None, [env.get("PYTHONPATH")])]
    if path:
        env["PYTHONPATH"] = os.pathsep.join(path)
    env.update(extra)
    return env


def _cache_path(key: str) -> Path:
    root = os.environ.get("OSTLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "ostlab")
    return Path(root) / f"pymutation-probe-{key[:32]}.json"


def _probe_key(root: Path, files: list[str], test_args: list[str], test_dir: str) -> str:
    h = hashlib.sha256(PROBE_FORMAT.encode())
    h.update(Path(hook.__file__).read_bytes())
    h.update(json.dumps(test_args).encode())
    tests = sorted(p.relative_to(root).as_posix() for p in (root / test_dir).rglob("*") if p.is_file()
                   and p.suffix in (".py", ".json", ".toml", ".cfg", ".ini")) if (root / test_dir).is_dir() else []
    for rel in sorted(set(files)) + tests:
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes())
    return h.hexdigest()


def run_probe(root: Path, files: list[str], *, test_args: list[str], prefixes: tuple[str, ...],
              pythonpath: list[str] = (), test_dir: str = "tests", reuse: bool = True, stale: bool = False,
              log: Callable[[str], None] = lambda s: None) -> dict:
    """R2603: run the tests once, unmutated, recording per test the functions of ``files`` it runs
    (in its own process and in every Python process it starts), its time, and whether it passed.

    The record is cached under a digest of the files, the tests folder and the arguments; with
    ``stale`` the newest cached record is used even when they changed since (said on the log)."""
    key = _probe_key(root, files, test_args, test_dir)
    cache = _cache_path(key)
    if stale and not cache.exists():
        older = sorted(cache.parent.glob("pymutation-probe-*.json"), key=lambda p: p.stat().st_mtime)
        if older:
            log(f"probe: using the stale record {older[-1]} (files or tests changed since)")
            data = json.loads(older[-1].read_text(encoding="utf-8"))
            return {t: r for t, r in data["tests"].items() if (root / t.split("::", 1)[0]).exists()}
    if reuse:
        try:
            data = json.loads(cache.read_text(encoding="utf-8"))
            if data.get("format") == PROBE_FORMAT and data.get("key") == key:
                log(f"probe: reusing {cache}")
                return data["tests"]
        except (OSError, ValueError, AttributeError):
            pass
    hook_dir = _hook_dir()
    out = tempfile.mkdtemp(prefix="ostlab-mutpy-probe-")
    try:
        plan = Path(out, "plan.json")
        plan.write_text(json.dumps({"files": {str(root / f): f for f in files}, "out": out,
                                    "packages": list(prefixes)}), encoding="utf-8")
        env = _env(hook_dir, {hook._PROBE_ENV: str(plan)}, list(pythonpath))
        argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "_ostlab_mutpy_plugin", *test_args]
        log("probe: running the tests once, unmutated, to learn which test runs which function")
        proc = subprocess.run(argv, cwd=root, env=env, stdout=sys.stderr, stderr=sys.stderr, stdin=subprocess.DEVNULL)
        main = Path(out, "main.json")
        if not main.exists():
            raise InputError(f"the probe run of the tests wrote no record (pytest exit {proc.returncode})",
                             field="bench mutation --python")
        tests = {t: {"keys": set(r["keys"]), "duration": r["duration"], "passed": r["passed"]}
                 for t, r in json.loads(main.read_text(encoding="utf-8")).items()}
        for child in sorted(Path(out).glob("child-*.jsonl")):
            for line in child.read_text(encoding="utf-8").splitlines():
                try:
                    t, k = json.loads(line)
                except ValueError:
                    continue  # a child killed mid-line
                if t in tests:
                    tests[t]["keys"].add(k)
    finally:
        shutil.rmtree(out, ignore_errors=True)
        shutil.rmtree(hook_dir, ignore_errors=True)
    tests = {t: {**r, "keys": sorted(r["keys"])} for t, r in sorted(tests.items())}
    try:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"format": PROBE_FORMAT, "key": key, "tests": tests}, sort_keys=True), encoding="utf-8")
        os.replace(tmp, cache)
    except OSError:
        pass  # no cache: the next campaign probes again
    return tests


def get_covering_tests(probe: dict, mutant: Mutant) -> list[str]:
    """R2603: the tests that passed unmutated and ran the mutant's function (for a mutant outside
    any function: any function of its file), quickest first."""
    if mutant.scope == hook.MODULE_KEY:
        prefix = f"{mutant.file}:"
        hit = lambda keys: any(k.startswith(prefix) for k in keys)  # noqa: E731
    else:
        want = f"{mutant.file}:{mutant.scope}"
        inner = want + ".<locals>."
        hit = lambda keys: any(k == want or k.startswith(inner) for k in keys)  # noqa: E731
    tests = [(r["duration"], t) for t, r in probe.items() if r["passed"] and hit(r["keys"])]
    return [t for _, t in sorted(tests)]


#: how often a mutant's test process is looked at (its end, its time, its memory)
_WATCH_SECONDS = 0.5


def get_resident_bytes(pid: int) -> int:
    """The resident memory of process ``pid`` now (0 where the system does not say)."""
    try:
        with open(f"/proc/{pid}/statm", "rb") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def get_default_memory_cap() -> int | None:
    """The most a mutant's test process may hold: half this machine's memory (None where unknown), so a
    mutant that allocates without end is stopped (outcome ``error``) before the OOM killer picks a victim."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):
        return None


def _timeout(probe: dict, tests: list[str], factor: float, floor: float) -> float:
    return floor + factor * sum(probe[t]["duration"] for t in tests)


def get_killer(out: str) -> str | None:
    """R2604: the first failing test of pytest's ``-rf`` summary (``FAILED <node id> - <reason>``): the node
    id whole, spaces in its parameter ids included (``test_x[2-2 closed message(s)]``)."""
    for line in out.splitlines():
        if line.startswith("FAILED "):
            rest = line[len("FAILED "):]
            return rest.split(" - ", 1)[0].rstrip()
    return None


def run_mutant(root: Path, mutant: Mutant, probe: dict, *, prefixes: tuple[str, ...], hook_dir: str,
               pythonpath: list[str] = (), timeout_factor: float = 10.0, timeout_floor: float = 60.0,
               equivalent: dict | None = None, max_memory: int | None = None) -> MutantResult:
    """R2604: run the mutant's covering tests (stopping at the first failure) with the mutant in place; a test
    process holding more than ``max_memory`` bytes (default :func:`get_default_memory_cap`) is stopped."""
    argument = equivalent["argument"] if equivalent else None
    tests = get_covering_tests(probe, mutant)
    if not tests:
        return MutantResult(mutant.id, mutant.package, "equivalent" if argument else "uncovered",
                            note="no test runs this code", equivalent=argument)
    work = tempfile.mkdtemp(prefix="ostlab-mutpy-run-")
    try:
        code = compute_mutant_code(root, mutant)
        plan = Path(work, "mutant.json")
        planted = Path(work, "planted")
        plan.write_text(json.dumps({"file": str(root / mutant.file), "code": marshal.dumps(code).hex(),
                                    "packages": list(prefixes), "planted": str(planted)}), encoding="utf-8")
        args = Path(work, "tests.txt")
        args.write_text("\n".join(tests) + "\n", encoding="utf-8")
        env = _env(hook_dir, {hook._MUTANT_ENV: str(plan)}, list(pythonpath))
        limit = _timeout(probe, tests, timeout_factor, timeout_floor)
        argv = [sys.executable, "-m", "pytest", "-x", "-q", "-rf", "-p", "no:cacheprovider", f"@{args}"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, text=True, errors="replace")
        cap = get_default_memory_cap() if max_memory is None else max_memory
        while True:  # (a retried communicate loses no output)
            left = t0 + limit - time.perf_counter()
            try:
                out, _ = proc.communicate(timeout=max(0.01, min(_WATCH_SECONDS, left)))
                break
            except subprocess.TimeoutExpired:
                resident = get_resident_bytes(proc.pid)
                if left > _WATCH_SECONDS and (cap is None or resident <= cap):
                    continue
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
                if left > _WATCH_SECONDS:  # a mutant that eats the machine is stopped before the OOM killer acts
                    return MutantResult(mutant.id, mutant.package, "error", len(tests), time.perf_counter() - t0,
                                        note=f"stopped: the tests' process held {resident / 2**20:.0f} MiB, over "
                                             f"the cap of {cap / 2**20:.0f} MiB (no test failed)", equivalent=argument)
                return MutantResult(mutant.id, mutant.package, "timeout", len(tests), time.perf_counter() - t0,
                                    note=f"no end within {limit:.0f} s ({timeout_factor:g}x the covering tests' "
                                         f"{limit - timeout_floor:.1f} s + {timeout_floor:g} s)", equivalent=argument)
        seconds = time.perf_counter() - t0
        was_planted = planted.exists()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rc = proc.returncode
    killer = get_killer(out)
    if not was_planted:
        outcome, note = "error", f"the mutant was never imported (pytest exit {rc})"
    elif rc == 0:
        outcome, note = ("equivalent", "survived, as argued") if argument else ("survived", None)
    elif rc in (1, 2, 3):
        outcome = "killed"
        note = None if rc == 1 else f"pytest exit {rc}: " + (out.strip().splitlines() or ["?"])[-1][:200]
        if killer is None and rc != 1:
            killer = "(collection)"
    elif rc == 4 and _collects_unmutated(root, tests, pythonpath):  # a test module no longer imports
        outcome, killer = "killed", "(collection)"
        note = "pytest exit 4 under the mutant; the tests collect unmutated"
    else:
        outcome, note = "error", f"pytest exit {rc}: " + (out.strip().splitlines() or ["?"])[-1][:200]
    return MutantResult(mutant.id, mutant.package, outcome, len(tests), seconds, killer, note, argument)


def _collects_unmutated(root: Path, tests: list[str], pythonpath) -> bool:
    """R2604: whether the covering tests are all found without the mutant (then exit 4 was the mutant's)."""
    work = tempfile.mkdtemp(prefix="ostlab-mutpy-collect-")
    try:
        args = Path(work, "tests.txt")
        args.write_text("\n".join(tests) + "\n", encoding="utf-8")
        env = _env(None, {}, list(pythonpath))
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "--collect-only", "-p", "no:cacheprovider", f"@{args}"],
                              cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              stdin=subprocess.DEVNULL)
        return proc.returncode == 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run_control(root: Path, results: list[MutantResult], *, pythonpath: list[str] = ()) -> list[str]:
    """R2608: re-run every killing test unmutated, each alone; the ones that fail (flaky, or failing
    alone) make their kills unsure."""
    killers = sorted({r.killer for r in results if r.outcome == "killed" and r.killer and r.killer != "(collection)"})
    bad = []
    env = _env(None, {}, list(pythonpath))
    for t in killers:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", t], cwd=root, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
        if proc.returncode != 0:
            bad.append(t)
    return bad


@dataclass
class Campaign:
    """R2607: a campaign's sample, its results and the control run's verdict."""

    seed: int
    per_package: int
    results: list[MutantResult]
    mutants: list[Mutant]
    totals: dict[str, int]  # package -> how many mutants it has in all
    stale_equivalents: list[str] = field(default_factory=list)
    unsure_killers: list[str] = field(default_factory=list)
    tests_failing_unmutated: list[str] = field(default_factory=list)


def run_campaign(*, seed: int = 0, per_package: int = 20, packages: list[str] | None = None,
                 root: Path = ROOT, package_files: dict | None = None, test_args: list[str] = ("tests",),
                 prefixes: tuple[str, ...] = ("ostlab",), pythonpath: list[str] = (),
                 equivalents: dict | None = None, mutant_ids: list[str] | None = None, jobs: int = 1, control: bool = True, reuse_probe: bool = True,
                 timeout_factor: float = 10.0, timeout_floor: float = 60.0, stale_probe: bool = False,
                 progress: Callable[[MutantResult], None] | None = None,
                 log: Callable[[str], None] = lambda s: None) -> Campaign:
    """R2601-R2608: sample, probe, run every sampled mutant, control; results in the sample's order.

    ``mutant_ids`` (``--mutant``) replaces the sample with the mutants named."""
    if jobs < 1:
        raise InputError("must be at least 1", field="--jobs")
    allm = compute_mutants(root, package_files)
    if mutant_ids:
        known = {m.id: m for ms in allm.values() for m in ms}
        missing = [i for i in mutant_ids if i not in known]
        if missing:
            raise InputError(f"no such mutant {missing[0]!r} (the code moved? `--list` shows the sample)", field="--mutant")
        sample = [known[i] for i in dict.fromkeys(mutant_ids)]
    else:
        sample = select_mutants(allm, seed=seed, per_package=per_package, packages=packages)
    equivalents = load_equivalents() if equivalents is None else equivalents
    by_id = {m.id: m for ms in allm.values() for m in ms}
    stale = sorted(i for i, e in equivalents.items() if i not in by_id or by_id[i].change != e["change"])
    files = sorted({f for fs in get_package_files(root, package_files).values() for f in fs})
    probe = run_probe(root, files, test_args=list(test_args), prefixes=tuple(prefixes), pythonpath=list(pythonpath),
                      reuse=reuse_probe, stale=stale_probe, log=log)
    hook_dir = _hook_dir()
    try:
        def one(m: Mutant) -> MutantResult:
            e = equivalents.get(m.id)
            if e is not None and e["change"] != m.change:
                e = None
            r = run_mutant(root, m, probe, prefixes=tuple(prefixes), hook_dir=hook_dir, pythonpath=list(pythonpath),
                           timeout_factor=timeout_factor, timeout_floor=timeout_floor, equivalent=e)
            if progress:
                progress(r)
            return r
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(one, sample))
    finally:
        shutil.rmtree(hook_dir, ignore_errors=True)
    unsure = run_control(root, results, pythonpath=list(pythonpath)) if control else []
    return Campaign(seed, per_package, results, sample, {p: len(ms) for p, ms in allm.items()}, stale, unsure,
                    sorted(t for t, r in probe.items() if not r["passed"]))


# --- R2607: the scores --------------------------------------------------------------------------

def compute_wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float] | None:
    """R2607: the Wilson score interval of a proportion k/n (95% by default); None when n is 0."""
    if n == 0:
        return None
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def compute_package_scores(campaign: Campaign) -> list[dict]:
    """R2607: per package and overall: counts by outcome, the score killed / (mutants - equivalent)
    where a timeout counts as killed and an equivalent mutant that was killed is an error of its
    argument (counted killed, and listed), and the score's Wilson interval."""
    unsure = set(campaign.unsure_killers)
    rows = []
    order = list(dict.fromkeys(m.package for m in campaign.mutants))
    for pkg in [*order, "all"]:
        rs = [r for r in campaign.results if pkg == "all" or r.package == pkg]
        eq = [r for r in rs if r.outcome == "equivalent"]
        live = [r for r in rs if r not in eq]
        killed = sum(r.outcome in ("killed", "timeout") for r in live)
        ci = compute_wilson_interval(killed, len(live))
        rows.append({
            "package": pkg, "mutants_in_all": sum(campaign.totals.values()) if pkg == "all" else campaign.totals.get(pkg, 0),
            "sampled": len(rs), "killed": sum(r.outcome == "killed" for r in live),
            "timeout": sum(r.outcome == "timeout" for r in live),
            "survived": sum(r.outcome == "survived" for r in live),
            "uncovered": sum(r.outcome == "uncovered" for r in live),
            "error": sum(r.outcome == "error" for r in live), "equivalent": len(eq),
            "score": killed / len(live) if live else None, "ci95": ci,
            "wrongly_equivalent": [r.id for r in rs if r.equivalent and r.outcome in ("killed", "timeout")],
            "unsure_kills": [r.id for r in live if r.killer in unsure],
        })
    return rows
