"""The readings SPEC_VERSION 2.0.0 settled, each against the vector that fails the other reading
(CONFORMANCE.md R1888-R1889; issue 23 item 2).

Each test plants the other reading in the reference, records the vector's run with it and judges that
trace as the run level judges an implementation's (R1864): the vector fails it, naming where.  Where
no fault-free run can tell two readings apart, a differential test shows it on random scenarios, with
a negative control (a planted change the same test does see).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus
from ostlab.harness.run_level import judge_run_trace, write_reference_trace
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area


@pytest.fixture(scope="module")
def corpus():
    return load_corpus(get_default_corpus_dir())


def _vector(corpus, vid: str) -> dict:
    return next(v.data for v in corpus.vectors if v.id == vid)


def _judge_other_reading(corpus, tmp_path, vid: str) -> tuple[str, str]:
    """Record vector ``vid``'s run with the reference as it stands (patched by the caller) and judge it."""
    data = _vector(corpus, vid)
    path = str(tmp_path / "t.mcap")
    write_reference_trace(data["request"]["scenario"], data["request"]["options"], path)
    return judge_run_trace(path, data, corpus.root)


def test_settled_vectors_pass_unpatched_R1888(corpus, tmp_path):
    """Negative control for every test below: the unpatched reference is exact on each settled vector."""
    ids = [v.id for v in corpus.vectors if v.id.startswith("run/settle-")]
    assert len(ids) >= 2
    for vid in ids:
        assert _judge_other_reading(corpus, tmp_path, vid) == ("pass", "exact"), vid


def test_R903_the_coordinator_budget_is_ccps_formula_R1888(corpus, tmp_path, monkeypatch):
    """R903: ccp-coordinator's budget is R902's bound as written (M x latency), not with its 2M x latency
    coordination (R1412): the other reading fails run/004 at the summary's budget."""
    from ostlab.refimpl.ccp_variants import CoordinatorLogic
    from ostlab.spec.termination import compute_ccp_bound

    def budget(self):
        s = self.engine.scenario
        return 2 * (compute_ccp_bound(s) + len(s.objects) * s.latency) + 64
    monkeypatch.setattr(CoordinatorLogic, "compute_budget", budget, raising=False)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/004-ccp-coordinator")
    assert status == "fail" and "channel summary: budget: expected " in reason, reason


def test_R1335_the_cycle_is_the_depth_first_searchs_R1888(corpus, tmp_path, monkeypatch):
    """R1335: successors in ascending order of the smallest agent of their group; the other reading
    (successors by id: the two smallest requesters) fails run/settle-001 at the detail's cycle."""
    import networkx as nx

    from ostlab.refimpl import hcp
    from ostlab.spec.hcp import compute_deadlock_cycle

    def by_id(graph):
        ordered = nx.DiGraph()
        ordered.add_nodes_from(sorted(graph.nodes))
        ordered.add_edges_from(sorted(graph.edges))
        return compute_deadlock_cycle(ordered)
    monkeypatch.setattr(hcp, "compute_deadlock_cycle", by_id)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/settle-001-hcp-deadlock-cycle")
    assert status == "fail" and "channel summary: detail.cycle[1]: expected 3, got 2" in reason, reason


def test_R1335_the_cycle_is_rotated_to_its_smallest_agent_R1888(corpus, tmp_path, monkeypatch):
    """R1335: the search from 2 closes [4, 3]; reporting it as found, unrotated, fails run/settle-003."""
    import networkx as nx

    from ostlab.refimpl import hcp

    def unrotated(graph):
        for start in sorted(graph.nodes):
            try:
                return [u for u, _ in nx.find_cycle(graph, source=start)]
            except nx.NetworkXNoCycle:
                continue
        return None
    monkeypatch.setattr(hcp, "compute_deadlock_cycle", unrotated)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/settle-003-hcp-deadlock-cycle-rotated")
    assert status == "fail" and "channel summary: detail.cycle[0]: expected 3, got 4" in reason, reason


def _release_names_current_attempt(monkeypatch):
    """The other reading of R1323: a release answering an older attempt's offer names the open attempt
    (and its recipient takes it as the answer to its offer, dropping a held request of that attempt)."""
    from ostlab.refimpl import hcp

    send = Engine.send

    def answer(self, a, kind):
        m = a.mem
        return bool(m["answers"]) and m["answers"][0][1] == kind
    monkeypatch.setattr(hcp.HCPLogic, "_answer", answer)

    def patched(self, sender, kind, payload, recipients=None):
        r = sender.mem.get("request") if isinstance(self.logic, hcp.HCPLogic) else None
        if kind == "release" and r is not None:
            payload = dict(payload, attempt=r["attempt"])
        return send(self, sender, kind, payload, recipients)
    monkeypatch.setattr(Engine, "send", patched)


