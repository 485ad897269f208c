"""The fast engine by default, the step engine as the reference of ``replay --verify`` (R1952)."""

from __future__ import annotations

import json

from click.testing import CliRunner

from ostlab import runner
from ostlab.cli import cli
from ostlab.commands.core import ENGINE_NAMES
from ostlab.commands.traces import verify_trace
from ostlab.traces import open_trace


def test_engine_names_are_the_runners_R1952():
    """R1952: ``--engine`` offers exactly the runner's engines, listed in its help."""
    assert sorted(ENGINE_NAMES) == sorted(runner.ENGINES)
    out = CliRunner().invoke(cli, ["run", "--help"]).output
    assert "[fast|step]" in out and "default: fast" in out
    bad = CliRunner().invoke(cli, ["run", "--engine", "nosuch", "--no-trace"])
    assert bad.exit_code == 2


def test_run_defaults_to_the_fast_engine_R1952(tmp_path, monkeypatch):
    """R1952: ``ostlab run`` without --engine runs the fast engine and records it; the summary is step's."""
    used = []
    for name in ENGINE_NAMES:
        real = runner.ENGINES[name]
        monkeypatch.setitem(runner.ENGINES, name, lambda *a, _n=name, _r=real: used.append(_n) or _r(*a))
    default = CliRunner().invoke(cli, ["run", "--json", "--trace", str(tmp_path / "f.mcap")])
    step = CliRunner().invoke(cli, ["run", "--json", "--no-trace", "--engine", "step"])
    assert default.exit_code == 0 and step.exit_code == 0
    assert used == ["fast", "step"]
    assert json.loads(default.stdout.splitlines()[-1]) == json.loads(step.stdout.splitlines()[-1])
    with open_trace(tmp_path / "f.mcap") as reader:
        assert reader.run_config["engine"] == "fast"


def test_replay_verify_reruns_on_the_step_engine_R1952(tmp_path, monkeypatch):
    """R1952: a trace recorded by the fast engine is verified against the step engine, not itself."""
    path = tmp_path / "f.mcap"
    assert CliRunner().invoke(cli, ["run", "--trace", str(path)]).exit_code == 0
    assert verify_trace(str(path)).equivalent

    def broken(*args):
        raise AssertionError("replay --verify must not re-run on the fast engine")

    monkeypatch.setitem(runner.ENGINES, "fast", broken)
    result = CliRunner().invoke(cli, ["replay", str(path), "--verify"])
    assert result.exit_code == 0, result.output
    assert "identical" in result.output
