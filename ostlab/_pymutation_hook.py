"""The import hook of the Python mutation campaign (SPEC.md R2603): stdlib only, loaded first.

`ostlab bench mutation --python` never edits a source file.  It starts pytest (and, through the
environment, every Python process a test starts) with a folder on ``PYTHONPATH`` whose
``sitecustomize`` executes this file before anything else is imported.  Two modes, by environment:

- ``OSTLAB_MUTPY_MUTANT=FILE``: FILE (JSON) names one source file and a marshalled code object;
  the module whose origin is that file is executed from that code (the mutant) instead.
- ``OSTLAB_MUTPY_PROBE=FILE``: FILE (JSON) names the source files to probe and an output folder;
  each of those modules is compiled with a call ``__ostlab_probe__()`` at the top of every function
  body recording the function (its file and ``co_qualname``, R2602's scope key) under the test that
  runs (the pytest plugin sets the test), and child processes append what they run to their own
  file in the folder.  The call has no argument, so two functions with the same body still have
  the same code (tests compare code objects).

This file must import nothing of ostlab: it runs before the module it replaces is imported.
"""

from __future__ import annotations

import ast
import importlib.abc
import json
import marshal
import os
import sys
import time
from sys import _getframe

__all__ = ["install", "compute_probed_tree", "iter_scopes", "get_function_body_start", "start_test", "finish_test",
           "record_report", "write_probe"]

_MUTANT_ENV = "OSTLAB_MUTPY_MUTANT"
_PROBE_ENV = "OSTLAB_MUTPY_PROBE"
_TEST_ENV = "OSTLAB_MUTPY_TEST"
PROBE_NAME = "__ostlab_probe__"
MODULE_KEY = "<module>"


def get_function_body_start(body: list) -> int:
    """R2603: the index of a body's first statement after its docstring."""
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        return 1
    return 0


def iter_scopes(tree: ast.Module):
    """R2603: every function of a module with its key (qualified name), outermost first."""
    def walk(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                yield name, child
                yield from walk(child, f"{name}.<locals>.")
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, f"{prefix}{child.name}.")
            elif not isinstance(child, ast.Lambda):
                yield from walk(child, prefix)
    yield from walk(tree, "")


def compute_probed_tree(tree: ast.Module) -> ast.Module:
    """R2603: the module with ``__ostlab_probe__()`` first in every function body."""
    for key, fn in list(iter_scopes(tree)):
        call = ast.Expr(ast.Call(ast.Name(PROBE_NAME, ast.Load()), [], []))
        at = get_function_body_start(fn.body)
        ast.copy_location(call, fn.body[at] if at < len(fn.body) else fn.body[-1])
        ast.fix_missing_locations(call)
        fn.body.insert(at, call)
    return tree


class _Loader(importlib.abc.Loader):
    """Executes a module from the given code, keeping the original loader's other services."""

    def __init__(self, orig, get_code):
        self._orig = orig
        self._get_code = get_code

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        module.__dict__[PROBE_NAME] = _probe
        code = self._get_code()
        if _PLANTED:
            with open(_PLANTED[0], "a", encoding="utf-8") as fh:
                fh.write(f"{os.getpid()}\n")
        exec(code, module.__dict__)

    def __getattr__(self, name):  # get_source, get_filename, get_data, ... of the original loader
        return getattr(self._orig, name)


class _FirstList(list):
    """``sys.meta_path`` keeping the campaign's finder first: pytest inserts its assertion-rewriting
    finder at index 0 and would otherwise load ostlab's modules (a pytest plugin's package) itself."""

    def insert(self, index, finder):
        if index == 0 and self and isinstance(self[0], _Finder):
            index = 1
        super().insert(index, finder)


class _Finder(importlib.abc.MetaPathFinder):
    """R2603: replaces the modules whose origin is a chosen file; every other import is untouched."""

    def __init__(self, files: dict):
        self.files = files  # realpath -> get_code
        self._busy = False

    def find_spec(self, fullname, path, target=None):
        if self._busy or not fullname.startswith(PACKAGES):
            return None
        self._busy = True
        try:
            for finder in sys.meta_path:
                if finder is self or not hasattr(finder, "find_spec"):
                    continue
                spec = finder.find_spec(fullname, path, target)
                if spec is not None:
                    break
            else:
                return None
        finally:
            self._busy = False
        origin = spec.origin and os.path.realpath(spec.origin)
        if origin not in self.files or spec.loader is None:
            return spec
        spec.loader = _Loader(spec.loader, self.files[origin])
        return spec


