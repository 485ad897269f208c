"""The CLI's static command registry and its lazy start (R1950, R1951)."""

from __future__ import annotations

import importlib
import json
import pkgutil
import subprocess
import sys

from click.testing import CliRunner

import ostlab
import ostlab.commands
from ostlab.cli import COMMAND_REGISTRY, cli, get_command_modules
from ostlab.commands.schedule import is_small_problem
from ostlab.refimpl.fast.coord import compute_schedule_fast
from ostlab.spec.coordination import Problem, ProblemAgent, ProblemObject, compute_schedule, schedule_to_json


def get_short_help(command) -> str:
    """What ``--help`` abbreviates for a command: its short_help, else its docstring's first paragraph."""
    text = command.short_help or (command.help or "").split("\n\n")[0]
    return " ".join(text.split())


def get_defined_commands() -> dict[str, tuple[str, str]]:
    """Every command the ``ostlab/commands/*`` modules define: name -> (module, short help)."""
    out = {}
    for info in sorted(pkgutil.iter_modules(ostlab.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"ostlab.commands.{info.name}")
        for command in module.COMMANDS:
            out[command.name] = (info.name, get_short_help(command))
    return out


def get_registry_problems(registry: dict) -> list[str]:
    """R1950: how ``registry`` differs from what the modules define (empty when in step)."""
    defined = get_defined_commands()
    problems = []
    for name, (module, text) in sorted(defined.items()):
        line = f'"{name}": ("{module}", {text!r}),'
        if name not in registry:
            problems.append(f"missing: {line}")
            continue
        modules = registry[name][0]
        first = modules if isinstance(modules, str) else modules[0]
        if first != module or " ".join(registry[name][1].split()) != text:
            problems.append(f"stale entry for {name!r}; expected {line}")
    problems += [f"{name!r} is registered but no module defines it" for name in sorted(set(registry) - set(defined))]
    named = {m for entry in registry.values() for m in ((entry[0],) if isinstance(entry[0], str) else entry[0])}
    every = {m.name for m in pkgutil.iter_modules(ostlab.commands.__path__)}
    problems += [f"module {m} is in no registry entry (its commands would never load)" for m in sorted(every - named)]
    return problems


def test_command_registry_matches_the_modules_R1950():
    """R1950: the static registry lists every command with its module and short help, nothing else."""
    assert get_registry_problems(COMMAND_REGISTRY) == []


def test_command_registry_check_catches_drift_R1950():
    """Negative control: a stale help, a missing command and a phantom command are each reported."""
    stale = {**COMMAND_REGISTRY, "run": ("core", "Run something else.")}
    missing = {k: v for k, v in COMMAND_REGISTRY.items() if k != "diff"}
    phantom = {**COMMAND_REGISTRY, "nosuch": ("core", "No such command.")}
    assert any("stale entry for 'run'" in p for p in get_registry_problems(stale))
    assert any(p.startswith('missing: "diff"') for p in get_registry_problems(missing))
    assert any("'nosuch' is registered" in p for p in get_registry_problems(phantom))


def test_help_lists_every_registered_command_R1950():
    """R1950: ``ostlab --help`` lists each command with the start of its short help."""
    out = CliRunner().invoke(cli, ["--help"]).output
    for name, (_, text) in COMMAND_REGISTRY.items():
        row = next((line for line in out.splitlines() if line.split()[:1] == [name]), None)
        assert row is not None, name
        assert " ".join(text.split()).startswith(row.split(None, 1)[1].rstrip(".").rstrip())


def test_extending_modules_are_loaded_with_their_group_R1950():
    """R1950: a group extended by a second module (campaign: commands/faults.py, commands/fuzz.py) has all its subcommands."""
    assert get_command_modules("campaign") == ("faults", "fuzz")
    out = CliRunner().invoke(cli, ["campaign", "--help"]).output
    assert "faults" in out and "fuzz" in out


def _modules_loaded_by(argv: list[str]) -> set[str]:
    code = ("import sys\nfrom ostlab.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print('\\n'.join(sorted(sys.modules)), file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, check=True)
    return set(proc.stderr.split())


def test_cli_start_loads_no_command_module_R1950():
    """R1950: ``ostlab --help`` imports no ``ostlab.commands`` module and none of the heavy libraries."""
    loaded = _modules_loaded_by(["--help"])
    assert "ostlab.cli" in loaded
    heavy = {"numpy", "matplotlib", "jsonschema", "networkx", "mcap", "ostlab.refimpl.engine", "ostlab.traces.reader"}
    assert not heavy & loaded
    assert not {m for m in loaded if m.startswith("ostlab.commands")}


def test_small_schedule_loads_no_numpy_R1951(tmp_path):
    """R1951: ``ostlab schedule`` on a small problem uses the spec's algorithm and never loads numpy."""
    path = tmp_path / "p.json"
    path.write_text(json.dumps({
        "objects": [{"id": 0, "location": [5, 0], "destination": [9, 0], "agents_needed": 2},
                    {"id": 1, "location": [1, 1], "destination": [1, 4], "agents_needed": 1}],
        "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [6, 0], "cost": 0}]}))
    loaded = _modules_loaded_by(["schedule", str(path)])
    assert "ostlab.commands.schedule" in loaded and "ostlab.spec.coordination" in loaded
    assert "numpy" not in loaded and "ostlab.commands.core" not in loaded


def _problem(m: int, n: int) -> Problem:
    objs = [ProblemObject(i, ((7 * i) % 53, (3 * i) % 29), ((11 * i + 5) % 53, (i * i) % 29), 1 + i % min(n, 3))
            for i in range(m)]
    return Problem.build(objs, [ProblemAgent(j, ((13 * j) % 53, 0), j % 4) for j in range(n)])


def test_schedule_paths_give_the_same_schedule_R1951():
    """R1951 with R1506: both sides of the size threshold print what compute_schedule prints."""
    small, large = _problem(8, 3), _problem(70, 20)
    assert is_small_problem(small) and not is_small_problem(large)
    for p in (small, large):
        assert schedule_to_json(compute_schedule_fast(p)) == schedule_to_json(compute_schedule(p))
