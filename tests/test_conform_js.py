"""A second implementation in another language passes the schedule level (CONFORMANCE.md R1811, R1831)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite

ROOT = Path(__file__).resolve().parent.parent
NODE = shutil.which("node")
JS = ROOT / "examples" / "js-coordination" / "ostlab-coord.js"


@pytest.mark.skipif(NODE is None, reason="node is not installed; the JavaScript implementation cannot run")
def test_javascript_implementation_passes_the_schedule_level_and_skips_the_rest_R1811_R1831():
    report = run_suite([NODE, str(JS)], load_corpus(get_default_corpus_dir()), timeout=30)
    by_status = {}
    for r in report.results:
        by_status.setdefault(r.status, []).append(r)
    assert report.implementation == {"name": "js-coordination", "version": "1.0.0"}
    assert not by_status.get("fail"), [(r.id, r.reason) for r in by_status.get("fail", [])]
    assert {r.level for r in by_status["pass"]} == {"schedule"}
    assert len(by_status["pass"]) == sum(1 for v in load_corpus(get_default_corpus_dir()).vectors
                                         if v.level == "schedule")
    assert all(r.level != "schedule" and "does not support level" in r.reason for r in by_status["skip"])
    assert report.ok
