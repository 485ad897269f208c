"""Progress on standard error for long work (SPEC.md R2215, R2280).

The rule: ``--progress`` shows a bar, ``--no-progress`` hides it; without either ``OSTLAB_PROGRESS``
(1 or 0) decides, else a bar is shown only when standard error is a terminal, so nothing is ever
drawn into a file or a pipe unasked; and a bar never changes standard output or a file.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from ostlab.cli import cli

ROOT = Path(__file__).resolve().parent.parent
#: R2280: the package's folders (ostlab.spec, .refimpl, .traces, .properties and ostlab itself)
SOURCES = [ROOT / d for d in ("ostlab", "spec", "refimpl", "traces", "properties")]
#: R2215: the commands whose long work shows a bar (bench's options are the benchmark's: OSTLAB_PROGRESS)
LONG_COMMANDS = [("run",), ("check",), ("solve",), ("conform",), ("experiment", "paper"),
                 ("experiment", "sensitivity"), ("view",), ("replay",), ("campaign", "faults"),
                 ("campaign", "fuzz"), ("export", "foxglove")]


def get_tqdm_uses(source: str) -> list[int]:
    """R2280: the lines of a module that import tqdm or call it (a bar made outside ostlab.progress)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
            if any(n and n.split(".")[0] == "tqdm" for n in names):
                lines.append(node.lineno)
    return lines


def test_R2280_no_module_but_ostlab_progress_makes_a_bar():
    """R2280: tqdm is imported by ostlab/progress.py alone, so every bar follows R2215's rule."""
    found = []
    for folder in SOURCES:
        for path in sorted(folder.rglob("*.py")):
            if path == ROOT / "ostlab" / "progress.py" or ".venv" in path.parts:
                continue
            found += [f"{path.relative_to(ROOT)}:{n}" for n in get_tqdm_uses(path.read_text(encoding="utf-8"))]
    assert found == []
    # negative control: a module drawing its own bar is found
    assert get_tqdm_uses("import sys\n\ndef f():\n    from tqdm import tqdm\n    return tqdm(disable=None)\n") == [4]
    assert get_tqdm_uses("import tqdm.auto as t\n") == [1]


def _get_command(path):
    cmd = cli
    for name in path:
        cmd = cmd.get_command(None, name)
    return cmd


@pytest.mark.parametrize("path", LONG_COMMANDS, ids=["-".join(p) for p in LONG_COMMANDS])
def test_R2280_every_long_command_takes_progress_and_no_progress(path):
    """R2280: the same --progress/--no-progress option (default: decided by R2215) on each long command."""
    opts = {o for p in _get_command(path).params for o in (*p.opts, *p.secondary_opts)}
    assert {"--progress", "--no-progress"} <= opts
    param = next(p for p in _get_command(path).params if "--progress" in p.opts)
    assert param.default is None  # R2215: neither flag given lets OSTLAB_PROGRESS, then the terminal, decide


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    d = tmp_path_factory.mktemp("progress")
    scen, path = d / "s.json", str(d / "t.mcap")
    runner = CliRunner()
    assert runner.invoke(cli, ["scenario", "generate", "-n", "3", "-m", "4", "-s", "2", "--width", "30",
                               "--height", "10", "--out", str(scen)]).exit_code == 0
    assert runner.invoke(cli, ["run", str(scen), "--trace", path]).exit_code == 0
    return path


CASES = {"view": lambda t, d: ["view", t, "--out", str(d / "p.html"), "--force"],
         "gif": lambda t, d: ["replay", t, "--gif", str(d / "g.gif"), "--force"],
         "gantt": lambda t, d: ["replay", t, "--gantt", str(d / "g.png"), "--force"]}
BARS = {"view": "ostlab view: steps reconstructed", "gif": "ostlab replay --gif: frames",
        "gantt": "ostlab replay --gantt: steps read"}


@pytest.mark.parametrize("name", sorted(CASES))
def test_R2215_view_gif_and_gantt_follow_the_terminal_rule(trace, tmp_path, name, monkeypatch):
    """R2215: stderr that is not a terminal gets no bar; --progress or OSTLAB_PROGRESS=1 shows one;
    --no-progress beats OSTLAB_PROGRESS=1; the files written are the same bytes either way (R004)."""
    monkeypatch.delenv("OSTLAB_PROGRESS", raising=False)
    args = CASES[name](trace, tmp_path)
    out = Path(args[args.index("--out") + 1] if "--out" in args else args[3])

    def run(*extra, env=None):
        r = CliRunner().invoke(cli, args + list(extra), env=env)
        assert r.exit_code == 0, r.output
        return r.stderr, out.read_bytes()

    quiet, data = run()  # CliRunner's stderr is not a terminal
    assert BARS[name] not in quiet
    shown, data2 = run("--progress")
    assert BARS[name] in shown and data2 == data
    by_env, _ = run(env={"OSTLAB_PROGRESS": "1"})
    assert BARS[name] in by_env
    hidden, _ = run("--no-progress", env={"OSTLAB_PROGRESS": "1"})
    assert BARS[name] not in hidden


def test_R2215_experiment_draws_no_bar_into_a_file(tmp_path):
    """R2215: ``experiment paper`` with standard error redirected to a file writes no bar there (it used to);
    with OSTLAB_PROGRESS=1 it does."""
    args = [sys.executable, "-m", "ostlab", "experiment", "paper", "--quick", "--agents", "3", "--objects", "5",
            "--sets", "1", "--methods", "C", "--jobs", "1", "--out", str(tmp_path / "exp")]
    env = {k: v for k, v in os.environ.items() if k != "OSTLAB_PROGRESS"}
    with open(tmp_path / "err.txt", "wb") as err:
        done = subprocess.run(args, stdout=subprocess.PIPE, stderr=err, env=env, timeout=300)
    assert done.returncode == 0
    assert "task/s" not in (tmp_path / "err.txt").read_text() and "|" not in (tmp_path / "err.txt").read_text()
    shown = subprocess.run(args + ["--sets", "2"], capture_output=True, text=True, env=dict(env, OSTLAB_PROGRESS="1"),
                           timeout=300)
    assert shown.returncode == 0 and "experiment paper (quick, cells)" in shown.stderr
    assert shown.stdout.splitlines()[0].startswith("2 tasks")


def test_R2215_make_bar_decides_by_flag_then_environment_then_terminal(monkeypatch):
    """R2215: the decision itself, each way."""
    from ostlab.progress import is_progress_shown, make_bar

    monkeypatch.setenv("OSTLAB_PROGRESS", "1")
    assert is_progress_shown(None) and not is_progress_shown(False)
    monkeypatch.setenv("OSTLAB_PROGRESS", "0")
    assert not is_progress_shown(None) and is_progress_shown(True)
    monkeypatch.delenv("OSTLAB_PROGRESS")
    monkeypatch.setattr(sys, "stderr", open(os.devnull, "w"))  # a file: not a terminal
    try:
        assert not is_progress_shown(None)
        assert make_bar(3, "x", "y").disable and not make_bar(3, "x", "y", True).disable
    finally:
        sys.stderr.close()
