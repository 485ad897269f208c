"""The versioned vector corpus (spec/CONFORMANCE.md R1840-R1849): building it and loading it.

``build_corpus()`` returns every file of the corpus as bytes, so the same call writes the corpus
(``ostlab vectors build``) and checks that the committed one is up to date (a test).

>>> files = build_corpus(levels=("schedule",))
>>> sorted(files)[0], json.loads(files["MANIFEST.json"])["format"]
('MANIFEST.json', 'ostlab-vectors/2')
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..spec import SPEC_VERSION
from ..spec.coordination import (
    Problem,
    ProblemAgent,
    ProblemObject,
    compute_schedule,
    problem_to_json,
    schedule_to_json,
)
from ..spec.errors import InputError
from ..spec.jsontext import parse_json_text
from ..spec.reading import read_input_file
from ..spec.scenario import generate_scenario, scenario_to_json
from ..spec.world import Area
from .wire import LEVELS, PROTOCOL

__all__ = [
    "CORPUS_FORMAT",
    "VECTOR_FORMAT",
    "Vector",
    "Corpus",
    "build_corpus",
    "write_corpus",
    "get_corpus_digests",
    "WriteReport",
    "load_corpus",
    "get_default_corpus_dir",
    "dump_vector_json",
]

#: R1840, SPEC.md R2406: the corpus format tag (MANIFEST.json) and the vector file format tag.
CORPUS_FORMAT = "ostlab-vectors/2"
#: R1844: a corpus file larger than this is never read as a candidate list (the largest is ~0.3 MB).
MAX_CORPUS_FILE_BYTES = 16 << 20
VECTOR_FORMAT = "ostlab-vector/2"


def dump_vector_json(data: Any) -> bytes:
    """R1841: a vector file's canonical text: compact JSON, sorted keys, UTF-8, one trailing newline."""
    return (json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False) + "\n").encode("utf-8")


@dataclass(frozen=True)
class Vector:
    """R1841: one vector: what to send, what must come back."""

    id: str
    file: str
    level: str
    kind: str  # positive | negative
    data: dict

    @property
    def requires(self) -> tuple[str, ...]:
        return tuple(self.data.get("requires", ()))


@dataclass(frozen=True)
class Corpus:
    """R1840: a loaded corpus: its folder, manifest and vectors in manifest order."""

    root: Path
    manifest: dict
    vectors: tuple[Vector, ...]
    unlisted: tuple[str, ...]  # files in the folder the manifest does not name (never consumed)
    invalid: tuple[Vector, ...] = ()  # R1870: traces the run level's validator must refuse (never sent)

    def read_bytes(self, name: str) -> bytes:
        """R029: a listed file of the corpus, read bounded from a regular file."""
        return read_input_file(self.root / name, MAX_CORPUS_FILE_BYTES, what="a corpus file")


# -- schedule vectors (R1811) ---------------------------------------------------------------------

def _problem(objects: list[tuple], agents: list[tuple]) -> Problem:
    return Problem.build([ProblemObject(i, tuple(l), tuple(d), n) for i, l, d, n in objects],
                         [ProblemAgent(j, tuple(l), c) for j, l, c in agents])


#: Hand-made problems, each isolating one rule; (name, description, rules, objects, agents).
HAND_PROBLEMS = [
    ("single-object", "one object, one agent: start = CA + dist(loc, l), finish = start + dist(l, d)",
     ["R703", "R705"], [(0, (3, 0), (3, 5), 1)], [(0, (0, 0), 0)]),
    ("selection-tie-lowest-id", "two objects at the same reach cost: the lower object id is selected first",
     ["R704"], [(0, (0, 4), (9, 9), 1), (1, (4, 0), (0, 9), 1)], [(0, (0, 0), 0)]),
    ("opt-tie-lowest-id", "two agents select different objects with equal M: the lower id is Opt",
     ["R704"], [(0, (2, 0), (2, 6), 1), (1, (10, 0), (10, 6), 1)], [(0, (0, 0), 0), (1, (12, 0), 0)]),
    ("assigned-tie-lowest-agent-ids", "three agents equally far from a 2-agent object: agents 0 and 1 go",
     ["R705"], [(0, (5, 5), (5, 9), 2)], [(0, (5, 0), 0), (1, (0, 5), 0), (2, (10, 5), 0)]),
    ("threshold-nth-cost", "a 2-agent object waits for its second-cheapest agent: M = 2nd smallest C",
     ["R704", "R705"], [(0, (4, 0), (4, 3), 2)], [(0, (3, 0), 0), (1, (0, 0), 5), (2, (20, 20), 0)]),
    ("initial-costs", "accumulated costs CA_j shift who is cheapest",
     ["R703", "R704"], [(0, (1, 1), (6, 1), 1), (1, (2, 2), (2, 8), 1)], [(0, (0, 0), 9), (1, (9, 9), 0)]),
    ("sparse-ids", "object and agent ids need not be contiguous; ids order every tie",
     ["R701", "R704", "R705"], [(7, (3, 3), (0, 0), 1), (2, (3, 3), (6, 6), 1)], [(5, (0, 3), 0), (3, (6, 3), 0)]),
    ("no-objects", "nothing to schedule: an empty schedule, makespan = max CA_j",
     ["R706"], [], [(0, (0, 0), 4), (1, (1, 1), 7)]),
    ("chain-relocation", "an agent's location becomes its last destination (loc_j = d_p)",
     ["R705"], [(0, (0, 2), (0, 8), 1), (1, (0, 9), (5, 9), 1), (2, (9, 0), (9, 1), 1)], [(0, (0, 0), 0)]),
    ("all-agents-needed", "an object needing every agent",
     ["R704", "R705"], [(0, (6, 6), (0, 0), 3), (1, (1, 0), (2, 0), 1)], [(0, (0, 0), 0), (1, (8, 8), 2), (2, (4, 0), 1)]),
]