# --- probe mode: which test ran which function ---------------------------------------------------

#: the code objects run by the current test (the main process), swapped by the plugin per test
_CURRENT: list = [set()]
_TESTS: dict = {}
_CHILD: dict = {}
#: compiled file name -> the path relative to the root (the first part of a scope key)
_RELS: dict = {}


def _probe() -> None:
    _CURRENT[0].add(_getframe(1).f_code)


def _get_keys(codes) -> set:
    """R2603: the scope keys ``FILE:QUALNAME`` of the probed functions run."""
    return {f"{_RELS[c.co_filename]}:{c.co_qualname}" for c in codes if c.co_filename in _RELS}


def _child_probe_factory(path: str, test: str):
    seen: set = set()

    def probe() -> None:
        code = _getframe(1).f_code
        if code not in seen:
            seen.add(code)
            with open(path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps([test, *_get_keys([code])]) + "\n")
    return probe


def _probe_code(path: str, rel: str):
    _RELS[path] = rel

    def get_code():
        with open(path, "rb") as fh:
            src = fh.read()
        tree = compute_probed_tree(ast.parse(src, path))
        return compile(tree, path, "exec", dont_inherit=True)
    return get_code


PACKAGES: tuple = ()
#: the file a mutant's loader appends its process id to (R2604: a mutant never planted is an error)
_PLANTED: list = []


def install() -> None:
    """Install the finder for the mode the environment asks for (none when neither is set)."""
    global PACKAGES, _probe
    mutant, probe = os.environ.get(_MUTANT_ENV), os.environ.get(_PROBE_ENV)
    if mutant:
        with open(mutant, encoding="utf-8") as fh:
            plan = json.load(fh)
        code = marshal.loads(bytes.fromhex(plan["code"]))
        files = {os.path.realpath(plan["file"]): lambda: code}
        PACKAGES = tuple(plan["packages"])
        _PLANTED.append(plan["planted"])
    elif probe:
        with open(probe, encoding="utf-8") as fh:
            plan = json.load(fh)
        files = {os.path.realpath(p): _probe_code(p, rel) for p, rel in plan["files"].items()}
        PACKAGES = tuple(plan["packages"])
        test = os.environ.get(_TEST_ENV)
        if test is not None:  # a child process started by a test: append what it runs
            _probe = _child_probe_factory(os.path.join(plan["out"], f"child-{os.getpid()}.jsonl"), test)
        _CHILD["out"] = plan["out"]
    else:
        return
    sys.meta_path = _FirstList([_Finder(files), *sys.meta_path])


# --- the probe run's records (called by the pytest plugin the campaign writes beside this) ------

def start_test(nodeid: str) -> None:
    """A test begins: its hits go to its own set; child processes it starts are told its id."""
    rec = _TESTS.setdefault(nodeid, {"keys": set(), "duration": 0.0, "failed": False, "called": False})
    _CURRENT[0] = rec["keys"]
    os.environ[_TEST_ENV] = nodeid
    rec["t0"] = time.perf_counter()


def finish_test(nodeid: str) -> None:
    """A test ended (setup, call and teardown): record its time; hits go nowhere until the next."""
    rec = _TESTS[nodeid]
    rec["duration"] += time.perf_counter() - rec.pop("t0")
    _CURRENT[0] = set()
    os.environ.pop(_TEST_ENV, None)


def record_report(nodeid: str, when: str, passed: bool, failed: bool) -> None:
    """A phase's outcome: a test is usable only if its call passed and no phase failed."""
    rec = _TESTS.setdefault(nodeid, {"keys": set(), "duration": 0.0, "failed": False, "called": False})
    rec["failed"] = rec["failed"] or failed
    rec["called"] = rec["called"] or (when == "call" and passed)


def write_probe() -> None:
    """The main process's records: per test its keys, its time and whether it passed."""
    out = _CHILD.get("out")
    if not out:
        return
    data = {t: {"keys": sorted(_get_keys(r["keys"])), "duration": r["duration"], "passed": r["called"] and not r["failed"]}
            for t, r in _TESTS.items()}
    with open(os.path.join(out, "main.json"), "w", encoding="utf-8") as fh:
        json.dump(data, fh, sort_keys=True)
