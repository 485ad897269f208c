"""The run level: a positive vector passes only exact; unreadable traces (CONFORMANCE.md R1813-R1817, R1864)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ostlab.harness import build_corpus, get_default_corpus_dir, load_corpus, run_suite, write_corpus
from ostlab.harness.run_level import check_transitions, compute_events_digest
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

HERE = Path(__file__).resolve().parent
SERVE = [sys.executable, "-m", "ostlab", "serve"]
HOSTILE = [sys.executable, str(HERE / "impls" / "hostile.py")]
WRONG = [sys.executable, str(HERE / "impls" / "wrong.py")]
ONE = ["run/001-two-agents", "negative/run-003-unknown-protocol"]


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    root = tmp_path_factory.mktemp("run1")
    write_corpus(root, build_corpus(levels=("run",), ids=ONE))
    return load_corpus(root)


def _first(report):
    return report.results[0]


def test_serve_is_exact_and_rejects_unknown_protocols_R1813_R1814_R1817(one):
    report = run_suite(SERVE, one, timeout=30)
    assert [(r.status, r.reason) for r in report.results] == [("pass", "exact"), ("pass", "")]


def test_other_keyframes_fail_R1106_R1863(one):
    """Keyframes at another interval than the request's break R1106: not valid (R1863)."""
    r = _first(run_suite(HOSTILE + ["trace_other_keyframes"], one, timeout=30))
    assert r.status == "fail"
    assert r.reason.startswith("differs from the reference trace at event 1: step 7, channel keyframe: <event>: "
                               "expected <absent>, got keyframe")
    assert "R1106: no keyframe at step 10 (interval 10)" in r.reason


def test_a_private_keyframe_field_is_a_free_difference_R1837_R1864(one):
    """R1837's table: a keyframe agent field beyond R1106's (protocol-private state) is free: exact."""
    r = _first(run_suite(HOSTILE + ["trace_extra_field"], one, timeout=30))
    assert (r.status, r.reason) == ("pass", "exact")


@pytest.mark.parametrize("mode", ["trace_uncompressed", "trace_zstd_raw_blocks"])
def test_uncompressed_chunks_of_another_size_pass_exact_R1838_R1864(one, mode):
    """R1838: the trace is judged on what it decodes to: the reference's records in uncompressed 4 KiB
    chunks (as an implementation without a zstd encoder writes them, through mcap's public API), or in
    zstd frames of raw (stored) blocks, are exact."""
    r = _first(run_suite(HOSTILE + [mode], one, timeout=30))
    assert (r.status, r.reason) == ("pass", "exact")


def test_channels_in_the_order_r1101_used_to_list_fail_R1101_R1204_R1868(one):
    """R1101 now lists the topics in R1204's registration order (summary before fault): the old reading
    (fault before summary) fails run/001 though every event is the reference's."""
    r = _first(run_suite(HOSTILE + ["trace_r1101_old_order"], one, timeout=30))
    assert r.status == "fail" and r.reason.startswith("the events are the reference's; R1204: before the first "
                                                      "message the first channels are"), r.reason
    assert "'schedule', 'summary', 'fault']" in r.reason


def test_events_that_break_no_checked_rule_still_fail_R1864(tmp_path):
    """R1864, issue 23's mutant: ccp-batch batches numbered from 1 (R1428 says 0) break none of R1863's
    rules (``valid``), yet fail with the first divergence; negative control: serve passes the same vector."""
    root = tmp_path / "c"
    write_corpus(root, build_corpus(levels=("run",), ids=["run/005-ccp-batch"]))
    corpus = load_corpus(root)
    r = _first(run_suite(WRONG + ["batch_index_from_1"], corpus, timeout=30))
    assert r.status == "fail"
    assert "channel decision, agent 0: batch.index: expected 0, got 1" in r.reason
    assert "it breaks no rule the run level checks on its own (R1863)" in r.reason
    assert _first(run_suite(SERVE, corpus, timeout=30)).reason == "exact"


def test_skipped_waiting_in_the_trace_fails_with_divergence_and_violation_R1815(one):
    r = _first(run_suite(HOSTILE + ["trace_bad_transition"], one, timeout=30))
    assert r.status == "fail"
    assert "step 20, channel fsa, agent 0: to: expected 'WAITING', got 'MOVING'" in r.reason
    assert "motion HELPING --reach--> MOVING is not a row of the spec's table" in r.reason


def test_carry_off_by_one_fails_at_the_first_decision_R1815(one):
    r = _first(run_suite(WRONG + ["carry_off_by_one"], one, timeout=30))
    assert r.status == "fail"
    assert r.reason.startswith("differs from the reference trace at event ")
    assert "step 17, channel decision, agent 0: finish: expected 23, got 24" in r.reason


@pytest.mark.parametrize("mode,reason", [
    ("trace_missing", "no trace file at "),
    ("trace_truncated", "trace unreadable: truncated after step"),
    ("trace_corrupt", "trace unreadable: corrupt"),
])
def test_missing_truncated_or_corrupt_trace_fails_the_vector_R1813_R1816(one, mode, reason):
    report = run_suite(HOSTILE + [mode], one, timeout=30)
    assert _first(report).status == "fail" and reason in _first(report).reason
    assert report.results[1].status == "pass"  # the harness carried on