def _random_problem(seed: int, max_agents: int, max_objects: int, side: int) -> Problem:
    """A random valid problem drawn from PCG64(seed) (R1842: the draw order is fixed)."""
    rng = np.random.Generator(np.random.PCG64(seed))
    n = int(rng.integers(1, max_agents + 1))
    m = int(rng.integers(0, max_objects + 1))
    agents = [ProblemAgent(j, (int(rng.integers(0, side)), int(rng.integers(0, side))), int(rng.integers(0, 20)))
              for j in range(n)]
    objects, seen = [], set()
    while len(objects) < m:
        loc = (int(rng.integers(0, side)), int(rng.integers(0, side)))
        dst = (int(rng.integers(0, side)), int(rng.integers(0, side)))
        need = int(rng.integers(1, n + 1))
        if loc == dst or (loc, dst, need) in seen:
            continue
        seen.add((loc, dst, need))
        objects.append(ProblemObject(len(objects), loc, dst, need))
    return Problem.build(objects, agents)


def _schedule_vectors() -> list[dict]:
    out = []
    for k, (name, desc, rules, objs, agents) in enumerate(HAND_PROBLEMS, start=1):
        out.append((f"schedule/{k:03d}-{name}", desc, rules, _problem(objs, agents)))
    for k, (seed, na, no, side) in enumerate([(s, 4, 8, 16) for s in range(8)] + [(100, 8, 24, 40), (101, 10, 40, 60)],
                                            start=len(out) + 1):
        out.append((f"schedule/{k:03d}-random-seed{seed}", f"random problem, PCG64 seed {seed}", ["R704", "R705", "R706"],
                    _random_problem(seed, na, no, side)))
    vectors = []
    for vid, desc, rules, problem in out:
        # Shuffle the objects' listed order deterministically: the algorithm must not depend on it.
        pj = problem_to_json(problem)
        pj["objects"] = pj["objects"][::-1]
        vectors.append({"id": vid, "level": "schedule", "kind": "positive", "description": desc, "rules": rules,
                        "request": {"type": "schedule", "problem": pj},
                        "expect": {"reply": "schedule_ok", **schedule_to_json(compute_schedule(problem))}})
    return vectors


def _good_problem() -> dict:
    return problem_to_json(_problem([(0, (1, 1), (4, 4), 1), (1, (2, 0), (0, 2), 2)], [(0, (0, 0), 0), (1, (3, 3), 0)]))


