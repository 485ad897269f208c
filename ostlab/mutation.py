"""The mutation score of the conformance corpus (CONFORMANCE.md R1890-R1894).

A mutants file (``examples/js-coordination/mutants.json``) lists semantic bugs of an independent
implementation, each planted by the environment variable ``OSTLAB_MUTANT=<id>`` at one place of
its source.  A mutant is *killed* when the conformance suite, run on the vectors of the mutant's
levels and protocols, does not pass (R1891).  Since a positive run or agent vector passes only when
its events are exact (CONFORMANCE.md R1864), a mutant whose event stream differs from the one the
documents determine on some vector is killed; *detected* is the same as killed and stays in the
reports for their shape.  The score is killed / (total - equivalent).
"""

from __future__ import annotations

import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from .paths import get_examples_dir
from .spec.errors import InputError
from .spec.reading import load_json_file

__all__ = ["JS_DIR", "MUTANTS_FILE", "Mutant", "MutantResult", "load_mutants", "select_vectors",
           "run_mutant", "run_mutants", "compute_score", "js_command", "js_unavailable"]

#: The independent JavaScript implementation and its mutants (R1890), with the example files (SPEC.md R2252).
JS_DIR = (get_examples_dir() or Path(__file__).resolve().parent.parent / "examples") / "js-coordination"
MUTANTS_FILE = JS_DIR / "mutants.json"
MUTANTS_FORMAT = "ostlab-mutants/1"
LEVELS = ("schedule", "run", "agent")


@dataclass(frozen=True)
class Mutant:
    """R1890: one planted bug: its id, what it breaks, which vectors can observe it."""

    id: str
    category: str
    rule: str
    description: str
    levels: tuple[str, ...]
    protocols: tuple[str, ...]
    equivalent: str | None  # R1892: the argument that no run can tell it apart, or None


@dataclass(frozen=True)
class MutantResult:
    """R1891: whether the suite failed the mutant, and the first failing vector's reason."""

    id: str
    killed: bool
    detected: bool
    vectors: int
    failed: int
    first_failure: str | None

    def to_json(self) -> dict:
        return {"id": self.id, "killed": self.killed, "detected": self.detected, "vectors": self.vectors, "failed": self.failed,
                "first_failure": self.first_failure}


def load_mutants(path: Path = MUTANTS_FILE) -> list[Mutant]:
    """R1890: read a mutants file; a malformed one is bad input naming the field."""
    src = str(path)
    doc = load_json_file(path, source=src, what="a mutants file")  # R020, R027
    if not isinstance(doc, dict) or doc.get("format") != MUTANTS_FORMAT:
        raise InputError(f"format: must be {MUTANTS_FORMAT!r}", source=src)
    out: list[Mutant] = []
    seen: set[str] = set()
    for k, m in enumerate(doc.get("mutants", [])):
        where = f"mutants[{k}]"
        keys = {"id", "category", "rule", "description", "levels", "protocols", "equivalent"}
        if not isinstance(m, dict) or set(m) != keys:
            raise InputError(f"{where}: must have exactly the fields {sorted(keys)}", source=src)
        if m["id"] in seen:
            raise InputError(f"{where}.id: {m['id']!r} repeats", source=src)
        seen.add(m["id"])
        if not m["levels"] or any(lv not in LEVELS for lv in m["levels"]):
            raise InputError(f"{where}.levels: must be a non-empty subset of {list(LEVELS)}", source=src)
        out.append(Mutant(m["id"], m["category"], m["rule"], m["description"], tuple(m["levels"]),
                          tuple(m["protocols"]), m["equivalent"]))
    return out


def select_vectors(corpus, levels, protocols):
    """R1891: the vectors that can observe a mutant: of its levels, needing none but its protocols."""
    wanted = {f"protocol:{p}" for p in protocols}

    def fits(v) -> bool:
        needs = {r for r in v.requires if r.startswith("protocol:")}
        return v.level in levels and (not needs or bool(needs & wanted))

    return replace(corpus, vectors=tuple(v for v in corpus.vectors if fits(v)), unlisted=())