def test_events_digest_is_of_canonical_lines_R1814():
    events = [("fsa", 0, {"b": 1, "a": [1, 2]})]
    import hashlib

    assert compute_events_digest(events) == hashlib.sha256(b'["fsa",0,{"a":[1,2],"b":1}]\n').hexdigest()
    corpus = load_corpus(get_default_corpus_dir())
    from ostlab.traces import open_trace

    for v in [v for v in corpus.vectors if v.level == "run" and v.kind == "positive"]:
        with open_trace(str(corpus.root / v.data["expect"]["trace"])) as reader:
            assert compute_events_digest(reader.events()) == v.data["expect"]["digest"]


def test_check_transitions_accepts_the_reference_and_catches_a_skipped_state_R1815():
    s = generate_scenario(agents=2, objects=2, seed=4, nmax=2, area=Area(8, 6))
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    assert check_transitions(sink.events, "ccp", 2) == []
    i = next(k for k, (t, _, r) in enumerate(sink.events) if t == "fsa" and r["event"] == "enough_agents")
    t, st, r = sink.events[i]
    bad = sink.events[:i] + [(t, st, dict(r, event="arrive"))] + sink.events[i + 1:]
    assert "WAITING --arrive--> MOVING is not a row" in check_transitions(bad, "ccp", 2)[0]


def test_check_properties_runs_every_predicate_and_catches_an_unsent_delivery_R1815_R1827():
    """The property predicates are part of the valid verdict; a delivery nobody sent is a safety violation."""
    from ostlab.harness.run_level import check_properties

    s = generate_scenario(agents=2, objects=2, seed=4, nmax=2, area=Area(8, 6))
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    assert check_properties(sink.events, s) == []
    i = next(k for k, (t, _, _) in enumerate(sink.events) if t == "message_sent")
    broken = sink.events[:i] + sink.events[i + 1:]
    found = check_properties(broken, s)
    assert found and any(v.startswith("safety") for v in found), found


def test_check_trace_valid_names_a_lost_footer_R1839_R1207(tmp_path):
    """R1839, R1207: a trace whose footer is lost but whose summary was read is a complete run (the other
    properties hold) in an invalid file; ``valid`` names R1207 and the truncation, not the MCAP library's
    exception.  Negative control: the whole file is valid."""
    from click.testing import CliRunner

    from ostlab.cli import cli

    whole = load_corpus(get_default_corpus_dir()).root / "run" / "005-ccp-batch.mcap"
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[:-1])

    def check(path):
        return CliRunner().invoke(cli, ["check-trace", str(path)], prog_name="ostlab")

    r = check(cut)
    assert r.exit_code == 1 and "the footer is missing but the summary was read" in r.stdout
    lines = r.stdout.splitlines()
    assert [x.split()[0] for x in lines[1:] if "violation" in x] == ["valid"]
    assert lines[-1].strip().startswith("R1207: the file ends without its footer") and "R1212" in lines[-1]
    assert check(whole).exit_code == 0


def test_check_trace_reports_valid_as_a_property_never_a_pass_R1839(tmp_path):
    """R1839: ``check-trace`` judges R1863's rules on the trace alone: a reference trace holds, an invalid
    trace lists its rule (exit 1), and the trace of ccp-batch batches numbered from 1, which the run
    level fails (R1864), is valid; a faulty run's trace is not applicable (refused with --property valid)."""
    import json

    from click.testing import CliRunner

    from ostlab.cli import cli
    from ostlab.harness.run_level import write_reference_trace

    def check(*args):
        return CliRunner().invoke(cli, ["check-trace", *args], prog_name="ostlab")

    corpus = load_corpus(get_default_corpus_dir())
    r = check(str(corpus.root / "run" / "005-ccp-batch.mcap"), "--property", "valid")
    assert r.exit_code == 0 and r.stdout.split() == ["valid", "holds"], r.stdout
    bad = check(str(corpus.root / "invalid" / "run-001-late-delivery.mcap"), "--json")
    doc = json.loads(bad.stdout)
    assert bad.exit_code == 1 and not doc["properties"]["valid"]["holds"]
    assert doc["properties"]["valid"]["violations"][0]["rule"] == "R503"
    import subprocess

    data = next(v.data for v in corpus.vectors if v.id == "run/005-ccp-batch")
    wrong = tmp_path / "from1.mcap"
    from ostlab.refimpl import ccp_variants  # the batches numbered from 1, planted as wrong.py plants them

    extra = ccp_variants.BatchLogic.get_decision_extra

    def from_one(self, a):
        batch = extra(self, a)["batch"]
        return {"batch": dict(batch, index=batch["index"] + 1)}
    try:
        ccp_variants.BatchLogic.get_decision_extra = from_one
        write_reference_trace(data["request"]["scenario"], data["request"]["options"], str(wrong))
    finally:
        ccp_variants.BatchLogic.get_decision_extra = extra
    assert check(str(wrong), "--property", "valid").exit_code == 0
    from ostlab.harness.run_level import judge_run_trace

    assert judge_run_trace(str(wrong), data, corpus.root)[0] == "fail"
    faulty = tmp_path / "crash.mcap"
    assert subprocess.run([sys.executable, "-m", "ostlab", "run", "--crash", "1@20", "--trace", str(faulty)],
                          capture_output=True).returncode in (0, 1)
    out = check(str(faulty))
    assert "valid                  not applicable" in out.stdout
    assert check(str(faulty), "--property", "valid").exit_code == 2
