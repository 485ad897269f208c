"""The command-line fuzz campaign (SPEC.md R2220-R2226) in CI: every class, zero failures, negative controls."""

from __future__ import annotations

import json
import os

import pytest
from click.testing import CliRunner

from ostlab import fuzz_cli
from ostlab.cli import cli

#: Output cases CI leaves to the long campaign: commands whose valid runs take seconds to minutes.
SLOW_OUTPUT_COMMANDS = ("conform", "vectors", "experiment")


def quick(case) -> bool:
    """R2226: CI's selection: every class, without the slow commands' output cases."""
    return not (case.kind == "output-path" and case.argv[0] in SLOW_OUTPUT_COMMANDS)


@pytest.fixture(scope="module")
def report():
    return fuzz_cli.run_cli_campaign(seconds=30, select=quick)


def test_R2220_every_command_has_a_base_invocation(report):
    assert report["uncovered"] == [], "commands the fuzz campaign does not cover: " + ", ".join(report["uncovered"])
    leaves = fuzz_cli.get_leaf_commands()
    assert ("run",) in leaves and ("scenario", "generate") in leaves and ("campaign", "fuzz") in leaves


def test_R2221_every_class_is_tried(report):
    assert set(report["classes"]) == set(fuzz_cli.CLASSES)
    assert all(row["tried"] > 0 for row in report["classes"].values()), report["classes"]


def test_R2222_R2223_zero_exit_3_zero_hangs_zero_lost_files(report):
    assert report["failures"] == [], json.dumps(report["failures"][:10], indent=1)
    total = {c: sum(row[c] for row in report["classes"].values()) for c in ("exit3", "hangs", "lost")}
    assert total == {"exit3": 0, "hangs": 0, "lost": 0}
    assert report["classes"]["output-path"]["exit2"] > 0  # the hostile outputs were refused, not ignored


def test_R2224_cases_are_a_fixed_list(tmp_path, monkeypatch):
    monkeypatch.setenv("OSTLAB_STATE_DIR", str(tmp_path))
    fx = fuzz_cli._make_fixtures(str(tmp_path))
    a, _ = fuzz_cli.build_cases(fx)
    b, _ = fuzz_cli.build_cases(fx)
    assert [c.argv for c in a] == [c.argv for c in b] and len(a) > 300


def test_R2225_campaign_prints_the_table_and_exits_by_failures(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["campaign", "fuzz", "--inputs", "5", "--only", "mutation",
                                 "--only", "conflicting-options"], prog_name="ostlab")
    assert r.exit_code == 0, r.output
    assert "conflicting-options" in r.stdout and "tried" in r.stdout and "failures" in r.stdout
    j = CliRunner().invoke(cli, ["campaign", "fuzz", "--inputs", "5", "--only", "stdin", "--json"], prog_name="ostlab")
    doc = json.loads(j.stdout)
    assert doc["cli"]["classes"]["stdin"]["tried"] == 24 and "mutation" not in doc


def test_R2226_negative_control_a_generator_without_its_check_hangs(monkeypatch):
    """With R208's check removed, the campaign finds the generator's endless redraw loop (a hang)."""
    import ostlab.spec.scenario as scenario

    monkeypatch.setattr(scenario, "compute_distinct_object_count", lambda area, top: 10 ** 9)
    r = fuzz_cli.run_cli_campaign(("generator-feasibility",), seconds=2,
                                  select=lambda c: c.argv[5] in ("3", "13"))  # one past: 1x2 and 2x2
    assert r["classes"]["generator-feasibility"]["hangs"] == 2


def test_R2226_negative_control_a_writer_that_ignores_r2201_loses_the_file(monkeypatch):
    import ostlab.outputs as outputs

    monkeypatch.setattr(outputs, "check_outputs", lambda *a, **k: None)  # neither the check (R2201) ...
    monkeypatch.setattr(outputs, "_commit", lambda tmp, real, force, shown: os.replace(tmp, real))  # ... nor R2228
    r = fuzz_cli.run_cli_campaign(("output-path",), select=lambda c: c.argv[:2] == ["scenario", "generate"])
    assert r["classes"]["output-path"]["lost"] == 1
    assert any("lost data: theirs.out" in f["failure"] for f in r["failures"])


def test_R2226_negative_control_a_reader_that_accepts_repeated_keys(monkeypatch):
    import ostlab.spec.jsontext as jsontext

    monkeypatch.setattr(jsontext, "_pairs", dict)
    r = fuzz_cli.run_cli_campaign(("duplicate-keys",))
    assert r["classes"]["duplicate-keys"]["failures"] > 0
    assert all("must be refused" in f["failure"] or "not for the duplicate-keys" in f["failure"] for f in r["failures"])
