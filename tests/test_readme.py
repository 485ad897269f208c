"""SPEC.md R2255: every command of the README runs as written, so the README cannot drift.

How a README line must be written to pass (also in CONTRIBUTING.md):

* Every line of a fenced ``sh`` block is run, in order, by ``bash`` in a fresh scratch folder per
  block that holds a copy of ``examples/`` (what a checkout's root has); a block makes the other
  files it uses itself, in an earlier line. A line ending in ``\\`` continues on the next.
* The expected exit status is 0; a line expected to exit otherwise starts its comment with it:
  ``ostlab check ...  # exit 10: the shortest counterexample``.
* A slow line has an entry in :data:`CUT_DOWN`: the command the test runs instead, with the
  command's own documented options for a small run.
* ``console`` blocks: each ``$ COMMAND`` runs the same way, and every output line shown under it
  must be a line of its output (standard output and error, spaces trimmed).
* ``python`` blocks run as scripts in a scratch folder.
* Not run: ``pip install`` (``pip install X && CMD`` runs CMD), ``npm ci`` (the checkout's
  installed packages are linked into the copy; a ``node`` line is skipped, with the reason, where
  node or those packages are missing), and the test-suite command itself (``.ci/run`` runs it).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
JS_MODULES = ROOT / "examples" / "js-coordination" / "node_modules"

#: R2255: README command (its text before the comment) -> the cut-down command the test runs, each with
#: the reason. The full commands run elsewhere: conform at every level in test_conform_levels.py and in
#: .ci/run's wheel check; the paper's quick design in test_cli_rules.py; the benchmarks are timing runs.
CUT_DOWN = {
    "ostlab conform -- ostlab serve": "ostlab conform --level schedule -- ostlab serve",
    "ostlab replay run.mcap --gif run.gif": "ostlab replay run.mcap --gif run.gif --every 2500",
    "ostlab check -n 5 -m 5 --max-delay 2 --reduction por": "ostlab check -n 3 -m 3 --max-delay 2 --reduction por",
    "ostlab check -n 4 -m 4 --max-delay 2 --max-seconds 60 --max-memory 4G":
        "ostlab check -n 3 -m 3 --max-delay 2 --max-seconds 60 --max-memory 4G",
    "ostlab conform -- node examples/js-coordination/ostlab-coord.js":
        "ostlab conform --level schedule -- node examples/js-coordination/ostlab-coord.js",
    "ostlab experiment paper --quick --out report/":
        "ostlab experiment paper --quick --agents 10 --objects 1 --methods C --sets 2 --jobs 1 --out report/",
    "ostlab experiment paper --out report/":
        "ostlab experiment paper --quick --agents 10 --objects 1 --methods C --sets 2 --jobs 1 --out report/",
    "ostlab experiment paper --agents 50 --objects 20 --methods C --out cell/":
        "ostlab experiment paper --quick --agents 10 --objects 1 --methods C --sets 2 --jobs 1 --out cell/",
    "ostlab experiment paper --option base=centre --option moves=4 --out r2/":
        "ostlab experiment paper --quick --agents 10 --objects 1 --methods C --sets 2 --jobs 1 --option base=centre "
        "--option moves=4 --out r2/",
    "ostlab experiment sensitivity --out sens/":
        "ostlab experiment sensitivity --quick --sets 1 --no-search --jobs 1 --out sens/",
    "ostlab bench engines --protocol hcp": "ostlab bench engines --protocol hcp --agents 3 --objects 3 --repeat 1",
    "ostlab bench cli": "ostlab bench cli --repeat 1",
    "ostlab bench scale": "ostlab bench scale --quick --repeat 1",
    "ostlab bench scale --memory": "ostlab bench scale --memory --quick",
    "ostlab bench experiment": "ostlab bench experiment --quick --jobs 1",
    "ostlab bench experiment --sensitivity": "ostlab bench experiment --quick --sensitivity --jobs 1",
    "ostlab bench baselines --ga-speed": "ostlab bench baselines --ga-speed --quick --instances 1",
    "ostlab campaign faults --runs 1000": "ostlab campaign faults --runs 3",
    "ostlab campaign fuzz --inputs 100000": "ostlab campaign fuzz --inputs 3 --only mutation",
}

_EXIT = re.compile(r"^exit (\d+)\b")
_PIP = re.compile(r"^pip install\s[^&]*(?:&&\s*(?P<rest>.+))?$")


def split_comment(line: str) -> tuple[str, str]:
    """A shell line's command and its comment (a ``#`` after a space, outside quotes)."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip(), line[k + 1:].strip()
    return line.rstrip(), ""