def _negative_schedule_vectors() -> list[dict]:
    """R1812: problems every implementation must reject with ``bad_input``."""
    cases = []

    def case(name, desc, rules, mutate):
        p = _good_problem()
        # A mutation edits p in place or returns a replacement list; what dict.pop returns is no problem (R1860).
        out = mutate(p)
        cases.append((name, desc, rules, out if isinstance(out, list) else p))

    case("needs-more-agents-than-exist", "n_i > N: the object can never be moved", ["R1812"],
         lambda p: p["objects"][1].update(agents_needed=3))
    case("duplicate-object-attributes", "two objects with the same (l, d, n) are one object (R301)", ["R1812"],
         lambda p: p["objects"].append({**p["objects"][0], "id": 5}))
    case("duplicate-object-id", "two objects with the same id", ["R1812"],
         lambda p: p["objects"][1].update(id=0))
    case("duplicate-agent-id", "two agents with the same id", ["R1812"], lambda p: p["agents"][1].update(id=0))
    case("no-agents", "a problem needs at least one agent", ["R1812"], lambda p: p.update(agents=[]))
    case("missing-field", "an object without agents_needed", ["R1812"], lambda p: p["objects"][0].pop("agents_needed"))
    case("unknown-field", "an unknown field is rejected, not ignored", ["R1812"],
         lambda p: p["objects"][0].update(colour="red"))
    case("location-not-a-pair", "a location must be [x, y]", ["R1812"], lambda p: p["objects"][0].update(location=[1]))
    case("coordinate-not-integer", "coordinates are integers, not 1.5", ["R1812"],
         lambda p: p["agents"][0].update(location=[1.5, 0]))
    case("boolean-is-not-integer", "true is not the integer 1", ["R1812"],
         lambda p: p["objects"][0].update(agents_needed=True))
    case("negative-cost", "an accumulated cost is >= 0", ["R1812"], lambda p: p["agents"][0].update(cost=-1))
    case("zero-agents-needed", "n_i >= 1", ["R1812"], lambda p: p["objects"][0].update(agents_needed=0))
    case("negative-coordinate", "coordinates are >= 0", ["R1812"], lambda p: p["objects"][0].update(destination=[-1, 0]))
    case("problem-not-an-object", "a problem that is not a JSON object (a list holding one) is rejected",
         ["R1812"], lambda p: [p])
    out = []
    for k, (name, desc, rules, p) in enumerate(cases, start=1):
        out.append({"id": f"negative/schedule-{k:03d}-{name}", "level": "schedule", "kind": "negative",
                    "description": desc, "rules": rules, "request": {"type": "schedule", "problem": p},
                    "expect": {"error": "bad_input"}})
    return out


# -- agent vectors (R1820-R1829) ------------------------------------------------------------------

#: (name, description, agents, objects, seed, nmax, width, height, latency, played agents)
AGENT_SCENARIOS = [
    ("two-agents-play-0", "N=2, the implementation plays agent 0", 2, 3, 3, 2, 10, 6, 1, [0]),
    ("two-agents-play-1", "N=2, the implementation plays agent 1", 2, 3, 3, 2, 10, 6, 1, [1]),
    ("three-agents-joint-lift", "N=3 with objects needing 2-3 agents; the implementation plays agent 1",
     3, 4, 11, 3, 12, 8, 1, [1]),
    ("three-agents-play-two", "N=3, the implementation plays agents 0 and 2", 3, 4, 5, 3, 12, 8, 1, [0, 2]),
    ("latency-two", "latency 2: rounds last two steps", 3, 3, 7, 2, 9, 9, 2, [2]),
    ("play-everyone", "the implementation plays every agent", 2, 3, 13, 2, 8, 6, 1, [0, 1]),
]


def _agent_vectors() -> list[dict]:
    from ..refimpl.engine import RunOptions, run_scenario
    from ..spec.events import ListSink
    from .vectors_coverage import get_world  # R1821, R1834: the one world builder

    out = []
    for k, (name, desc, n, m, seed, nmax, w, h, lat, played) in enumerate(AGENT_SCENARIOS, start=1):
        s = generate_scenario(agents=n, objects=m, seed=seed, nmax=nmax, area=Area(w, h), latency=lat)
        sink = ListSink()
        result = run_scenario(s, RunOptions(), sink)
        sched = sink.of("schedule")[0]
        from .checks import compute_events_digest
        out.append({
            "id": f"agent/{k:03d}-{name}", "level": "agent", "kind": "positive", "description": desc,
            "rules": ["R1820", "R1827"], "requires": ["protocol:ccp"], "protocol": "ccp",
            "scenario": scenario_to_json(s), "world": get_world(s), "agents": played,
            "expect": {"verdict": result.verdict, "makespan": result.summary["makespan"],
                       "schedule": sched["schedule"], "schedule_makespan": sched["makespan"],
                       "digest": compute_events_digest(sink.events)},  # R1881: the all-reference run's events
        })
    s = generate_scenario(agents=2, objects=1, seed=0, nmax=1, area=Area(6, 4))
    out.append({"id": "negative/agent-001-unknown-protocol", "level": "agent", "kind": "negative",
                "description": "an agent of a protocol the implementation does not know is refused",
                "rules": ["R1812"], "request": {"type": "agent_start", "session": 0, "agent": 0,
                                                 "protocol": "no-such-protocol", "world": get_world(s)},
                "expect": {"error": "unsupported"}})
    return out


# -- run vectors (R1813-R1817) -------------------------------------------------------------------

#: (name, description, agents, objects, seed, nmax, width, height, latency, keyframe interval)
RUN_SCENARIOS = [
    ("two-agents", "N=2, M=3: search, coordination, execution", 2, 3, 3, 2, 10, 6, 1, 10),
    ("joint-lifts", "N=3 with objects needing 2-3 agents", 3, 4, 11, 3, 12, 8, 1, 10),
    ("latency-two", "latency 2", 3, 3, 7, 2, 9, 9, 2, 25),
]


