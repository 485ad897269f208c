"""A second implementation in another language passes every level (CONFORMANCE.md R1811, R1813, R1820, R1831)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.mutation import js_command, js_unavailable

WHY = js_unavailable()


@pytest.mark.skipif(WHY is not None, reason=f"the JavaScript implementation cannot run: {WHY}")
def test_javascript_implementation_passes_every_level_R1811_R1813_R1820_R1831():
    corpus = load_corpus(get_default_corpus_dir())
    report = run_suite(js_command(), corpus, timeout=30)
    by_status: dict[str, list] = {}
    for r in report.results:
        by_status.setdefault(r.status, []).append(r)
    assert report.implementation == {"name": "js-coordination", "version": "2.0.0"}
    assert not by_status.get("fail"), [(r.id, r.reason) for r in by_status.get("fail", [])]
    assert {r.level for r in by_status["pass"]} == {"schedule", "run", "agent"}
    # Skips only for protocols it does not announce (R1804), never for a level.
    assert all("does not support level" not in r.reason for r in by_status.get("skip", []))
    assert len(report.results) == len(corpus.vectors)
    assert report.ok


@pytest.mark.skipif(WHY is not None, reason=f"the JavaScript implementation cannot run: {WHY}")
def test_javascript_implementation_plays_every_protocol_and_hcp_scheme_at_the_agent_level_R1828_R1855_R1894():
    """R1894: js-coordination announces agent:P for every protocol, so every agent vector of every
    protocol and HCP deadlock scheme is run and passes exactly (the digest of R1881), none skipped."""
    corpus = load_corpus(get_default_corpus_dir())
    agent = [v for v in corpus.vectors if v.level == "agent" and v.kind == "positive"]
    report = run_suite(js_command(), replace(corpus, vectors=tuple(agent), unlisted=()), timeout=30)
    assert [r.status for r in report.results] == ["pass"] * len(agent), [(r.id, r.reason) for r in report.results]
    assert all(r.reason == "exact" for r in report.results)
    played = {(v.data["protocol"], (v.data.get("protocol_options") or {}).get("deadlock", "priority")
               if v.data["protocol"] == "hcp" else None) for v in agent}
    assert {p for p, _ in played} == {"ccp", "ccp-coordinator", "ccp-batch", "hcp"}
    assert {d for p, d in played if p == "hcp"} == {"none", "priority", "timeout"}