@dataclass
class Command:
    """One README command: where it is, what runs, the status it must end with, the output it must show."""

    lineno: int
    text: str  # the command as the README writes it (no comment)
    status: int = 0
    shown: list[str] = field(default_factory=list)  # console blocks: output lines shown under it


@dataclass
class Block:
    kind: str  # sh | console | python
    lineno: int
    commands: list[Command]
    source: str = ""  # python blocks


def parse_readme(text: str) -> list[Block]:
    """R2255: the README's ``sh``, ``console`` and ``python`` blocks and their commands."""
    blocks: list[Block] = []
    lines = text.splitlines()
    k = 0
    while k < len(lines):
        m = re.match(r"^```(\w+)\s*$", lines[k])
        if not m:
            k += 1
            continue
        kind, start = m.group(1), k + 1
        body = []
        k += 1
        while k < len(lines) and not lines[k].startswith("```"):
            body.append(lines[k])
            k += 1
        k += 1
        if kind == "sh":
            blocks.append(Block(kind, start, _parse_sh(body, start + 1)))
        elif kind == "console":
            blocks.append(Block(kind, start, _parse_console(body, start + 1)))
        elif kind == "python":
            blocks.append(Block(kind, start, [], "\n".join(body) + "\n"))
    return blocks


def _get_command(lineno: int, line: str) -> Command | None:
    cmd, comment = split_comment(line)
    if not cmd:
        return None
    m = _EXIT.match(comment)
    return Command(lineno, cmd, int(m.group(1)) if m else 0)


def _parse_sh(body: list[str], first: int) -> list[Command]:
    out, pending, at = [], "", first
    for k, line in enumerate(body):
        if not pending:
            at = first + k
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        command = _get_command(at, pending + line)
        pending = ""
        if command is not None:
            out.append(command)
    return out


def _parse_console(body: list[str], first: int) -> list[Command]:
    out: list[Command] = []
    for k, line in enumerate(body):
        if line.startswith("$ "):
            command = _get_command(first + k, line[2:])
            if command is not None:
                out.append(command)
        elif out and line.strip():
            out[-1].shown.append(line.strip())
    return out


def get_test_command(text: str) -> str:
    """R2255: the Quickstart's test command (its second line), as ``.ci/run`` must run it."""
    quick = next(b for b in parse_readme(text) if b.kind == "sh")
    return quick.commands[1].text


def get_runnable(command: Command) -> tuple[str | None, str]:
    """What the test runs for a README command (None: not run) and why not."""
    text = command.text
    m = _PIP.match(text)
    if m:
        if not m.group("rest"):
            return None, "an install line (the test's environment is installed)"
        text = m.group("rest").strip()
    if re.search(r"\bnpm ci\b", text):
        return None, "npm ci (the checkout's installed packages are linked into the copy)"
    if text.startswith("pytest") and "--ostlab-impl" not in text:
        return None, "the test suite itself (.ci/run runs it)"
    text = CUT_DOWN.get(text, text)
    if re.search(r"(^|\s)node\s", text) and (shutil.which("node") is None or not JS_MODULES.is_dir()):
        return None, "node or examples/js-coordination's npm packages are not installed"
    return text, ""