def _run_vectors() -> tuple[list[dict], dict[str, bytes]]:
    import tempfile

    from ..recording import record_run
    from ..refimpl.engine import RunOptions
    from ..runner import RunRequest
    from ..spec.events import TOPIC_SCHEDULE
    from ..traces import open_trace
    from .checks import compute_events_digest

    out, blobs = [], {}
    for k, (name, desc, n, m, seed, nmax, w, h, lat, kf) in enumerate(RUN_SCENARIOS, start=1):
        s = generate_scenario(agents=n, objects=m, seed=seed, nmax=nmax, area=Area(w, h), latency=lat)
        vid = f"run/{k:03d}-{name}"
        with tempfile.TemporaryDirectory() as tmp:
            path = str(Path(tmp) / "t.mcap")
            result = record_run(RunRequest(s, RunOptions(keyframe_interval=kf)), path)
            raw = Path(path).read_bytes()
            with open_trace(path) as reader:
                events = list(reader.events())
        sched = next(r for t, _, r in events if t == TOPIC_SCHEDULE)
        blobs[vid + ".mcap"] = raw
        out.append({
            "id": vid, "level": "run", "kind": "positive", "description": desc, "rules": ["R1813", "R1814"],
            "requires": ["protocol:ccp"],
            "request": {"type": "run", "scenario": scenario_to_json(s),
                        "options": {"protocol": "ccp", "keyframe_interval": kf}},
            "files": [{"file": vid + ".mcap", "sha256": hashlib.sha256(raw).hexdigest()}],
            "expect": {"trace": vid + ".mcap", "digest": compute_events_digest(events), "verdict": result.verdict,
                       "makespan": result.summary["makespan"], "schedule": sched["schedule"],
                       "schedule_makespan": sched["makespan"]},
        })
    good = scenario_to_json(generate_scenario(agents=2, objects=2, seed=1, nmax=2, area=Area(8, 4)))
    bad_need = json.loads(json.dumps(good))
    bad_need["objects"][0]["agents_needed"] = 3
    same_cell = json.loads(json.dumps(good))
    same_cell["objects"][0]["destination"] = same_cell["objects"][0]["location"]
    for j, (name, desc, scen, protocol, code) in enumerate([
            ("needs-more-agents-than-exist", "a scenario object with n_i > N (R204)", bad_need, "ccp", "bad_input"),
            ("location-is-destination", "an object whose location is its destination (R203)", same_cell, "ccp",
             "bad_input"),
            ("unknown-protocol", "a protocol the implementation does not know", good, "no-such-protocol",
             "unsupported")], start=1):
        out.append({"id": f"negative/run-{j:03d}-{name}", "level": "run", "kind": "negative", "description": desc,
                    "rules": ["R1812"], "request": {"type": "run", "scenario": scen,
                                                    "options": {"protocol": protocol, "keyframe_interval": 10}},
                    "expect": {"error": code}})
    return out, blobs


# -- js: vectors that kill mutants of examples/js-coordination (CONFORMANCE.md R1891) ------------
# Engineer js's section: each vector closes a hole the mutation test (tests/test_mutation.py) found;
# the scenarios were searched for one on which the named mutant's event stream differs.

#: (name, description, protocol, protocol options, scenario arguments, keyframe interval, mutant killed)
JS_RUN_VECTORS: list[tuple[str, str, str, dict, dict, int, str]] = [
    ("hcp-offer-by-stamp", "HCP: a free agent holding two requests offers to the smaller stamp, not the smaller "
     "requester id (R1322)", "hcp", {}, dict(n=4, m=6, seed=13, nmax=3, w=12, h=8), 10,
     "hcp-offer-lowest-requester"),
    ("hcp-abandon-order", "HCP priority, latency 2: an abandonment releases the accepted partners, then the "
     "unanswered offers, then broadcasts closed (R1326, R1331)", "hcp", {},
     dict(n=4, m=8, seed=34, nmax=4, w=12, h=8, lat=2), 10, "hcp-abandon-offers-first"),
    ("hcp-settle-restart", "HCP: the settle phase restarts from the lowest id after every firing agent (R1823)",
     "hcp", {}, dict(n=3, m=5, seed=10, nmax=3, w=10, h=8), 10, "settle-whole-pass"),
    ("ccp-batch-default-size", "ccp-batch without protocol options: the batch size is the default K = 4 "
     "(R1403, R1420) and the summary reports it; the complete schedule is reported once more (R1423)",
     "ccp-batch", {}, dict(n=2, m=8, seed=0, nmax=2, w=10, h=6), 10, "batch-default-size-five"),
]


