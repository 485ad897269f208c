"""SPEC.md R2250-R2254: the installed package carries its files and finds them; examples; the worked
example's command; a crashed implementation's cause line."""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import shutil
import sys
import tomllib
from pathlib import Path

import pytest

from ostlab import paths
from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: R2250: the source folders whose every file the wheel carries (the documents, schemas, viewer, corpus, examples)
DATA_FOLDERS = {"ostlab.spec": "spec", "ostlab.traces": "traces", "ostlab.vectors": "vectors",
                "ostlab.examples": "examples"}


def get_uncovered(root: Path, package: str, folder: str) -> list[str]:
    """R2250: the files under ``root/folder`` that pyproject's packages and package-data leave out of the wheel."""
    dirs = SETUPTOOLS["package-dir"]
    data = SETUPTOOLS["package-data"]
    packages = set(SETUPTOOLS["packages"])
    out = []
    for path in sorted((root / folder).rglob("*")):
        rel = path.relative_to(root / folder)
        if path.is_dir() or "node_modules" in rel.parts or "__pycache__" in rel.parts or path.name == ".gitignore":
            continue
        if path.suffix == ".py":
            owner = ".".join([package, *rel.parent.parts])
            if owner not in packages:
                out.append(str(rel))
            continue
        # the innermost listed package holding the file, and the file's path relative to that package
        covered = False
        for depth in range(len(rel.parts) - 1, -1, -1):
            owner = ".".join([package, *rel.parts[:depth]])
            if owner in packages:
                rest = "/".join(rel.parts[depth:])
                covered = any(fnmatch.fnmatchcase(rest, pattern) for pattern in data.get(owner, ()))
                break
        if not covered:
            out.append(str(rel))
    assert all(dirs.get(p, p.replace(".", "/")) for p in packages)
    return out


@pytest.mark.parametrize("package,folder", sorted(DATA_FOLDERS.items()))
def test_R2250_the_wheel_carries_every_file_of_its_data_folders(package, folder):
    assert SETUPTOOLS["package-dir"][package] == folder
    assert get_uncovered(ROOT, package, folder) == []


def test_R2250_negative_control_a_new_corpus_folder_is_caught(tmp_path):
    shutil.copytree(ROOT / "vectors", tmp_path / "vectors")
    (tmp_path / "vectors" / "profiles").mkdir()
    (tmp_path / "vectors" / "profiles" / "001.json").write_text("{}")
    (tmp_path / "vectors" / "run" / "notes.txt").write_text("x")
    assert get_uncovered(tmp_path, "ostlab.vectors", "vectors") == ["profiles/001.json", "run/notes.txt"]


def test_R2250_every_python_package_is_listed():
    listed = set(SETUPTOOLS["packages"])
    dirs = {v: k for k, v in SETUPTOOLS["package-dir"].items()}
    for folder in ("ostlab", "spec", "refimpl", "traces", "properties"):
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT).as_posix()
            top = next(d for d in sorted(dirs, key=len, reverse=True) if rel == d or rel.startswith(d + "/"))
            name = ".".join([dirs[top], *Path(rel).relative_to(top).parts])
            assert name in listed, f"{rel} is a package the wheel leaves out: add {name!r} to pyproject's packages"


def test_R2250_the_sdist_holds_what_the_tests_read():
    manifest = (ROOT / "MANIFEST.in").read_text(encoding="utf-8").split()
    for folder in ("tests", "vectors", "examples", "docs"):
        assert folder in manifest
    for prune in ("tests/js/node_modules", "examples/js-coordination/node_modules"):
        assert prune in manifest


