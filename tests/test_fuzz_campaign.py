"""``ostlab campaign fuzz`` (issue 8): counts inputs by outcome and catches a parser that crashes."""

from __future__ import annotations

import json

import numpy as np

from ostlab import fuzzing


def test_fuzz_campaign_counts_and_loses_nothing(cli):
    r = cli("campaign", "fuzz", "--inputs", "200", "--seed", "3", "--json", "--only", "mutation")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)["mutation"]
    assert report["inputs"] == 200 and report["lost"] == []
    total = sum(sum(c.values()) for c in report["by_kind"].values())
    assert total == 200
    assert all(c["rejected"] > 0 for c in report["by_kind"].values())  # the mutations do break inputs


def test_fuzz_campaign_is_deterministic():
    a = fuzzing.run_fuzz_campaign(60, 9)
    b = fuzzing.run_fuzz_campaign(60, 9)
    assert a == b


def test_fuzz_campaign_negative_control_a_crashing_parser_is_lost(monkeypatch):
    def broken(data, source=None):
        raise TypeError("parser bug")

    monkeypatch.setattr(fuzzing, "parse_problem", broken)
    report = fuzzing.run_fuzz_campaign(100, 1)
    assert report["by_kind"]["problem"]["lost"] > 0
    assert all(item["error"].startswith("TypeError") for item in report["lost"])


def test_mutations_change_documents():
    rng = np.random.Generator(np.random.PCG64(0))
    doc = {"a": [1, 2], "b": {"c": 3}}
    assert any(fuzzing.mutate_document(doc, rng) != doc for _ in range(10))
    assert any(fuzzing.mutate_bytes(b"abcdef" * 10, rng) != b"abcdef" * 10 for _ in range(10))