def _js_vectors() -> tuple[list[dict], dict[str, bytes]]:
    """R1891: the run vectors of JS_RUN_VECTORS and a run negative with a fractional coordinate (R202)."""
    from .vectors_coverage import make_run_vector

    out, blobs = [], {}
    for k, (name, desc, protocol, popts, sargs, kf, _mutant) in enumerate(JS_RUN_VECTORS, start=1):
        vid = f"run/js-{k:03d}-{name}"
        vector, blobs[vid + ".mcap"] = make_run_vector(vid, desc, protocol, popts, sargs, kf,
                                                       ["R1813", "R1814", "R1891"])
        out.append(vector)
    fractional = scenario_to_json(generate_scenario(agents=2, objects=2, seed=1, nmax=2, area=Area(8, 4)))
    fractional["objects"][0]["location"] = [fractional["objects"][0]["location"][0] + 0.5,
                                            fractional["objects"][0]["location"][1]]
    out.append({"id": "negative/run-js-001-coordinate-not-integer", "level": "run", "kind": "negative",
                "description": "a scenario whose object location has a fractional coordinate (R202: floats are "
                "not integers)", "rules": ["R202", "R1812", "R1891"], "requires": ["protocol:ccp"],
                "request": {"type": "run", "scenario": fractional,
                            "options": {"protocol": "ccp", "keyframe_interval": 10}},
                "expect": {"error": "bad_input"}})
    return out, blobs


# -- building and loading -------------------------------------------------------------------------

def build_corpus(levels: tuple[str, ...] = LEVELS, ids: Iterable[str] | None = None) -> dict[str, bytes]:
    """R1840-R1842: every corpus file (relative path -> bytes), deterministic byte for byte.

    ``ids`` keeps only the named vectors (a sub-corpus, for tests and quick checks).
    """
    vectors: list[dict] = []
    if "schedule" in levels:
        vectors += _schedule_vectors() + _negative_schedule_vectors() + _spec_negative_vectors("schedule")
    blobs: dict[str, bytes] = {}
    invalid: list[dict] = []
    if "run" in levels:
        run, blobs = _run_vectors()
        spec_runs, spec_blobs = _spec_run_vectors()
        vectors += run + spec_runs + _spec_negative_vectors("run")
        blobs.update(spec_blobs)
    if "agent" in levels:
        vectors += _agent_vectors()
    if "run" in levels or "agent" in levels:  # R1873-R1875: the coverage vectors (vectors_coverage.py)
        from .vectors_coverage import build_coverage_vectors

        more, invalid, more_blobs = build_coverage_vectors(len(RUN_SCENARIOS) + 1, len(AGENT_SCENARIOS) + 1, 4)
        vectors += [v for v in more if v["level"] in levels]
        if "run" not in levels:
            invalid = []
        blobs.update(more_blobs)
    if "run" in levels:  # R1891: js's mutant-killing vectors (section above)
        js_vectors, js_blobs = _js_vectors()
        vectors += js_vectors
        blobs.update(js_blobs)
    from .vectors_world import build_world_vectors  # R1835: the world options at every level

    world_vectors, world_blobs = build_world_vectors(levels)
    vectors += world_vectors
    blobs.update(world_blobs)
    from .vectors_settled import build_settled_vectors  # R1888: the readings SPEC_VERSION 2.0.0 settled

    settled_vectors, settled_blobs = build_settled_vectors(levels)
    vectors += settled_vectors
    blobs.update(settled_blobs)
    from .vectors_boundary import build_boundary_vectors  # R1849: every boundary reached by two vectors

    boundary_vectors, boundary_blobs = build_boundary_vectors(levels)
    vectors += boundary_vectors
    blobs.update(boundary_blobs)
    vectors.sort(key=lambda v: LEVELS.index(v["level"]))
    if ids is not None:
        keep = list(ids)
        unknown = sorted(set(keep) - {v["id"] for v in vectors + invalid})
        if unknown:
            raise ValueError(f"no such vectors: {', '.join(unknown)}")
        vectors = [v for v in vectors if v["id"] in keep]
        invalid = [v for v in invalid if v["id"] in keep]
    files: dict[str, bytes] = {}
    for v in vectors + invalid:
        for extra in v.get("files", []):
            files[extra["file"]] = blobs[extra["file"]]

    def entries(listed: list[dict]) -> list[dict]:
        out = []
        for v in listed:
            body = {"format": VECTOR_FORMAT, "requires": [], **v}
            name = v["id"] + ".json"
            files[name] = dump_vector_json(body)
            out.append({"id": v["id"], "file": name, "level": v["level"], "kind": v["kind"],
                        "sha256": hashlib.sha256(files[name]).hexdigest()})
        return out

    manifest = {"format": CORPUS_FORMAT, "protocol": PROTOCOL, "spec_version": SPEC_VERSION,
                "levels": [lv for lv in LEVELS if lv in levels], "vectors": entries(vectors)}
    if invalid:  # R1870: the validator's own test traces, never sent to an implementation
        manifest["invalid"] = entries(invalid)
    files["MANIFEST.json"] = dump_vector_json(manifest)
    return dict(sorted(files.items()))