def test_the_source_folder_imported_without_an_install_says_how_to_install():
    """A checkout's ``ostlab/`` folder alone lacks the parts pyproject maps in (spec/, refimpl/, ...): importing
    it without the editable install (``-S``: no site, so no install's finder) says so, instead of a bare
    "No module named 'ostlab.spec'"."""
    import subprocess

    bare = subprocess.run([sys.executable, "-S", "-c", "import ostlab"], cwd=ROOT, capture_output=True, text=True)
    assert bare.returncode == 1
    last = bare.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: ostlab was imported from its source folder") and "pip install -e ." in last
    # negative control: the same import with the install's finder (site) loads ostlab
    ok = subprocess.run([sys.executable, "-c", "import ostlab; print(ostlab.SPEC_VERSION)"], cwd=ROOT,
                        capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.strip() == __import__("ostlab").SPEC_VERSION


#: where this ostlab's files are: the source tree it runs from (editable), else its installed package
HOME = ROOT if paths.get_source_tree() == ROOT else paths.PACKAGE_DIR


def test_R2250_lookup_installed_first_then_the_source_tree(tmp_path, monkeypatch):
    assert paths.get_vectors_dir() == HOME / "vectors" == get_default_corpus_dir()
    assert paths.get_examples_dir() == HOME / "examples"
    assert paths.get_spec_dir() == HOME / "spec"
    assert paths.get_source_tree() in (ROOT, None)
    site = tmp_path / "site-packages" / "ostlab"
    (site / "vectors").mkdir(parents=True)
    (site / "vectors" / "MANIFEST.json").write_text("{}")
    monkeypatch.setattr(paths, "PACKAGE_DIR", site)
    assert paths.get_vectors_dir() == site / "vectors"
    assert paths.get_examples_dir() is None  # not installed there, and site-packages/examples is no tree
    (tmp_path / "site-packages" / "examples").mkdir()
    assert paths.get_examples_dir() is None
    (site / "vectors" / "MANIFEST.json").unlink()
    assert paths.get_vectors_dir() is None and get_default_corpus_dir() is None


def test_R2251_vectors_path_and_the_message_without_a_corpus(cli, monkeypatch, capsys):
    done = cli("vectors", "path")
    assert done.returncode == 0 and done.stdout.strip() == str(HOME / "vectors")
    monkeypatch.setattr(paths, "get_vectors_dir", lambda: None)
    from ostlab.cli import main

    for argv in (["vectors", "path"], ["conform", "--", "ostlab", "serve"]):
        with pytest.raises(SystemExit) as end:
            main(argv)
        assert end.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("ostlab: error: ") and "this ostlab carries no vector corpus" in err
        assert len(err.splitlines()) == 1


def test_R2252_examples_copy_path_and_no_overwrite(cli, tmp_path):
    done = cli("examples", "path")
    assert done.returncode == 0 and done.stdout.strip() == str(HOME / "examples")
    done = cli("examples", "copy", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    from ostlab.commands.examples import get_example_files

    files = get_example_files(HOME / "examples")
    assert files == get_example_files(tmp_path / "examples")
    assert all((tmp_path / "examples" / f).read_bytes() == (HOME / "examples" / f).read_bytes() for f in files)
    assert not any("node_modules" in f for f in files) and "js-coordination/ostlab-coord.js" in files
    again = cli("examples", "copy", cwd=tmp_path)
    assert again.returncode == 0 and "copied 0 example files" in again.stderr  # same bytes: nothing to do
    (tmp_path / "examples" / "problem.json").write_text('{"mine": true}')
    refused = cli("examples", "copy", cwd=tmp_path)
    assert refused.returncode == 2 and "problem.json" in refused.stderr and "--force" in refused.stderr
    assert (tmp_path / "examples" / "problem.json").read_text() == '{"mine": true}'
    assert cli("examples", "copy", "--force", cwd=tmp_path).returncode == 0
    assert (tmp_path / "examples" / "problem.json").read_bytes() == (HOME / "examples" / "problem.json").read_bytes()


def test_R2252_every_example_file_is_described_and_valid():
    text = (ROOT / "examples" / "README.md").read_text(encoding="utf-8")
    top = sorted(p.name for p in (ROOT / "examples").iterdir() if p.name != "README.md")
    assert all(f"`{name}" in text for name in top), top
    from ostlab.spec.coordination import parse_problem
    from ostlab.spec.faults import parse_fault_schedule
    from ostlab.spec.scenario import load_scenario

    ex = ROOT / "examples"
    parse_problem(json.loads((ex / "problem.json").read_text()))
    parse_fault_schedule(json.loads((ex / "faults.json").read_text()))
    load_scenario(ex / "scenario.json")
    load_scenario(ex / "hcp-deadlock.json")


def test_R2250_js_example_schemas_are_spec_schemas():
    """The JavaScript example carries a copy of spec/schemas, so it runs copied out of the checkout."""
    ours = {p.name: p.read_bytes() for p in (ROOT / "spec" / "schemas").glob("*.json")}
    theirs = {p.name: p.read_bytes() for p in (ROOT / "examples" / "js-coordination" / "schemas").glob("*.json")}
    assert theirs == ours, "run: cp spec/schemas/*.json examples/js-coordination/schemas/"


def _js_why() -> str | None:
    from ostlab.mutation import js_unavailable

    return js_unavailable()


@pytest.mark.skipif(_js_why() is not None, reason=f"the JavaScript implementation cannot run: {_js_why()}")
def test_R2254_js_example_copied_out_of_the_checkout(tmp_path, cli):
    """Copied anywhere, the example writes traces (its schemas are its own); without `npm ci` it says so
    in one line, and the harness quotes that line (R2254)."""
    copy = tmp_path / "js"
    shutil.copytree(ROOT / "examples" / "js-coordination", copy, ignore=shutil.ignore_patterns("node_modules"))
    done = cli("conform", "--level", "schedule", "--", "node", str(copy / "ostlab-coord.js"))
    assert done.returncode == 2
    assert done.stderr.strip().endswith(f"stderr: Error: Cannot find module '@mcap/core': run `npm ci` in {copy}")
    (copy / "node_modules").symlink_to(ROOT / "examples" / "js-coordination" / "node_modules")
    corpus = load_corpus(get_default_corpus_dir())
    some = [v for v in corpus.vectors if v.level == "run" and v.kind == "positive"][:3]
    report = run_suite(["node", str(copy / "ostlab-coord.js")], dataclasses.replace(corpus, vectors=tuple(some)),
                       levels=("run",), timeout=30)
    assert [r.status for r in report.results] == ["pass"] * 3, [(r.id, r.reason) for r in report.results]


NODE_STDERR = """node:internal/modules/cjs/loader:1210
  throw err;
  ^

Error: Cannot find module '@mcap/core'
Require stack:
- /x/lib/trace.js
    at Module._resolveFilename (node:internal/modules/cjs/loader:1207:15)
    at Module._load (node:internal/modules/cjs/loader:1038:27)
    at Module.require (node:internal/modules/cjs/loader:1289:19)
    at require (node:internal/modules/helpers:182:18)
    at Object.<anonymous> (/x/lib/trace.js:11:64)
    at Module._compile (node:internal/modules/cjs/loader:1521:14) {
  code: 'MODULE_NOT_FOUND',
  requireStack: [ '/x/lib/trace.js' ]
}

Node.js v20.20.2
"""


@pytest.mark.parametrize("stderr,expected", [
    (NODE_STDERR, "stderr: Error: Cannot find module '@mcap/core'"),
    ("Traceback (most recent call last):\n  File \"x.py\", line 1, in <module>\n    import numpy\n"
     "ModuleNotFoundError: No module named 'numpy'\n", "stderr: ModuleNotFoundError: No module named 'numpy'"),
    ("Exception in thread \"main\" java.lang.IllegalStateException: no corpus\n\tat Main.main(Main.java:3)\n",
     'stderr: Exception in thread "main" java.lang.IllegalStateException: no corpus'),
    ("starting\nerror: cannot open config.toml\n", "stderr: error: cannot open config.toml"),
    ("panic: runtime error: index out of range [3] with length 3\n\ngoroutine 1 [running]:\nmain.main()\n",
     "stderr: panic: runtime error: index out of range [3] with length 3"),
    ("one\ntwo\nthree\nfour\n", "last stderr: two | three | four"),  # negative control: no cause line
])
def test_R2254_a_crash_report_quotes_the_cause_line(stderr, expected, tmp_path):
    from ostlab.harness.process import ImplProcess
    from ostlab.harness.wire import PROTOCOL, WireError
    from ostlab.spec import SPEC_VERSION

    script = tmp_path / "impl.py"
    script.write_text(f"import sys\nsys.stderr.write({stderr!r})\nsys.exit(1)\n")
    proc = ImplProcess([sys.executable, str(script)], timeout=10)
    try:
        with pytest.raises(WireError) as err:
            proc.request({"type": "init", "protocol": PROTOCOL, "spec_version": SPEC_VERSION, "levels": ["schedule"]})
    finally:
        proc.kill()
    message = str(err.value)
    assert "exited with status 1 before replying; " + expected in message
    assert "Node.js v20" not in message


def test_R2254_cause_lines():
    from ostlab.harness.process import is_cause_line

    for line in ("Error: x", "  TypeError: y", "Uncaught ReferenceError: z", "ERROR: w", "fatal: not a repo",
                 "error[E0425]: cannot find value", "java.io.IOException: gone"):
        assert is_cause_line(line), line
    for line in ("Node.js v20.20.2", "    at foo (x.js:1:2)", "}", "errors are fine", "Error", "error:",
                 "info: starting", ""):
        assert not is_cause_line(line), line


def test_R2253_worked_example_prints_checks_and_writes_only_when_asked(capsys, monkeypatch):
    from ostlab import worked_example as wx

    spec = paths.get_spec_dir() / "SPEC.md"
    before = spec.read_bytes()
    assert wx.main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith(wx.BEGIN) and out.rstrip().endswith(wx.END)
    assert spec.read_bytes() == before  # printing writes nothing
    assert wx.main(["--check"]) == 0 and "up to date" in capsys.readouterr().out
    with pytest.raises(SystemExit) as end:
        wx.main(["--help"])
    assert end.value.code == 0 and "--write" in capsys.readouterr().out
    with pytest.raises(SystemExit) as end:
        wx.main(["--check", "--write"])
    assert end.value.code == 2
    capsys.readouterr()
    if paths.get_source_tree() is not None:
        assert wx.main(["--write"]) == 0 and "nothing written" in capsys.readouterr().out  # up to date: untouched
        assert spec.read_bytes() == before
    monkeypatch.setattr(paths, "get_source_tree", lambda: None)
    assert wx.main(["--write"]) == 2
    assert "this ostlab is installed" in capsys.readouterr().err
    assert spec.read_bytes() == before


def test_R2253_worked_example_check_fails_on_a_stale_document(tmp_path, monkeypatch, capsys):
    from ostlab import worked_example as wx

    fake = tmp_path / "spec"
    fake.mkdir()
    text = (ROOT / "spec" / "SPEC.md").read_text(encoding="utf-8")
    (fake / "SPEC.md").write_text(text.replace("**R2104** The stream's event digest", "**R2104** The digest"))
    monkeypatch.setattr(paths, "get_spec_dir", lambda: fake)
    assert wx.main(["--check"]) == 1 and "differs" in capsys.readouterr().out
