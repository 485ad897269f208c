"""A seeded fuzz campaign over every input boundary (issue 8): mutate valid inputs, count outcomes.

Each input is a mutation of a valid document (scenario, coordination problem, fault schedule,
conformance reply) or of a real trace file; it is fed to its parser. An input is *accepted*,
*rejected* (a typed, one-line error: ``InputError`` or the harness's ``WireError``) or *lost*
(anything else: a crash). Accepted small scenarios are also run to their verdict.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections import Counter
from typing import Any, Callable

import numpy as np

from .harness.wire import WireError, check_reply
from .refimpl.engine import RunOptions, run_scenario
from .spec.coordination import parse_problem
from .spec.errors import InputError
from .spec.faults import parse_fault_schedule
from .spec.scenario import generate_scenario, parse_scenario, scenario_to_json
from .spec.world import Area
from .traces import open_trace

__all__ = ["run_fuzz_campaign", "mutate_document", "mutate_bytes"]

KINDS = ("scenario", "problem", "faults", "reply", "trace")


def _seed_documents() -> dict[str, Any]:
    scenario = scenario_to_json(generate_scenario(3, 4, 1, area=Area(12, 6)))
    problem = {"objects": [{"id": 0, "location": [1, 1], "destination": [5, 5], "agents_needed": 2},
                           {"id": 1, "location": [3, 0], "destination": [0, 4], "agents_needed": 1}],
               "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [3, 3], "cost": 7}]}
    faults = {"format": "ostlab-faults/1", "drop": [{"kind": "select", "from": 0, "nth": 1}],
              "crash": [{"agent": 1, "step": 40}], "random": {"seed": 3, "loss": 0.1}}
    reply = {"type": "schedule_ok", "in_reply_to": 1,
             "schedule": [{"object": 0, "agents": [0, 1], "start": 5, "finish": 9}], "makespan": 9}
    return {"scenario": scenario, "problem": problem, "faults": faults, "reply": reply}


def _random_value(rng: np.random.Generator, depth: int = 0) -> Any:
    pick = int(rng.integers(0, 11 if depth < 2 else 8))
    if pick == 0:
        return None
    if pick == 1:
        return bool(rng.integers(0, 2))
    if pick == 2:
        return int(rng.integers(-5, 6))
    if pick == 3:
        return int(rng.choice([-(2**63), -1, 0, 1, 2**31, 10**12, 10**30]))
    if pick == 4:
        return float(rng.choice([0.5, -1.5, 1e308, 3.0]))
    if pick == 5:
        return str(rng.choice(["", "x", "ostlab-scenario/2", "ccp", "\u00e9", "0"]))
    if pick == 6:
        return [int(rng.integers(-3, 30)), int(rng.integers(-3, 30))]
    if pick == 7:
        return []
    if pick in (8, 9):
        return [_random_value(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    return {str(rng.choice(["a", "id", "location", "type"])): _random_value(rng, depth + 1)
            for _ in range(int(rng.integers(0, 3)))}


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(doc, dict):
        for k in sorted(doc):
            out += _paths(doc[k], prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, prefix + (i,))
    return out


def mutate_document(doc: Any, rng: np.random.Generator) -> Any:
    """One to three mutations: replace a value, delete a key or entry, or repeat a list entry."""
    doc = json.loads(json.dumps(doc))
    for _ in range(int(rng.integers(1, 4))):
        paths = _paths(doc)
        path = paths[int(rng.integers(0, len(paths)))]
        if not path:
            doc = _random_value(rng)
            continue
        parent = doc
        try:
            for p in path[:-1]:
                parent = parent[p]
        except (KeyError, IndexError, TypeError):
            continue
        last, op = path[-1], int(rng.integers(0, 3))
        if op == 0:
            parent[last] = _random_value(rng)
        elif op == 1:
            del parent[last]
        elif isinstance(parent, list):
            parent.insert(last, json.loads(json.dumps(parent[last])))
        else:
            parent[last] = _random_value(rng)
    return doc


def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """Bit flips, an insertion of junk, and/or a cut."""
    buf = bytearray(data)
    for _ in range(int(rng.integers(0, 6))):
        at = int(rng.integers(0, len(buf)))
        buf[at] ^= 1 << int(rng.integers(0, 8))
    if rng.integers(0, 2):
        at = int(rng.integers(0, len(buf) + 1))
        buf[at:at] = rng.integers(0, 256, size=int(rng.integers(1, 17)), dtype=np.uint8).tobytes()
    if rng.integers(0, 2):
        buf = buf[: int(rng.integers(0, len(buf) + 1))]
    return bytes(buf)


def _small(s) -> bool:
    return s.agents <= 6 and len(s.objects) <= 8 and s.area.width * s.area.height <= 2500


def run_fuzz_campaign(inputs: int, seed: int, progress: Callable[[int], None] | None = None) -> dict:
    """Feed ``inputs`` mutated inputs to their parsers; count accepted, rejected, lost, and run verdicts."""
    from .recording import record_run
    from .runner import RunRequest

    rng = np.random.Generator(np.random.PCG64(seed))
    docs = _seed_documents()
    with tempfile.TemporaryDirectory(prefix="ostlab-fuzz-") as tmp:
        trace_path = os.path.join(tmp, "seed.mcap")
        record_run(RunRequest(generate_scenario(2, 2, 3, area=Area(10, 4))), trace_path)
        with open(trace_path, "rb") as fh:
            trace = fh.read()
        outcomes: Counter = Counter()
        verdicts: Counter = Counter()
        lost: list[dict] = []
        for k in range(inputs):
            kind = KINDS[int(rng.integers(0, len(KINDS)))]
            try:
                if kind == "trace":
                    path = os.path.join(tmp, "t.mcap")
                    with open(path, "wb") as fh:
                        fh.write(mutate_bytes(trace, rng))
                    reader = open_trace(path)
                    for _ in reader.events():
                        pass
                elif kind == "reply":
                    check_reply(mutate_document(docs["reply"], rng), 1, "schedule_ok")
                else:
                    data = mutate_document(docs[kind], rng)
                    parser = {"scenario": parse_scenario, "problem": parse_problem,
                              "faults": parse_fault_schedule}[kind]
                    parsed = parser(data, source="fuzz.json")
                    if kind == "scenario" and _small(parsed):
                        verdicts[run_scenario(parsed, RunOptions()).summary["verdict"]] += 1
                outcomes[(kind, "accepted")] += 1
            except (InputError, WireError):
                outcomes[(kind, "rejected")] += 1
            except Exception as e:  # noqa: BLE001 - a lost input is exactly what a campaign counts
                outcomes[(kind, "lost")] += 1
                lost.append({"input": k, "kind": kind, "error": f"{type(e).__name__}: {e}"[:200]})
            if progress:
                progress(1)
    by_kind = {kind: {o: outcomes[(kind, o)] for o in ("accepted", "rejected", "lost")} for kind in KINDS}
    return {"inputs": inputs, "seed": seed, "by_kind": by_kind, "runs": sum(verdicts.values()),
            "verdicts": dict(sorted(verdicts.items())), "lost": lost}