def make_scratch(folder: Path) -> Path:
    """A scratch folder holding a copy of examples/, as a checkout's root has it."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copytree(ROOT / "examples", folder / "examples", ignore=shutil.ignore_patterns("node_modules"))
    if JS_MODULES.is_dir():
        (folder / "examples" / "js-coordination" / "node_modules").symlink_to(JS_MODULES, target_is_directory=True)
    return folder


def get_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env["OSTLAB_PROGRESS"] = "0"  # R2215: no bars in captured output
    env.pop("OSTLAB_DEBUG", None)
    env.pop("PYTEST_ADDOPTS", None)
    return env


def run_block(block: Block, folder: Path, timeout: float = 600) -> tuple[list[str], list[str]]:
    """R2255: run a block's commands in ``folder``; return the failures and the commands not run."""
    failures, skipped = [], []
    env = get_env()
    if block.kind == "python":
        script = folder / "readme_example.py"
        script.write_text(block.source, encoding="utf-8")
        done = subprocess.run([sys.executable, script.name], cwd=folder, env=env, stdin=subprocess.DEVNULL,
                              capture_output=True, text=True, timeout=timeout)
        if done.returncode != 0:
            failures.append(f"README.md line {block.lineno}: the python block exited {done.returncode}: "
                            f"{done.stderr.strip()[-1500:]}")
        return failures, skipped
    for command in block.commands:
        text, why = get_runnable(command)
        if text is None:
            skipped.append(f"line {command.lineno}: {command.text} ({why})")
            continue
        try:
            done = subprocess.run(["bash", "-c", text], cwd=folder, env=env, stdin=subprocess.DEVNULL,
                                  capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            failures.append(f"README.md line {command.lineno}: `{text}` ran over {timeout:g} s: give it a "
                            "CUT_DOWN entry in tests/test_readme.py")
            continue
        where = f"README.md line {command.lineno}: `{command.text}`" + (f" (run as `{text}`)" if text != command.text
                                                                         else "")
        if done.returncode != command.status:
            tail = (done.stderr.strip() or done.stdout.strip())[-800:]
            failures.append(f"{where} exited {done.returncode}, expected {command.status} (a line that must exit "
                            f"otherwise starts its comment with `# exit N`): {tail}")
            continue
        got = {line.strip() for line in (done.stdout + "\n" + done.stderr).splitlines()}
        missing = [line for line in command.shown if line not in got]
        if missing:
            failures.append(f"{where} does not print the line(s) the README shows: {missing}; it printed: "
                            f"{(done.stdout + done.stderr).strip()[-800:]}")
    return failures, skipped


BLOCKS = parse_readme(README.read_text(encoding="utf-8"))

#: R2255: the blocks (by their first command) whose commands read nothing an earlier command of theirs
#: writes: each command runs as its own case in its own scratch folder, so that `pytest -n auto` spreads a
#: long block over the workers (the paper/benchmark block alone took 170 s as one case)
INDEPENDENT = ("ostlab experiment paper --quick --out report/",)


def get_cases(blocks: list[Block]) -> list:
    """R2255: one case a block, or a command for the blocks of INDEPENDENT."""
    cases = []
    for b in blocks:
        if b.kind == "sh" and b.commands and b.commands[0].text in INDEPENDENT:
            cases += [pytest.param(Block(b.kind, c.lineno, [c]), id=f"line{c.lineno}-{b.kind}") for c in b.commands]
        else:
            cases.append(pytest.param(b, id=f"line{b.lineno}-{b.kind}"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("block", get_cases(BLOCKS))
def test_R2255_every_readme_block_runs_as_written(block, tmp_path):
    failures, skipped = run_block(block, make_scratch(tmp_path / "scratch"))
    assert not failures, "\n".join(failures)
    if skipped and all(get_runnable(c)[0] is None for c in block.commands):
        pytest.skip("nothing to run here: " + "; ".join(skipped))


def test_R2255_the_readme_has_blocks_of_every_kind():
    kinds = {b.kind for b in BLOCKS}
    assert {"sh", "console", "python"} <= kinds
    assert sum(len(b.commands) for b in BLOCKS) >= 40


def test_R2255_an_independent_block_is_one_case_per_command():
    """R2255: every INDEPENDENT entry names a block's first command, and its commands become single cases."""
    firsts = {b.commands[0].text: b for b in BLOCKS if b.kind == "sh" and b.commands}
    assert set(INDEPENDENT) <= set(firsts), f"INDEPENDENT names no block: {set(INDEPENDENT) - set(firsts)}"
    cases = get_cases(BLOCKS)
    for first in INDEPENDENT:
        block = firsts[first]
        mine = [c.values[0] for c in cases
                if c.values[0].commands and c.values[0].commands[0].lineno in {x.lineno for x in block.commands}]
        assert [m.commands for m in mine] == [[x] for x in block.commands]
    assert sum(len(c.values[0].commands) for c in cases) == sum(len(b.commands) for b in BLOCKS)


def test_R2255_every_cut_down_names_a_readme_line():
    lines = {c.text for b in BLOCKS for c in b.commands}
    stale = sorted(set(CUT_DOWN) - lines)
    assert not stale, f"CUT_DOWN entries for lines the README no longer has: {stale}"


def test_R2255_ci_runs_the_readme_test_command():
    command = get_test_command(README.read_text(encoding="utf-8"))
    assert command.startswith("pip install -e '.[test]' && pytest")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert command in [line.strip() for line in ci], f".ci/run must run the README's test command: {command}"


def test_R2255_conventions_parse_exit_codes_continuations_and_console_output():
    text = ("```sh\nostlab run  # the default\nostlab check --scenario x \\\n  --protocol hcp  # exit 10: found\n"
            "echo '# not a comment'\n```\n```console\n$ ostlab vectors path\n/some/where\n$ true # exit 0\n```\n")
    sh, console = parse_readme(text)
    assert [(c.text, c.status) for c in sh.commands] == [
        ("ostlab run", 0), ("ostlab check --scenario x    --protocol hcp", 10), ("echo '# not a comment'", 0)]
    assert sh.commands[1].lineno == 3
    assert [(c.text, c.shown) for c in console.commands] == [("ostlab vectors path", ["/some/where"]), ("true", [])]
    assert get_runnable(Command(1, "pip install -e . && ostlab run")) == ("ostlab run", "")
    assert get_runnable(Command(1, "pip install -e '.[test]' && pytest -n auto"))[0] is None
    assert get_runnable(Command(1, "ostlab bench cli"))[0] == CUT_DOWN["ostlab bench cli"]


def test_R2255_negative_control_the_lines_the_issue_found_fail(tmp_path):
    """The README lines issue 24 measured as broken are each caught: a shell pipeline of choices, a file
    made only later, a literal `...`, a wrong exit status, and output the command does not print."""
    text = ("```sh\nostlab run --protocol hcp --deadlock priority|timeout|none\nostlab run s.json --no-trace\n"
            "ostlab scenario generate -n 2 -m 2 -s 3 --width 8 --height 4 --out s.json\n"
            "ostlab check --protocol hcp --deadlock none ...\nostlab run examples/hcp-deadlock.json --protocol hcp "
            "--deadlock none --no-trace\n```\n"
            "```console\n$ ostlab vectors path\n/not/where/it/is\n```\n")
    sh, console = parse_readme(text)
    failures, _ = run_block(sh, make_scratch(tmp_path / "a"))
    assert [f.split(":")[0] for f in failures] == ["README.md line 2", "README.md line 3", "README.md line 5",
                                                  "README.md line 6"]
    assert "exited 127" in failures[0] and "exited 1, expected 0" in failures[3]
    failures, _ = run_block(console, make_scratch(tmp_path / "b"))
    assert len(failures) == 1 and "/not/where/it/is" in failures[0]
