"""The corpus against the JavaScript implementation's mutants (CONFORMANCE.md R1890-R1894).

Skipped, with the reason, where node or the example's npm packages (``npm ci`` in
``examples/js-coordination``, done by ``.ci/run``) are absent.
"""

from __future__ import annotations

import json
import re

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.mutation import (
    JS_DIR,
    MUTANTS_FILE,
    Mutant,
    compute_score,
    js_command,
    js_unavailable,
    load_mutants,
    run_mutant,
    run_mutants,
    select_vectors,
)
from ostlab.spec.errors import InputError

WHY = js_unavailable()
needs_js = pytest.mark.skipif(WHY is not None, reason=f"the JavaScript implementation cannot run: {WHY}")

#: The categories of bugs the corpus must be tested against (issue 13 item 5; R1897), as in mutants.json.
CATEGORIES = {"tie-breaks", "thresholds", "costs", "metric", "moves", "sweep and partition", "sensing", "latency",
              "delivery order", "settle", "lift counts", "task order", "event order", "keyframes",
              "summary fields", "input validation", "HCP requests", "HCP offers", "HCP deadlock schemes",
              # R1897: the classes of SPEC_VERSION 2.0.0 (issue 23)
              "exactness", "settled readings", "boundaries", "zero and one"}
PROTOCOLS = {"ccp", "ccp-coordinator", "ccp-batch", "hcp"}

#: Open corpus holes (posted on the board for `corpus`): mutants no vector detects yet, each with
#: the vector that would.  The test below requires each to be *still* undetected, so that a vector
#: which closes a hole forces its entry out of this list (the list only shrinks).
CORPUS_HOLES = {
}

#: Validator holes: mutants whose runs differ from the reference (detected) but that the run or agent
#: level still judges `valid` (R1815, R1881), so the suite passes; each with the check that would fail
#: them.  Ratcheted like CORPUS_HOLES: each must still be detected and not killed.
VALIDATOR_HOLES = {
}


def _sources() -> str:
    return "".join(p.read_text(encoding="utf-8") for p in [JS_DIR / "ostlab-coord.js", *sorted((JS_DIR / "lib").glob("*.js"))])


def test_mutants_file_is_well_formed_and_each_mutant_has_one_switch_R1890():
    mutants = load_mutants()
    assert len(mutants) >= 40
    used = re.findall(r"mutant\('([a-z0-9-]+)'\)", _sources())
    ids = [m.id for m in mutants]
    assert sorted(used) == sorted(ids), "every mutant is asked for at exactly one place of the source"
    assert CATEGORIES <= {m.category for m in mutants}
    assert {lv for m in mutants for lv in m.levels} == {"schedule", "run", "agent"}
    assert {p for m in mutants for p in m.protocols} == PROTOCOLS
    assert set(CORPUS_HOLES) | set(VALIDATOR_HOLES) <= set(ids)


def test_mutants_file_rejects_malformed_input_R1890(tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text(json.dumps({"format": "ostlab-mutants/1", "mutants": [{"id": "x"}]}))
    with pytest.raises(InputError, match=r"mutants\[0\]"):
        load_mutants(bad)
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="format"):
        load_mutants(bad)


def test_vectors_are_selected_by_level_and_protocol_R1891():
    corpus = load_corpus(get_default_corpus_dir())
    sel = select_vectors(corpus, ("run",), ("ccp",))
    assert sel.vectors and all(v.level == "run" for v in sel.vectors)
    assert not select_vectors(corpus, ("run",), ("no-such-protocol",)).vectors or all(
        not [r for r in v.requires if r.startswith("protocol:")]
        for v in select_vectors(corpus, ("run",), ("no-such-protocol",)).vectors)


@needs_js
def test_unmutated_implementation_passes_every_level_R1894():
    report = run_suite(js_command(), load_corpus(get_default_corpus_dir()), timeout=30)
    fails = [(r.id, r.reason) for r in report.results if r.status not in ("pass", "skip")]
    assert not fails and report.ok
    assert {r.level for r in report.results if r.status == "pass"} == {"schedule", "run", "agent"}
    # Every CCP run vector is matched exactly (the digest of R1814), not only judged valid.
    assert all(r.reason == "exact" for r in report.results if r.level == "run" and r.kind == "positive"
               and r.status == "pass")


@needs_js
def test_negative_control_a_mutant_that_plants_nothing_survives_R1891():
    """The runner can report a survivor: an id no source asks for leaves the implementation correct."""
    ghost = Mutant("not-a-mutant", "costs", "R705", "plants nothing", ("schedule", "run"), ("ccp",), None)
    result = run_mutant(ghost)
    assert not result.killed and not result.detected and result.vectors > 0


@needs_js
def test_corpus_detects_every_mutant_that_is_not_equivalent_R1891_R1892():
    mutants = load_mutants()
    results = {r.id: r for r in run_mutants(mutants, jobs=2)}
    # R1892: an equivalent mutant's argument says no run can tell it apart; so no vector may.
    for m in mutants:
        if m.equivalent is not None:
            assert not results[m.id].detected, f"{m.id} argued equivalent but {results[m.id].first_failure}"
    open_holes = set(CORPUS_HOLES) | set(VALIDATOR_HOLES)
    missed = [m.id for m in mutants if m.equivalent is None and not results[m.id].killed and m.id not in open_holes]
    assert not missed, f"mutants the corpus does not kill: {[(i, results[i].first_failure) for i in missed]}"
    closed = [i for i in CORPUS_HOLES if results[i].detected] + [i for i in VALIDATOR_HOLES if results[i].killed]
    assert not closed, f"holes now closed, remove them from CORPUS_HOLES / VALIDATOR_HOLES: {closed}"
    assert all(results[i].detected for i in VALIDATOR_HOLES)
    score = compute_score(mutants, list(results.values()))
    live = score["all"]["mutants"] - score["all"]["equivalent"]
    assert score["all"]["killed"] == live - len(open_holes)
    assert score["all"]["detected"] == live - len(CORPUS_HOLES)


def test_score_counts_per_level_and_protocol_R1893():
    from ostlab.mutation import MutantResult
    ms = [Mutant("a", "costs", "R705", "", ("schedule",), ("ccp",), None),
          Mutant("b", "costs", "R705", "", ("schedule", "run"), ("ccp",), None),
          Mutant("c", "costs", "R705", "", ("run",), ("ccp",), "argued")]
    rs = [MutantResult("a", True, True, 1, 1, "x"), MutantResult("b", False, True, 1, 0, None),
          MutantResult("c", False, False, 1, 0, None)]
    s = compute_score(ms, rs)
    assert s["all"] == {"mutants": 3, "equivalent": 1, "killed": 1, "detected": 2, "survived": ["b"],
                        "undetected": [], "score": 0.5, "detection_score": 1.0}
    assert s["levels"]["run"]["mutants"] == 2 and s["levels"]["run"]["score"] == 0.0
    assert s["protocols"]["ccp"]["killed"] == 1
    assert MUTANTS_FILE.is_file()
