"""The corpus covers every protocol and the scenario space, and the run level's validator refuses
every invalid trace for the right reason (CONFORMANCE.md R1860-R1876)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.harness.coverage import get_corpus_features, get_vector_features
from ostlab.harness.vectors import VECTOR_FORMAT
from ostlab.harness.run_level import judge_trace_events
from ostlab.harness.serve import AGENT_PROTOCOLS, RUN_PROTOCOLS, Server
from ostlab.harness.stream import RULES_CHECKED
from ostlab.spec.coordination import parse_problem
from ostlab.spec.errors import InputError
from ostlab.spec.options import PROTOCOL_OPTIONS

HERE = Path(__file__).resolve().parent
HOSTILE = [sys.executable, str(HERE / "impls" / "hostile.py")]


@pytest.fixture(scope="module")
def corpus():
    return load_corpus(get_default_corpus_dir())


@pytest.fixture(scope="module")
def features(corpus):
    return get_corpus_features(corpus)


def _have(features, prefix: str) -> set[str]:
    return {f[len(prefix):] for f in features if f.startswith(prefix)}


# -- R1870: the validator's own negatives -------------------------------------------------------------

def test_every_invalid_trace_is_refused_for_its_rule_R1870(corpus):
    assert len(corpus.invalid) >= len(RULES_CHECKED)
    for v in corpus.invalid:
        found = judge_trace_events(str(corpus.root / v.data["expect"]["invalid_trace"]), v.data["request"],
                                   v.data["expect"])
        assert v.data["expect"]["reason"] in found, (v.id, found[:3])
        assert v.data["expect"]["reason"].startswith(v.data["expect"]["rule"] + ": ")


def test_every_checked_rule_has_an_invalid_trace_R1870(features):
    assert set(RULES_CHECKED) <= _have(features, "invalid:")


def test_reference_traces_break_no_rule_R1863_R1864(corpus):
    """The validator accepts every reference trace of the corpus: each rule it checks is one the
    reference keeps (otherwise an exact trace would be refused once it differed in one byte)."""
    checked = 0
    refs = [(v.data["expect"]["trace"], v.data) for v in corpus.vectors if v.level == "run" and v.kind == "positive"]
    refs += [(v.data["expect"]["trace"], v.data) for v in corpus.invalid[:1]]
    for trace, data in refs:
        assert judge_trace_events(str(corpus.root / trace), data["request"], data["expect"]) == [], trace
        checked += 1
    assert checked >= 15


@pytest.mark.parametrize("name,rule", [("late-delivery", "R503"), ("run-config-drops-a-default-given", "R1205")])
def test_an_implementation_writing_an_invalid_trace_fails_R1863_R1868(corpus, tmp_path, name, rule, monkeypatch):
    """Through the harness: a late delivery fails; a run configuration that leaves out a default the request
    gave fails though the events are exact (R1205, R1868)."""
    root = tmp_path / "c"
    shutil.copytree(corpus.root, root)
    manifest = json.loads((root / "MANIFEST.json").read_text())
    vid, base = next((v.id, v.data) for v in corpus.invalid if v.id.endswith(name))
    # a one-vector corpus: the base scenario's run vector, whose reference is the invalid traces' base
    entry = {"id": "run/900-base", "file": "run/900-base.json", "level": "run", "kind": "positive"}
    body = {"format": VECTOR_FORMAT, "id": "run/900-base", "level": "run", "kind": "positive",
            "description": "the invalid traces' base run", "rules": [],
            "requires": [f"protocol:{base['request']['options']['protocol']}"],
            "request": base["request"], "files": [], "expect": {k: base["expect"][k] for k in
                                                               ("trace", "digest", "verdict", "makespan", "schedule",
                                                                "schedule_makespan")}}
    from ostlab.harness.vectors import dump_vector_json
    import hashlib

    raw = dump_vector_json(body)
    (root / "run" / "900-base.json").write_bytes(raw)
    entry["sha256"] = hashlib.sha256(raw).hexdigest()
    manifest["vectors"] = [entry]
    (root / "MANIFEST.json").write_text(json.dumps(manifest))
    monkeypatch.setenv("HOSTILE_TRACE", str(root / f"{vid}.mcap"))
    report = run_suite(HOSTILE + ["trace_from_file"], load_corpus(root), timeout=30)
    r = report.results[0]
    assert r.status == "fail" and f"{rule}: " in r.reason, r.reason
    assert "; sent run request 1: " in r.reason  # R1807, R1862


# -- R1869, R1873-R1876: what the corpus covers --------------------------------------------------------

def test_every_protocol_and_hcp_scheme_at_the_run_level_R1873(features):
    assert _have(features, "run:protocol:") == set(RUN_PROTOCOLS) == {"ccp", "ccp-batch", "ccp-coordinator", "hcp"}
    assert _have(features, "run:hcp-deadlock:") == set(PROTOCOL_OPTIONS["deadlock"][2])
    assert _have(features, "run:option:") == set(PROTOCOL_OPTIONS)  # every protocol option given somewhere
    assert {"finished", "deadlock", "did_not_terminate"} <= _have(features, "verdict:")


def test_agent_level_covers_every_protocol_the_player_plays_R1872_R1874(features):
    """The agent level's protocols are the reference player's (every protocol now, R1872): when the
    player learns another protocol, this test demands its vectors."""
    assert _have(features, "agent:protocol:") == set(AGENT_PROTOCOLS) == set(RUN_PROTOCOLS)
    assert _have(features, "agent:hcp-deadlock:") == set(PROTOCOL_OPTIONS["deadlock"][2])  # R1872


def test_hcp_agent_vectors_put_played_agents_in_every_role_R1856(features):
    """R1856: per deadlock scheme, the played agents request help, offer and are accepted; under
    priority one is outranked, under timeout one times out and backs off; under none one run
    deadlocks and one finishes. Computed from the reference runs (R1876)."""
    for scheme in PROTOCOL_OPTIONS["deadlock"][2]:
        assert {"requester", "offerer", "partner"} <= _have(features, f"agent:hcp-role:{scheme}:"), scheme
    assert {"outranked", "backoff", "dismissed"} <= _have(features, "agent:hcp-role:priority:")
    assert {"timed_out", "backoff", "dismissed"} <= _have(features, "agent:hcp-role:timeout:")
    assert {"finished", "deadlock"} <= _have(features, "agent:hcp-verdict:none:")
    assert "did_not_terminate" in _have(features, "agent:hcp-verdict:timeout:")  # the budget ends it (R1350)
    assert "metric:partner" in {f for v in features["agent:protocol:hcp"] for f in features
                                if v in features[f] and f.startswith("metric:")}
    assert {"agent:option:timeout", "agent:option:backoff"} <= features.keys()


def test_get_hcp_roles_counts_only_played_agents_R1856():
    """Negative control: the roles are the played agents', so the same events give none for an agent
    that neither requests, offers nor is accepted."""
    from ostlab.harness.coverage import get_hcp_roles

    ev = [("message_sent", 1, {"kind": "help", "from": 0, "to": [1, 2], "payload": {}}),
          ("message_sent", 2, {"kind": "offer", "from": 1, "to": [0], "payload": {}}),
          ("message_sent", 3, {"kind": "accept", "from": 0, "to": [1], "payload": {}}),
          ("fsa", 4, {"agent": 0, "module": "comm", "from": "REQUESTING", "event": "outranked", "to": "LISTENING"})]
    assert get_hcp_roles(ev, [0]) == {"requester", "outranked"}
    assert get_hcp_roles(ev, [1]) == {"offerer", "partner"}
    assert get_hcp_roles(ev, [2]) == set()


def test_scenario_space_is_covered_R1873_R1874(features):
    assert {"2x2", "3x2", "5x2", "explicit"} <= _have(features, "partition:")
    assert {"0", "1", "2"} <= _have(features, "sensor_range:")
    assert {"1", "2", "3"} <= _have(features, "latency:")
    assert len(_have(features, "base:")) >= 3


def test_behaviours_and_tie_breaks_that_decide_are_covered_R1876(features):
    assert "found:several-one-step" in features and "delivered:same-step-same-cell" in features
    assert {"selection", "opt", "assigned", "partner"} <= _have(features, "tie:")
    assert "metric:partner" in features  # Chebyshev and Manhattan rank some HCP offers differently
    # each decides at the run level too, not only in a schedule problem
    run_ids = {v for f in ("tie:selection", "tie:opt", "tie:assigned") for v in features[f] if v.startswith("run/")}
    assert run_ids
    assert {"hcp:outranked", "hcp:timed_out"} <= {f for f in features if f.startswith("hcp:")}
    assert {"verdict:finished", "verdict:deadlock"} <= features.keys()


def test_run_negatives_cover_twin_objects_and_every_code_R1875(features):
    assert "run-negative:same-attributes" in features
    assert {"bad_input", "unsupported"} <= _have(features, "run-negative:")


def test_features_are_computed_not_listed_R1876():
    """A vector's features come from its content: the same vector with another scenario has others."""
    corpus = load_corpus(get_default_corpus_dir())
    v = next(v for v in corpus.vectors if v.id.startswith("run/") and "5x2" in v.id)
    f = get_vector_features(v.data)
    assert {"partition:5x2", "latency:3", "agents:10"} <= f
    data = json.loads(json.dumps(v.data))
    data["request"]["scenario"]["latency"] = 1
    assert "latency:1" in get_vector_features(data) and "latency:3" not in get_vector_features(data)