def test_R1323_a_release_names_its_offers_attempt_R1888(corpus, tmp_path, monkeypatch):
    """R1323: a release answers an offer with the offer's own attempt; naming the requester's open attempt
    instead fails run/settle-002 at the first such release's payload."""
    _release_names_current_attempt(monkeypatch)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/settle-002-hcp-release-older-attempt")
    assert status == "fail" and "step 16, channel message_sent, agent 1: payload.attempt: expected 0, got 1" \
        in reason, reason


def test_R1205_options_keep_a_default_given_R1888(corpus, tmp_path, monkeypatch):
    """R1205: options.options is what the request gave, a default included; leaving the default out fails
    run/007 (which gives deadlock priority) though every event is exact."""
    from ostlab import recording

    build = recording.build_run_config

    def dropped(request):
        config = build(request)
        given = {k: v for k, v in config["options"]["options"].items() if (k, v) != ("deadlock", "priority")}
        return dict(config, options=dict(config["options"], options=given))
    monkeypatch.setattr(recording, "build_run_config", dropped)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/007-hcp-deadlock-priority")
    assert status == "fail" and reason.startswith("the events are the reference's; R1205: run_config options.options "
                                                  "is {}, the request gave {\"deadlock\": \"priority\"}"), reason


def test_R1105_selections_in_arrival_order_fail_R1864(corpus, tmp_path, monkeypatch):
    """R1105 (issue 23's mutant): a decision's selections listed own first, then as delivered, break no
    check of R1863, yet fail run/001 at the first decision of an agent other than 0."""
    from ostlab.refimpl import ccp

    emit = Engine.emit

    def arrival(self, topic, record):
        if topic == "decision" and isinstance(self.logic, ccp.CCPLogic):
            own = [s for s in record["selections"] if s[0] == record["agent"]]
            record = dict(record, selections=own + [s for s in record["selections"] if s[0] != record["agent"]])
        return emit(self, topic, record)
    monkeypatch.setattr(Engine, "emit", arrival)
    status, reason = _judge_other_reading(corpus, tmp_path, "run/001-two-agents")
    assert status == "fail" and "channel decision, agent 1: selections[0][0]: expected 0, got 1" in reason, reason
    assert "it breaks no rule the run level checks on its own (R1863)" in reason


# -- readings no fault-free run tells apart (R1889) ---------------------------------------------------

def _streams(protocol: str, extra: tuple, cases) -> list[list]:
    out = []
    for kw in cases:
        sink = ListSink()
        run_scenario(generate_scenario(**kw), RunOptions(protocol=protocol, extra=extra), sink)
        out.append(sink.events)
    return out


VARIANT_CASES = [dict(agents=n, objects=m, seed=seed, nmax=2, area=Area(8, 6), latency=lat)
                 for n, m, seed, lat in [(1, 0, 0, 2), (1, 3, 1, 1), (2, 3, 2, 2), (3, 5, 3, 1), (3, 6, 4, 3),
                                         (4, 5, 5, 2)]]


@pytest.mark.parametrize("protocol,extra", [("ccp-batch", (("batch_size", 2),)), ("ccp-batch", ()),
                                            ("ccp-coordinator", ())])
def test_R905_variant_activity_beyond_ccps_decides_no_fault_free_run_R1889(monkeypatch, protocol, extra):
    """R905: ccp-batch's LISTENING clauses (and ccp-coordinator's CCP clauses) decide nothing without
    faults: every sweep ends by T_max, whose search_done is in flight until S, when coordination goes on;
    so the stream is the same with CCP's clauses alone.  Negative control: without SWEEPING counted as
    active the same runs end early (deadlock)."""
    from ostlab.refimpl import ccp, ccp_variants

    reference = _streams(protocol, extra, VARIANT_CASES)
    monkeypatch.setattr(ccp_variants.BatchLogic, "is_active", ccp.CCPLogic.is_active)
    assert _streams(protocol, extra, VARIANT_CASES) == reference

    def lazy(self, a):
        return a.modules["motion"] != "SWEEPING" and ccp.CCPLogic.is_active(self, a)
    monkeypatch.setattr(ccp.CCPLogic, "is_active", lazy)
    monkeypatch.setattr(ccp_variants.BatchLogic, "is_active", lazy)
    assert _streams(protocol, extra, VARIANT_CASES) != reference