def get_corpus_files(out: str | Path) -> list[str]:
    """R1844: the files the corpus manifest at ``out`` lists (and its listed vectors' ``files``), as
    paths under ``out``: only candidates for removal, never a warrant for it (R2227).

    A manifest that cannot be read, is not of this format, or lists a path leaving ``out`` lists
    nothing (it may be anyone's); each candidate must still pass SPEC.md R2229 to be removed.
    """
    out = Path(out)
    manifest = _read_listed_json(out / "MANIFEST.json")
    if not isinstance(manifest, dict) or manifest.get("format") != CORPUS_FORMAT:
        return []
    listed: list[str] = []
    entries = [e for key in ("vectors", "invalid") if isinstance(manifest.get(key), list) for e in manifest[key]]
    for e in entries:  # R1870: the invalid traces are the corpus's files too
        name = e.get("file") if isinstance(e, dict) else None
        if not _is_inside(name):
            continue
        listed.append(str(out / name))
        body = _read_listed_json(out / name)
        for extra in body.get("files", []) if isinstance(body, dict) and isinstance(body.get("files"), list) else []:
            if isinstance(extra, dict) and _is_inside(extra.get("file")):
                listed.append(str(out / extra["file"]))
    return sorted(set(listed))


def _is_inside(name) -> bool:
    """Whether a manifest's file name is a relative path that stays below the corpus folder."""
    return isinstance(name, str) and bool(name) and ".." not in Path(name).parts and not Path(name).is_absolute()


def _read_listed_json(path: Path):
    """A corpus file read strictly and bounded (R020, R027), or None when it is no readable JSON."""
    try:
        if path.is_symlink():
            return None
        return parse_json_text(read_input_file(path, MAX_CORPUS_FILE_BYTES, what="a corpus file"), source=str(path))
    except (OSError, InputError):
        return None


def write_corpus(out: str | Path, files: dict[str, bytes] | None = None, *, force: bool = False) -> WriteReport:
    """R1844: write the corpus under ``out``; remove stale files the previous manifest listed only when
    ostlab's ledger says ostlab wrote them (R2227-R2229).

    A file in the way that ostlab did not write (R2201) is refused before anything is written, unless
    ``force``; the folder's own manifest vouches for nothing.
    """
    from ..outputs import check_outputs, remove_output, write_output

    out = Path(out)
    files = build_corpus() if files is None else files
    if out.exists() and not out.is_dir():
        raise InputError("is not a folder", source=str(out))
    candidates = get_corpus_files(out)
    targets = {str(out / rel): data for rel, data in files.items()}
    check_outputs(targets, force=force)
    new_paths = {os.path.normpath(p) for p in targets}
    stale = [p for p in candidates if os.path.normpath(p) not in new_paths]
    written = []
    for path, data in targets.items():
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_output(path, data, force=force, checked=True)
        written.append(path)
    removed, kept = [], []
    for path in stale:
        (removed if remove_output(path, root=out, force=force) else kept).append(path)
    return WriteReport(tuple(written), tuple(removed), tuple(p for p in kept if os.path.lexists(p)))


@dataclass(frozen=True)
class WriteReport:
    """What ``write_corpus`` did: files written, stale files removed, stale files kept (edited since)."""

    written: tuple[str, ...]
    removed: tuple[str, ...]
    kept: tuple[str, ...]


def get_default_corpus_dir() -> Path | None:
    """SPEC.md R2250: the corpus this ostlab carries: the installed package's, else the source tree's
    ``vectors/``; None when there is neither."""
    from ..paths import get_vectors_dir

    return get_vectors_dir()


def _read_corpus_file(path: Path, missing: str) -> bytes:
    """R029: a file the manifest lists, bounded, from a regular file; a missing one is named as such."""
    try:
        return read_input_file(path, MAX_CORPUS_FILE_BYTES, what="a corpus file")
    except InputError as err:
        if err.reason.startswith("cannot read: "):
            raise InputError(f"{missing}: {err.reason[len('cannot read: '):]}", source=str(path)) from None
        raise


