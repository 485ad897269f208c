"""A second implementation in another language passes every level and protocol (CONFORMANCE.md R1811, R1813,
R1820, R1828, R1831, R1894)."""

from __future__ import annotations

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.mutation import js_command, js_unavailable

WHY = js_unavailable()


@pytest.mark.skipif(WHY is not None, reason=f"the JavaScript implementation cannot run: {WHY}")
def test_javascript_implementation_passes_every_level_and_protocol_R1811_R1813_R1820_R1828_R1855_R1894():
    corpus = load_corpus(get_default_corpus_dir())
    report = run_suite(js_command(), corpus, timeout=30)
    by_status: dict[str, list] = {}
    for r in report.results:
        by_status.setdefault(r.status, []).append(r)
    assert report.implementation == {"name": "js-coordination", "version": "2.0.0", "spec_version": "2.0.0"}  # R2409
    assert not by_status.get("fail"), [(r.id, r.reason) for r in by_status.get("fail", [])]
    assert {r.level for r in by_status["pass"]} == {"schedule", "run", "agent"}
    # Skips only for protocols it does not announce (R1804), never for a level.
    assert all("does not support level" not in r.reason for r in by_status.get("skip", []))
    assert len(report.results) == len(corpus.vectors)
    assert report.ok
    # R1864: a positive vector passes only exact, at every level that judges events.
    assert all(r.reason == "exact" for r in report.results if r.status == "pass" and r.kind == "positive"
               and r.level in ("run", "agent"))
    # R1828, R1855, R1894: it announces agent:P for every protocol, so every agent vector of every
    # protocol and HCP deadlock scheme runs and passes exactly (R1881's digest), none skipped.
    agent = {v.id: v for v in corpus.vectors if v.level == "agent" and v.kind == "positive"}
    assert all(r.status == "pass" and r.reason == "exact" for r in report.results if r.id in agent)
    played = {(v.data["protocol"], (v.data.get("protocol_options") or {}).get("deadlock", "priority")
               if v.data["protocol"] == "hcp" else None) for v in agent.values()}
    assert {p for p, _ in played} == {"ccp", "ccp-coordinator", "ccp-batch", "hcp"}
    assert {d for p, d in played if p == "hcp"} == {"none", "priority", "timeout"}