def test_serve_offers_each_protocol_as_a_feature_R1869(corpus):
    init = Server().handle({"id": 0, "type": "init", "protocol": "ostlab-conform/2", "levels": ["run"]})
    needed = {f for v in corpus.vectors for f in v.requires}
    assert needed <= set(init["features"])
    assert {f"protocol:{p}" for p in RUN_PROTOCOLS} | {f"agent:{p}" for p in AGENT_PROTOCOLS} == set(init["features"])
    assert {"agent:ccp", "agent:ccp-coordinator", "agent:hcp"} <= set(init["features"])  # R1857


# -- R1860, R1871: corpus defects ---------------------------------------------------------------------

def test_negative_vectors_each_send_their_own_case_R1860(corpus):
    requests = [json.dumps(v.data["request"], sort_keys=True) for v in corpus.vectors if v.kind == "negative"]
    assert len(requests) == len(set(requests))
    missing = next(v for v in corpus.vectors if v.id == "negative/schedule-006-missing-field")
    problem = missing.data["request"]["problem"]
    assert isinstance(problem, dict) and "agents_needed" not in problem["objects"][0]
    with pytest.raises(InputError, match="agents_needed"):
        parse_problem(problem)


def test_expect_fields_are_documented_R1841_R1871(corpus):
    text = (Path(__file__).resolve().parent.parent / "spec" / "CONFORMANCE.md").read_text(encoding="utf-8")
    keys = set()
    for v in list(corpus.vectors) + list(corpus.invalid):
        keys |= set(v.data) | set(v.data.get("expect", {}))
    assert not sorted(k for k in keys if f"`{k}`" not in text)
    assert "`expect.reply`" in text