def load_corpus(root: str | Path) -> Corpus:
    """R1840, R1843: read and check a corpus: format, every listed file present with its digest."""
    root = Path(root)
    mpath = root / "MANIFEST.json"
    src = str(mpath)
    manifest = parse_json_text(_read_corpus_file(mpath, "cannot read the corpus manifest"), source=src)
    if not isinstance(manifest, dict) or manifest.get("format") != CORPUS_FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else None
        raise InputError(f"format is {got!r}; this ostlab reads {CORPUS_FORMAT}", source=src, field="format")
    if manifest.get("protocol") != PROTOCOL:
        raise InputError(f"corpus is for protocol {manifest.get('protocol')!r}; this harness speaks {PROTOCOL}",
                         source=src, field="protocol")
    built_for = manifest.get("spec_version")
    if not isinstance(built_for, str) or built_for.split(".")[0] != SPEC_VERSION.split(".")[0]:
        raise InputError(f"corpus was built for SPEC_VERSION {built_for!r}; this harness checks against "
                         f"{SPEC_VERSION} (another major version, SPEC.md R2408)", source=src, field="spec_version")
    vectors: list[Vector] = []
    invalid: list[Vector] = []
    listed = {"MANIFEST.json"}
    for section in ("vectors", "invalid"):
        if not isinstance(manifest.get(section, []), list):
            raise InputError("must be an array", source=src, field=section)
    entries = [(e, vectors, "vectors", k) for k, e in enumerate(manifest.get("vectors", []))]
    entries += [(e, invalid, "invalid", k) for k, e in enumerate(manifest.get("invalid", []))]
    for e, into, section, k in entries:
        name = e.get("file") if isinstance(e, dict) else None
        if not isinstance(name, str) or ".." in Path(name).parts or Path(name).is_absolute():
            raise InputError("bad file entry", source=src, field=f"{section}[{k}].file")
        listed.add(name)
        raw = _read_corpus_file(root / name, "listed vector missing")
        if hashlib.sha256(raw).hexdigest() != e.get("sha256"):
            raise InputError("digest differs from MANIFEST.json (edited or corrupt vector)", source=str(root / name))
        data = parse_json_text(raw, source=str(root / name))
        if not isinstance(data, dict):
            raise InputError(f"not an {VECTOR_FORMAT} vector (a JSON object)", source=str(root / name))
        if data.get("format") != VECTOR_FORMAT or data.get("level") not in LEVELS:
            raise InputError(f"not an {VECTOR_FORMAT} vector of a known level", source=str(root / name))
        for key in ("id", "kind"):
            if not isinstance(data.get(key), str):
                raise InputError("must be a string", source=str(root / name), field=key)
        if not isinstance(data.get("files", []), list):
            raise InputError("must be an array", source=str(root / name), field="files")
        for k2, extra in enumerate(data.get("files", [])):
            fname = extra.get("file") if isinstance(extra, dict) else None
            if not isinstance(fname, str) or ".." in Path(fname).parts or Path(fname).is_absolute():
                raise InputError("bad file entry", source=str(root / name), field=f"files[{k2}]")
            blob = _read_corpus_file(root / fname, "file of a vector missing")
            if hashlib.sha256(blob).hexdigest() != extra.get("sha256"):
                raise InputError(f"digest differs from {name} (edited or corrupt file)", source=str(root / fname))
            listed.add(fname)
        into.append(Vector(data["id"], name, data["level"], data["kind"], data))
    unlisted = tuple(sorted(p.relative_to(root).as_posix() for p in root.rglob("*")
                            if p.is_file() and p.relative_to(root).as_posix() not in listed))
    return Corpus(root, manifest, tuple(vectors), unlisted, tuple(invalid))


# -- spec vectors: each pins one resolution of the spec's text (SPEC.md R005, R606, R1106-R1113) ----------
# Kept apart from the corpus's other vectors; every vector names the rule whose text it pins.

def _spec_scenario(agents: int, objects: list[tuple], width: int, height: int, **fields: Any) -> dict:
    """A hand-made scenario (R202) with objects ``(lx, ly, dx, dy, n)``, in canonical form (R301)."""
    from ..spec.scenario import parse_scenario

    data = {"format": "ostlab-scenario/1", "agents": agents, "area": {"width": width, "height": height},
            "objects": [{"location": [lx, ly], "destination": [dx, dy], "agents_needed": n}
                        for lx, ly, dx, dy, n in objects], **fields}
    return scenario_to_json(parse_scenario(data))


