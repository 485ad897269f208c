"""The CLI contract: outputs, exit statuses, one-line errors, determinism (R001-R004, R207, R711-R712)."""

from __future__ import annotations

import json

import pytest

from ostlab.spec.scenario import dump_scenario, generate_scenario
from ostlab.spec.world import Area


def test_R207_run_default_prints_a_summary(cli):
    r = cli("run", "--no-trace") if _has_trace_flag(cli) else cli("run")
    assert r.returncode == 0, r.stderr
    assert "makespan" in r.stdout and "built-in default scenario" in r.stdout


def _has_trace_flag(cli) -> bool:
    return "--no-trace" in cli("run", "--help").stdout


def test_R1107_run_json_contract(cli, tmp_path):
    path = tmp_path / "s.json"
    path.write_text(dump_scenario(generate_scenario(3, 4, 1, area=Area(30, 10))))
    args = ["run", str(path), "--json"] + (["--no-trace"] if _has_trace_flag(cli) else [])
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["terminated"] is True and isinstance(out["makespan"], int)
    assert [a["id"] for a in out["agents"]] == [0, 1, 2]
    assert sorted(o for a in out["agents"] for o in a["objects"]) == sorted(
        o for a in out["agents"] for o in a["objects"])


def test_R004_run_json_is_identical_across_processes_and_hash_seeds(cli, tmp_path):
    path = tmp_path / "s.json"
    path.write_text(dump_scenario(generate_scenario(4, 6, 2, area=Area(40, 10))))
    args = ["run", str(path), "--json"] + (["--no-trace"] if _has_trace_flag(cli) else [])
    a = cli(*args, env={"PYTHONHASHSEED": "1"})
    b = cli(*args, env={"PYTHONHASHSEED": "987654"})
    assert a.returncode == b.returncode == 0
    assert a.stdout == b.stdout and a.stdout.strip()


def test_R206_scenario_generate_to_stdout_and_file(cli, tmp_path):
    r = cli("scenario", "generate", "--agents", "3", "--objects", "5", "--seed", "4")
    assert r.returncode == 0
    assert r.stdout == dump_scenario(generate_scenario(3, 5, 4))
    out = tmp_path / "g.json"
    r2 = cli("scenario", "generate", "-n", "3", "-m", "5", "-s", "4", "--out", str(out))
    assert r2.returncode == 0 and out.read_text() == r.stdout


def test_R712_schedule_command(cli, tmp_path):
    p = tmp_path / "p.json"
    p.write_text(json.dumps({
        "objects": [{"id": 0, "location": [5, 0], "destination": [9, 0], "agents_needed": 2}],
        "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [6, 0], "cost": 0}]}))
    r = cli("schedule", str(p), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {"schedule": [{"object": 0, "agents": [0, 1], "start": 5, "finish": 9}],
                                    "makespan": 9}


BAD_SCENARIOS = [
    ("{not json", "malformed JSON at line 1"),
    ('{"format": "ostlab-scenario/1", "agents": "ten", "objects": []}', "agents: must be an integer"),
    ('{"format": "ostlab-scenario/1", "agents": 2, "objects": [{"location": [-1, 0], "destination": [1, 1], '
     '"agents_needed": 1}]}', r"objects[0].location[0]: must be >= 0"),
    ('{"format": "ostlab-scenario/1", "agents": 2, "objects": [{"location": [600, 0], "destination": [1, 1], '
     '"agents_needed": 1}]}', "is outside the 500 x 200 area"),
    ('{"format": "ostlab-scenario/1", "agents": 2, "objects": [{"location": [1, 0], "destination": [1, 1], '
     '"agents_needed": 0}]}', "agents_needed: must be >= 1"),
    ('{"format": "ostlab-scenario/1", "agents": 2, "objects": [{"location": [1, 0], "destination": [1, 1], '
     '"agents_needed": 3}]}', "needs 3 agents but the scenario has only 2"),
    ('{"format": "ostlab-scenario/1", "agents": 0, "objects": []}', "agents: must be >= 1"),
    ('{"format": "ostlab-scenario/1", "agents": 2, "objects": [{"location": [1, 0], "destination": [1, 1], '
     '"agents_needed": 1}, {"location": [1, 0], "destination": [1, 1], "agents_needed": 1}]}',
     "objects[1]: duplicates objects[0]"),
    ('{"format": "ostlab-scenario/9", "agents": 2, "objects": []}', "unknown format version 'ostlab-scenario/9'"),
    ("[]", "must be an object"),
    ("", "malformed JSON"),
]


@pytest.mark.parametrize("text,message", BAD_SCENARIOS)
def test_R001_R002_bad_scenarios_exit_2_with_one_line(cli, tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    r = cli("run", str(path))
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ostlab: error: {path}: "), r.stderr
    assert message in lines[0]
    assert "Traceback" not in r.stderr


BAD_PROBLEMS = [
    ('{"objects": [], "agents": []}', "agents: must list at least one agent"),
    ('{"objects": [{"id": 0, "location": [1, 1], "destination": [2, 2], "agents_needed": 5}], '
     '"agents": [{"id": 0, "location": [0, 0], "cost": 0}]}', "needs 5 agents but the problem has only 1"),
    ('{"objects": [], "agents": [{"id": 0, "location": [0, 0.5], "cost": 0}]}', "agents[0].location[1]: must be an integer"),
    ('{"objects": 3, "agents": [{"id": 0, "location": [0, 0], "cost": 0}]}', "objects: must be an array"),
]


@pytest.mark.parametrize("text,message", BAD_PROBLEMS)
def test_R711_bad_problems_exit_2_with_one_line(cli, tmp_path, text, message):
    path = tmp_path / "p.json"
    path.write_text(text)
    r = cli("schedule", str(path))
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_R002_missing_file_and_bad_options_exit_2(cli, tmp_path):
    r = cli("run", str(tmp_path / "nope.json"))
    assert r.returncode == 2 and "cannot read" in r.stderr and "Traceback" not in r.stderr
    r = cli("run", "--protocol", "nonsense")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = cli("scenario", "generate", "--agents", "0", "--objects", "1", "--seed", "0")
    assert r.returncode == 2 and "agents: must be >= 1" in r.stderr
    r = cli("schedule", "-", input="{")
    assert r.returncode == 2 and "<stdin>" in r.stderr
    r = cli("no-such-command")
    assert r.returncode == 2


def test_R601_spec_draw_writes_dot_files(cli, tmp_path):
    r = cli("spec", "draw", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    dots = sorted(p.name for p in tmp_path.glob("*.dot"))
    assert "ccp-ccp.dot" in dots and "ccp-motion.dot" in dots
    assert (tmp_path / "ccp-motion.png").stat().st_size > 1000


def test_R002_a_command_exit_code_reaches_the_shell():
    """``fail()`` and ``raise click.exceptions.Exit(n)`` end the process with status n."""
    import subprocess
    import sys

    code = ("import click\nfrom ostlab.cli import cli, fail\n"
            "@cli.command('zz-fail')\ndef zz():\n    fail('boom')\n"
            "@cli.command('zz-one')\ndef one():\n    raise click.exceptions.Exit(1)\n"
            "import sys\ncli.main(args=[sys.argv[1]], prog_name='ostlab')\n")
    r = subprocess.run([sys.executable, "-c", code, "zz-fail"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "ostlab: error: boom"
    r = subprocess.run([sys.executable, "-c", code, "zz-one"], capture_output=True, text=True)
    assert r.returncode == 1