# -- R1847-R1849: boundary coverage -------------------------------------------------------------------

def test_every_boundary_is_reached_by_two_vectors_R1849(features):
    from ostlab.harness.boundaries import get_boundary_gaps, get_boundary_report

    report = get_boundary_report(features)
    assert len(report) >= 60
    assert get_boundary_gaps(report) == [], get_boundary_gaps(report)


def test_negative_control_dropping_a_vector_names_the_boundary_it_held_R1849(features):
    """Without run/settle-003 the rotation of the deadlock cycle has one vector left, and without one of the
    two ccp-batch vectors without objects the test names R1423's no-batch boundary."""
    from ostlab.harness.boundaries import get_boundary_gaps, get_boundary_report

    def without(*ids):
        return {f: v - set(ids) for f, v in features.items()}

    gaps = dict(get_boundary_gaps(get_boundary_report(without("run/settle-003-hcp-deadlock-cycle-rotated"))))
    assert gaps == {"R1335:cycle-needs-rotation": 1}
    gaps = dict(get_boundary_gaps(get_boundary_report(without("agent/boundary-002-ccp-batch-no-objects"))))
    assert gaps == {"R1423:no-batch-at-all": 1}


def test_boundaries_are_computed_from_the_vector_R1847(corpus):
    """A boundary follows from the vector's content and reference run: the same vector with latency 1 instead
    of 2 reaches latency-one instead of latency-above-one, and K = 1 reaches R1420's batch-size-one."""
    v = next(v for v in corpus.vectors if v.id == "run/boundary-009-ccp-batch-default-latency-2")
    have = {f[len("boundary:"):] for f in get_vector_features(v.data) if f.startswith("boundary:")}
    assert {"R503:latency-above-one", "R1420:default-size-latency-above-one"} <= have
    data = json.loads(json.dumps(v.data))
    data["request"]["scenario"]["latency"] = 1
    data["request"]["options"]["protocol_options"] = {"batch_size": 1}
    other = {f[len("boundary:"):] for f in get_vector_features(data) if f.startswith("boundary:")}
    assert {"R503:latency-one", "R1420:batch-size-one"} <= other and "R503:latency-above-one" not in other


def test_every_boundary_names_a_rule_of_the_spec_R1847():
    from ostlab.harness.boundaries import BOUNDARIES

    text = "".join((Path(__file__).resolve().parent.parent / "spec" / n).read_text(encoding="utf-8")
                   for n in ("SPEC.md", "TRACE.md", "CONFORMANCE.md"))
    assert len({b.id for b in BOUNDARIES}) == len(BOUNDARIES)
    assert all(f"**{b.rule}**" in text for b in BOUNDARIES), [b.rule for b in BOUNDARIES if f"**{b.rule}**" not in text]


def test_vectors_coverage_prints_the_report_and_exits_on_gaps_R1848():
    from click.testing import CliRunner

    from ostlab.cli import cli

    ok = CliRunner().invoke(cli, ["vectors", "coverage", "--json"], prog_name="ostlab")
    doc = json.loads(ok.stdout)
    assert ok.exit_code == 0 and doc["gaps"] == [] and doc["minimum"] == 2
    assert doc["boundaries"]["R1421:batch-of-exactly-k"]["rule"] == "R1421"
    strict = CliRunner().invoke(cli, ["vectors", "coverage", "--min", "50"], prog_name="ostlab")
    assert strict.exit_code == 1 and "<- below the minimum" in strict.stdout
    assert strict.stdout.strip().splitlines()[-1].startswith(f"{len(doc['boundaries'])} boundaries of ")