def _spec_run_cases() -> list[tuple]:
    """The spec run vectors: (name, description, rules, protocol, scenario, keyframe interval)."""
    from ..spec.scenario import parse_scenario
    from ..worked_example import KEYFRAME_INTERVAL, WORKED_EXAMPLE_SCENARIO

    return [
    ("two-found-in-one-step", "agent 0 senses two objects in step 1: one firing of the search row and of the "
     "comm row, one record per object in key order (R404, R1109)", ["R404", "R1109", "R617"], "ccp",
     _spec_scenario(2, [(2, 0, 5, 0, 1), (2, 2, 6, 3, 2)], 8, 4), 10),
    ("one-agent", "N = 1: every broadcast is sent with to [] and counted in messages.sent, never delivered "
     "(R501, R1110, R1111)", ["R501", "R1110", "R1111"], "ccp",
     _spec_scenario(1, [(4, 1, 0, 2, 1), (1, 2, 5, 0, 1)], 6, 3), 10),
    ("settle-restarts", "HCP run whose settle phase restarts from the lowest id after a firing; whole passes "
     "would report its transitions in another order (R606 (c), R1823)", ["R606", "R1823"], "hcp",
     scenario_to_json(generate_scenario(agents=4, objects=5, seed=3, area=Area(8, 4))), 10),
    ("base-on-first-waypoint", "sensor range 0 and base (0, 0): agent 0's first waypoint is the base, so the "
     "keyframe of step 0 has waypoint 1 (R405, R1106)", ["R405", "R1106"], "ccp",
     _spec_scenario(2, [(1, 1, 4, 0, 1), (4, 1, 1, 0, 2)], 6, 2, sensor_range=0), 5),
    ("worked-example", "the run of SPEC.md chapter 21, record by record (R2101-R2104)", ["R2101", "R2103", "R2104"],
     "ccp", scenario_to_json(parse_scenario(WORKED_EXAMPLE_SCENARIO)), KEYFRAME_INTERVAL),
    ]


def _spec_run_vectors() -> tuple[list[dict], dict[str, bytes]]:
    """The spec run vectors and their reference traces (recorded by the reference step engine)."""
    import tempfile

    from ..recording import record_run
    from ..refimpl.engine import RunOptions
    from ..runner import RunRequest
    from ..spec.scenario import parse_scenario
    from ..traces import open_trace
    from .run_level import compute_events_digest

    runs, blobs = [], {}
    for k, (name, desc, rules, protocol, scen, kf) in enumerate(_spec_run_cases(), start=1):
        vid = f"run/spec-{k:03d}-{name}"
        with tempfile.TemporaryDirectory() as tmp:
            path = str(Path(tmp) / "t.mcap")
            result = record_run(RunRequest(parse_scenario(scen), RunOptions(protocol=protocol, keyframe_interval=kf)),
                                path)
            raw = Path(path).read_bytes()
            with open_trace(path) as reader:
                events = list(reader.events())
        schedules = [r for t, _, r in events if t == "schedule"]
        blobs[vid + ".mcap"] = raw
        runs.append({
            "id": vid, "level": "run", "kind": "positive", "description": desc, "rules": ["R1813", "R1814", *rules],
            "requires": [f"protocol:{protocol}"],
            "request": {"type": "run", "scenario": scen, "options": {"protocol": protocol, "keyframe_interval": kf}},
            "files": [{"file": vid + ".mcap", "sha256": hashlib.sha256(raw).hexdigest()}],
            "expect": {"trace": vid + ".mcap", "digest": compute_events_digest(events), "verdict": result.verdict,
                       "makespan": result.summary["makespan"],
                       "schedule": schedules[0]["schedule"] if schedules else None,
                       "schedule_makespan": schedules[0]["makespan"] if schedules else None},
        })
    return runs, blobs


def _spec_negative_vectors(level: str) -> list[dict]:
    """The spec negatives of ``level``: integers written with a fraction are refused (R005)."""
    problem = _good_problem()
    problem["objects"][0]["location"] = [float(c) for c in problem["objects"][0]["location"]]  # written 1.0, not 1
    scen = _spec_scenario(2, [(1, 1, 4, 0, 1), (4, 1, 1, 0, 2)], 6, 2)
    scen["agents"] = 2.0
    negatives = [
        {"id": "negative/schedule-spec-001-whole-float-coordinate", "level": "schedule", "kind": "negative",
         "description": "a coordinate written with a fraction ('1.0') is not an integer, though its value is whole "
                        "(R005)", "rules": ["R005", "R711", "R1812"],
         "request": {"type": "schedule", "problem": problem}, "expect": {"error": "bad_input"}},
        {"id": "negative/run-spec-001-whole-float-agents", "level": "run", "kind": "negative",
         "description": "a scenario whose agents is written '2.0' is refused: not an integer (R005, R202)",
         "rules": ["R005", "R202", "R1817"],
         "request": {"type": "run", "scenario": scen, "options": {"protocol": "ccp", "keyframe_interval": 10}},
         "expect": {"error": "bad_input"}},
    ]
    return [v for v in negatives if v["level"] == level]
