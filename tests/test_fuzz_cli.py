"""The command-line fuzz campaign (SPEC.md R2220-R2226) in CI: every class, zero failures, negative controls."""

from __future__ import annotations

import json
import os
import zlib

import pytest
from click.testing import CliRunner

from ostlab import fuzz_cli
from ostlab.cli import cli

#: Output cases CI leaves to the long campaign: commands whose valid runs take seconds to minutes.
SLOW_OUTPUT_COMMANDS = ("conform", "vectors", "experiment")


def quick(case) -> bool:
    """R2226, R2239: CI's selection: every class, without the slow commands' valid runs (their output, late-file
    and forged-file cases: ``vectors build`` and ``experiment`` build a corpus or run a sweep)."""
    if case.kind in ("output-path", "late-file") and case.argv[0] in SLOW_OUTPUT_COMMANDS:
        return False
    if case.kind == "streams" and case.process is not None:  # real processes: a full device and a closed stdin
        return case.process.get("stdout") in ("full", None)
    if case.kind == "trace-records":  # every other confusion (a fixed half: the blob's CRC)
        return zlib.crc32(case.files["bad.mcap"] + " ".join(case.argv).encode()) % 2 == 0
    return not (case.kind == "forged-files" and case.argv[0] in ("vectors", "experiment"))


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


# -- R2237-R2238: the classes of issue 21, each with a negative control -------------------------------------
def test_R2237_the_new_classes_are_generated_with_zero_failures(report):
    for cls in ("streams", "devices", "size-bounds", "trace-records", "forged-files", "late-file", "signals"):
        row = report["classes"][cls]
        assert row["tried"] > 0 and row["failures"] == row["exit3"] == row["hangs"] == row["lost"] == 0, (cls, row)
    assert report["classes"]["trace-records"]["exit2"] > 250  # type-confused records refused, not passed
    assert report["classes"]["late-file"]["exit2"] == report["classes"]["late-file"]["tried"]


def _only(cls, test):
    return lambda case: case.kind == cls and test(case)


def test_R2238_negative_control_streams_without_the_guard_exit_3(monkeypatch):
    import contextlib

    import ostlab.cli as c

    monkeypatch.setattr(c, "_guard_streams", contextlib.nullcontext)
    r = fuzz_cli.run_cli_campaign(("streams",), select=_only("streams", lambda k: k.process is None and
                                  k.streams.get("stdout") == "full" and k.argv[0] in ("schedule", "run")))
    assert r["classes"]["streams"]["exit3"] >= 2


def test_R2238_negative_control_devices_read_as_files_hang(monkeypatch):
    import ostlab.spec.reading as reading

    monkeypatch.setattr(reading, "open_input_file", lambda path, source=None: open(path, "rb"))
    r = fuzz_cli.run_cli_campaign(("devices",), seconds=2, select=_only(
        "devices", lambda k: "in.fifo" in k.argv and k.argv[0] in ("run", "schedule")))
    assert r["classes"]["devices"]["hangs"] >= 2


def test_R2238_negative_control_unbounded_reads_accept_what_is_over_the_bound(monkeypatch):
    import ostlab.spec.reading as reading

    read = reading.read_input_file
    monkeypatch.setattr(reading, "read_input_file", lambda path, limit, source=None, what="": read(
        path, 1 << 40, source, what))
    r = fuzz_cli.run_cli_campaign(("size-bounds",), select=_only("size-bounds", lambda k: k.argv[0] == "schedule"))
    assert r["classes"]["size-bounds"]["failures"] == 1
    assert "must be refused" in r["failures"][0]["failure"]


def test_R2238_negative_control_records_unchecked_are_passed_or_crash(monkeypatch):
    import ostlab.traces.reader as reader

    monkeypatch.setattr(reader, "check_record", lambda *a, **k: None)
    r = fuzz_cli.run_cli_campaign(("trace-records",), select=_only("trace-records", lambda k: k.argv[0] == "view"))
    row = r["classes"]["trace-records"]
    assert row["failures"] > 20 and row["exit3"] > 0


def test_R2238_negative_control_a_ledger_read_by_a_lax_reader_crashes(monkeypatch):
    import ostlab.outputs as outputs

    monkeypatch.setattr(outputs, "parse_json_text", json.loads)
    r = fuzz_cli.run_cli_campaign(("forged-files",), select=_only("forged-files", lambda k: k.ledger is not None))
    assert r["classes"]["forged-files"]["exit3"] >= 2


def test_R2238_negative_control_a_final_step_that_replaces_loses_the_late_file(monkeypatch):
    import ostlab.outputs as outputs

    monkeypatch.setattr(outputs, "_commit", lambda tmp, real, force, shown: os.replace(tmp, real))
    r = fuzz_cli.run_cli_campaign(("late-file",), select=_only("late-file", lambda k: k.argv[0] in ("run", "scenario")))
    assert r["classes"]["late-file"]["lost"] == 2


def test_R2238_negative_control_signals_without_handlers_leave_temporary_files(monkeypatch):
    monkeypatch.setattr(fuzz_cli, "SUBPROCESS_PRELUDE",
                        "import contextlib, ostlab.cli as c\nc._clean_signals = contextlib.nullcontext")
    r = fuzz_cli.run_cli_campaign(("signals",), select=_only("signals", lambda k: k.argv[0] == "run"))
    assert r["classes"]["signals"]["failures"] >= 2
    assert any("temporary files left" in f["failure"] or "exit -" in f["failure"] for f in r["failures"])