def js_unavailable() -> str | None:
    """Why the JavaScript implementation cannot run here (no node, packages not installed), or None."""
    if shutil.which("node") is None:
        return "node is not installed"
    if not (JS_DIR / "node_modules" / "@mcap" / "core").is_dir():
        return f"its npm packages are not installed (run `npm ci` in {JS_DIR})"
    return None


def js_command(mutant_id: str | None = None) -> list[str]:
    """The command line of the JavaScript implementation, with one mutant planted (R1890)."""
    argv = [shutil.which("node") or "node", str(JS_DIR / "ostlab-coord.js")]
    if mutant_id is not None:
        argv = [shutil.which("env") or "/usr/bin/env", f"OSTLAB_MUTANT={mutant_id}", *argv]
    return argv


_CORPUS = None


def _corpus(vectors_dir: str | None):
    global _CORPUS
    if _CORPUS is None or _CORPUS[0] != vectors_dir:
        from .harness import get_default_corpus_dir, load_corpus
        _CORPUS = (vectors_dir, load_corpus(Path(vectors_dir) if vectors_dir else get_default_corpus_dir()))
    return _CORPUS[1]


def run_mutant(mutant: Mutant, vectors_dir: str | None = None, timeout: float = 10.0) -> MutantResult:
    """R1891: run the suite on the mutant's vectors; killed when the suite does not pass.

    The suite stops at the first vector that fails (it decides the mutant), so a mutant costs one
    vector when an early one sees it.
    """
    from .harness.runner import LEVELS as ORDER, Session, _run_one
    corpus = select_vectors(_corpus(vectors_dir), mutant.levels, mutant.protocols)
    session = Session(js_command(mutant.id), timeout, os.getcwd(), corpus.root)
    results = []
    stopped = None
    try:
        for vector in sorted(corpus.vectors, key=lambda v: ORDER.index(v.level)):
            r = _run_one(session, vector)
            results.append(r)
            if r.status not in ("pass", "skip"):
                stopped = ("fail", r)
                break
    finally:
        session.close()
    killed = (stopped is not None and stopped[0] == "fail") or bool(session.problems)
    detected = killed or stopped is not None
    first = (f"{stopped[1].id}: {stopped[1].reason}" if stopped is not None
             else (session.problems[0] if session.problems else None))
    return MutantResult(mutant.id, killed, detected, len(results), sum(r.status == "fail" for r in results), first)


def _run_one(args) -> MutantResult:
    mutant, vectors_dir, timeout = args
    return run_mutant(mutant, vectors_dir, timeout)


def run_mutants(mutants: list[Mutant], *, jobs: int = 2, vectors_dir: str | None = None, timeout: float = 10.0,
                progress=None) -> list[MutantResult]:
    """R1891: every mutant against the corpus, ``jobs`` suites at a time; results in mutants' order."""
    args = [(m, vectors_dir, timeout) for m in mutants]
    if jobs <= 1:
        results = []
        for a in args:
            results.append(_run_one(a))
            if progress:
                progress(results[-1])
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        results = []
        for r in pool.map(_run_one, args):
            results.append(r)
            if progress:
                progress(r)
        return results


def compute_score(mutants: list[Mutant], results: list[MutantResult]) -> dict:
    """R1891, R1893: killed / (total - equivalent), overall and per level and per protocol."""
    by_id = {r.id: r for r in results}

    def tally(selected: list[Mutant]) -> dict:
        live = [m for m in selected if m.equivalent is None]
        killed = sum(by_id[m.id].killed for m in live)
        detected = sum(by_id[m.id].detected for m in live)
        return {"mutants": len(selected), "equivalent": len(selected) - len(live), "killed": killed,
                "detected": detected, "survived": [m.id for m in live if not by_id[m.id].killed],
                "undetected": [m.id for m in live if not by_id[m.id].detected],
                "score": killed / len(live) if live else None,
                "detection_score": detected / len(live) if live else None}

    out = {"all": tally(mutants), "levels": {}, "protocols": {}}
    for lv in LEVELS:
        out["levels"][lv] = tally([m for m in mutants if lv in m.levels])
    for p in sorted({p for m in mutants for p in m.protocols}):
        out["protocols"][p] = tally([m for m in mutants if p in m.protocols])
    return out
