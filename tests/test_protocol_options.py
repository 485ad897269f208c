"""Protocol options: which protocol takes which, their values, their errors (R1302, R1403)."""

from __future__ import annotations

import json

import pytest

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.errors import InputError
from ostlab.spec.options import PROTOCOL_OPTIONS, get_flag, parse_protocol_options
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

TINY = generate_scenario(agents=2, objects=2, seed=3, nmax=2, area=Area(12, 6))


def test_valid_options_become_sorted_pairs():
    """R1302, R1403: accepted options come back as sorted (name, value) pairs."""
    assert parse_protocol_options("hcp", {"timeout": 9, "deadlock": "timeout", "backoff": 2}) == (
        ("backoff", 2), ("deadlock", "timeout"), ("timeout", 9))
    assert parse_protocol_options("ccp-batch", {"batch_size": 3}) == (("batch_size", 3),)
    assert parse_protocol_options("ccp", {}) == ()


@pytest.mark.parametrize("protocol, given, fragment", [
    ("ccp", {"deadlock": "none"}, "--deadlock: applies only to --protocol hcp, not ccp"),
    ("ccp-coordinator", {"batch_size": 2}, "--batch-size: applies only to --protocol ccp-batch"),
    ("hcp", {"batch_size": 2}, "--batch-size: applies only to --protocol ccp-batch, not hcp"),
    ("hcp", {"deadlock": "maybe"}, "--deadlock: must be one of none, priority, timeout"),
    ("hcp", {"timeout": 10}, "--timeout: applies only with --deadlock timeout, not priority"),
    ("hcp", {"deadlock": "none", "backoff": 3}, "--backoff: applies only with --deadlock timeout, not none"),
    ("hcp", {"deadlock": "timeout", "timeout": 0}, "--timeout: must be an integer >= 1, got 0"),
    ("ccp-batch", {"batch_size": -1}, "--batch-size: must be an integer >= 1, got -1"),
    ("ccp-batch", {"batch_size": True}, "--batch-size: must be an integer >= 1"),
    ("ccp", {"colour": "red"}, "--colour: is not a known protocol option"),
])
def test_bad_options_name_the_flag(protocol, given, fragment):
    """R1302, R1403: an option for another protocol, or a bad value, is an InputError naming the flag."""
    with pytest.raises(InputError) as err:
        parse_protocol_options(protocol, given)
    assert fragment in err.value.one_line()


def test_every_option_has_a_flag():
    """R1302: options are spelled on the command line as --name-with-dashes."""
    assert sorted(get_flag(n) for n in PROTOCOL_OPTIONS) == ["--backoff", "--batch-size", "--deadlock", "--timeout"]


def test_the_engine_rejects_bad_options_too():
    """R1302: RunOptions.extra is validated by the protocol logic as well (library use)."""
    with pytest.raises(InputError):
        run_scenario(TINY, RunOptions(protocol="hcp", extra=(("deadlock", "sometimes"),)))
    with pytest.raises(InputError):
        run_scenario(TINY, RunOptions(protocol="ccp-batch", extra=(("batch_size", 0),)))
    with pytest.raises(InputError):
        run_scenario(TINY, RunOptions(protocol="ccp-coordinator", extra=(("batch_size", 2),)))


@pytest.mark.parametrize("args, fragment", [
    (["--protocol", "ccp", "--deadlock", "none"], "--deadlock: applies only to --protocol hcp"),
    (["--protocol", "hcp", "--deadlock", "bogus"], "--deadlock: must be one of"),
    (["--protocol", "hcp", "--timeout", "5"], "--timeout: applies only with --deadlock timeout"),
    (["--protocol", "hcp", "--deadlock", "timeout", "--backoff", "0"], "--backoff: must be an integer >= 1"),
    (["--protocol", "ccp", "--batch-size", "3"], "--batch-size: applies only to --protocol ccp-batch"),
    (["--protocol", "ccp-batch", "--batch-size", "zero"], "--batch-size"),
    (["--protocol", "nope"], "--protocol"),
])
def test_cli_bad_options_exit_2_with_one_line(cli, tmp_path, args, fragment):
    """R1302, R1403: bad protocol options on the command line: one line on stderr, exit status 2."""
    path = tmp_path / "s.json"
    from ostlab.spec.scenario import dump_scenario

    path.write_text(dump_scenario(TINY))
    proc = cli("run", str(path), *args, "--no-trace")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ostlab: error:") and fragment in lines[0], proc.stderr
    assert proc.stdout == ""


@pytest.mark.parametrize("args", [
    ["--protocol", "hcp", "--deadlock", "timeout", "--timeout", "7", "--backoff", "2"],
    ["--protocol", "hcp", "--deadlock", "none"],
    ["--protocol", "ccp-batch", "--batch-size", "1"],
    ["--protocol", "ccp-coordinator"],
])
def test_cli_good_options_run(cli, tmp_path, args):
    """R1302, R1403: valid options are accepted and recorded in the run."""
    path = tmp_path / "s.json"
    from ostlab.spec.scenario import dump_scenario

    path.write_text(dump_scenario(TINY))
    proc = cli("run", str(path), *args, "--json", "--no-trace")
    summary = json.loads(proc.stdout)
    assert proc.returncode == (0 if summary["verdict"] == "finished" else 1), proc.stderr  # R2206
    assert summary["protocol"] == args[1] and summary["verdict"] in ("finished", "deadlock")