HCP_CASES = [dict(agents=n, objects=m, seed=seed, nmax=3, area=Area(10, 8), latency=lat)
             for n, m, seed, lat in [(3, 6, 20, 2), (3, 5, 8, 1), (4, 6, 13, 1), (4, 8, 34, 2), (3, 5, 13, 1)]]


def test_R1313_a_release_drops_a_held_request_when_processed_or_filed_alike_R1889(monkeypatch):
    """R1313: a release answering the agent's offer drops the held request when ``drop_request`` processes
    it; dropping it when the release is filed gives the same runs (the agent is OFFERING, its motion PAUSED,
    and the comm row processes the release in the step it arrives).  Negative control: R1323's other
    reading (a release naming the open attempt), planted the same way, changes a run."""
    from ostlab.refimpl import hcp

    extra = (("backoff", 1), ("deadlock", "timeout"), ("timeout", 8))
    reference = _streams("hcp", extra, HCP_CASES) + _streams("hcp", (), HCP_CASES)
    file_message = hcp.HCPLogic.file_message

    def at_filing(self, a, msg):
        file_message(self, a, msg)
        held = a.mem["held"]
        if msg.kind == "release" and held.get(msg.sender, (None, None))[1] == msg.payload["attempt"]:
            del held[msg.sender]
    monkeypatch.setattr(hcp.HCPLogic, "file_message", at_filing)
    assert _streams("hcp", extra, HCP_CASES) + _streams("hcp", (), HCP_CASES) == reference
    monkeypatch.setattr(hcp.HCPLogic, "file_message", file_message)
    _release_names_current_attempt(monkeypatch)
    assert _streams("hcp", extra, HCP_CASES) + _streams("hcp", (), HCP_CASES) != reference


def test_settled_table_names_existing_vectors_R1888():
    """R1888's table in CONFORMANCE.md names only vectors the corpus has, and every settled vector."""
    import re

    text = (Path(__file__).resolve().parent.parent / "spec" / "CONFORMANCE.md").read_text(encoding="utf-8")
    table = text.split("<!-- table: settled -->", 1)[1].split("\n\n", 1)[0]
    named = set(re.findall(r"`((?:run|agent|invalid)/[a-z0-9-]+)`", table))
    manifest = json.loads((get_default_corpus_dir() / "MANIFEST.json").read_text())
    ids = {e["id"] for e in manifest["vectors"] + manifest.get("invalid", [])}
    assert named and named <= ids, sorted(named - ids)
    assert {i for i in ids if "/settle-" in i} <= named


def test_a_played_requester_releasing_with_its_open_attempt_fails_R1858(corpus):
    """R1858 (SPEC.md R1323) at the agent level: ostlab's player passes agent/settle-001 exactly; the same
    player naming its open attempt in every release fails it where it releases the older attempt's offers."""
    import sys
    from dataclasses import replace

    from ostlab.harness import run_suite

    here = Path(__file__).resolve().parent
    one = replace(corpus, vectors=tuple(v for v in corpus.vectors if v.id == "agent/settle-001-hcp-release-older-attempt"),
                  unlisted=())
    good = run_suite([sys.executable, "-m", "ostlab", "serve"], one, timeout=30).results[0]
    assert (good.status, good.reason) == ("pass", "exact")
    bad = run_suite([sys.executable, str(here / "impls" / "wrong.py"), "hcp_release_current_attempt"], one,
                    timeout=30).results[0]
    assert bad.status == "fail" and "step 16, agent 1: row REQUESTING --window_closed--> REQUESTING sends" in bad.reason
    assert '["release",[0],{"attempt":1}]' in bad.reason, bad.reason


def test_hcp_rules_are_read_from_the_names_table_not_from_python_R1888():
    """R1888 (chapter 13, R1857): the documents send an implementer to R1352's names table for HCP's
    decision rules, never to the functions of spec/hcp.py (the table was enough: js-coordination was
    written from it and passes every HCP vector exactly)."""
    root = Path(__file__).resolve().parent.parent / "spec"
    text = "".join((root / n).read_text(encoding="utf-8") for n in ("SPEC.md", "CONFORMANCE.md", "TRACE.md"))
    assert "the functions of `spec/hcp.py`" not in text and "decision functions of\n`spec/hcp.py`" not in text
    r1857 = text.split("**R1857**", 1)[1].split("\n\n", 1)[0]
    assert "R1352's\nnames table" in r1857 or "R1352's names table" in r1857
