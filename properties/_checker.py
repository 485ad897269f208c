"""The explicit-state model checker (SPEC.md chapter 17): breadth-first search over a model.

>>> from ostlab.spec.scenario import generate_scenario
>>> from ostlab.spec.world import Area
>>> s = generate_scenario(agents=2, objects=1, seed=0, nmax=2, area=Area(6, 3))
>>> report = explore(CCPModel(s, max_delay=1))
>>> report.verdict, report.violation
('ok', None)
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from ..spec.errors import InputError
from ..spec.scenario import Scenario, generate_scenario
from ..spec.world import Area
from ._compact import REDUCTIONS, CompactEngine
from ._model import CCPModel, ModelViolation
from ._models import MODELS
from ._search import explore_compact, get_peak_memory_bytes

__all__ = ["CheckReport", "EXIT_CODES", "explore", "build_instance", "replay_path", "get_model", "get_path_json",
           "parse_path_json", "recheck_path", "ENGINES", "REDUCTIONS",
           "MAX_AGENTS", "MAX_OBJECTS"]

#: R1707: the largest instance ``ostlab check`` takes (chosen from R1722's measurements).
MAX_AGENTS = 8
MAX_OBJECTS = 8

#: R1707: the exit status of ``ostlab check`` per outcome.
EXIT_CODES = {"ok": 0, "incomplete": 4, "deadlock": 10, "safety": 11, "consistency": 12, "termination": 13,
              "timing": 14}


@dataclass
class CheckReport:
    """R1706: what an exploration found and how much it explored."""

    protocol: str
    agents: int
    objects: int
    max_delay: int
    latency: int
    generated: int = 0
    distinct: int = 0
    depth: int = 0
    max_step: int = 0
    terminal: int = 0
    seconds: float = 0.0
    verdict: str = "ok"
    violation: ModelViolation | None = None
    path: list[tuple] = field(default_factory=list)
    witness: list[tuple] = field(default_factory=list)  # a path to the first terminal state found
    engine: str = "reference"
    reduction: str = "none"
    visited: str = "exact"
    stopped: str | None = None  # R1720: which bound stopped an incomplete search
    peak_memory: int = 0
    memory_per_state: float = 0.0
    peak_window: int = 0
    collision_bound: float | None = None
    local_hits: int = 0
    passed: int = 0  # R1718: states passed through (one reduced successor), without a parent record
    stored: int = 0  # states with a parent record (distinct - passed)
    enabled: int = 0  # R1721: enabled actions of the expanded states (por only)
    pruned: int = 0  # R1721: enabled actions por did not take
    local_misses: int = 0
    states: set | None = None
    terminals: set | None = None

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.verdict]

    def to_json(self) -> dict:
        out = {"protocol": self.protocol, "agents": self.agents, "objects": self.objects,
               "max_delay": self.max_delay, "latency": self.latency, "states_generated": self.generated,
               "states_distinct": self.distinct, "depth": self.depth, "max_step": self.max_step,
               "terminal_states": self.terminal, "verdict": self.verdict}
        out.update({"engine": self.engine, "reduction": self.reduction, "visited": self.visited,
                    "stopped": self.stopped})
        if self.reduction == "por":
            out.update({"actions_enabled": self.enabled, "actions_pruned": self.pruned,
                        "states_passed": self.passed})
        if self.collision_bound is not None:
            out["collision_bound"] = self.collision_bound
        if self.violation is not None:
            out["violation"] = {"kind": self.violation.kind, "message": self.violation.message,
                                "agents": list(self.violation.agents), "length": len(self.path)}
        return out


def get_model(protocol: str) -> type:
    """R1701: the model class of ``protocol``."""
    try:
        return MODELS[protocol]
    except KeyError:
        raise InputError(f"no model for protocol {protocol!r}; the checker models: {', '.join(sorted(MODELS))}",
                         field="--protocol") from None


def build_instance(agents: int, objects: int, seed: int = 0, latency: int = 1) -> Scenario:
    """R1708: the checked instance: a 3N x 3 area (one 3 x 3 subarea per agent) and R206's generator."""
    if not 1 <= agents <= MAX_AGENTS:
        raise InputError(f"must be 1..{MAX_AGENTS} for explicit-state checking, got {agents}", field="--agents")
    if not 0 <= objects <= MAX_OBJECTS:
        raise InputError(f"must be 0..{MAX_OBJECTS} for explicit-state checking, got {objects}", field="--objects")
    return generate_scenario(agents=agents, objects=objects, seed=seed, nmax=agents, area=Area(3 * agents, 3),
                             latency=latency)


#: R1716: the search engines: ``compact`` (R1714-R1716) and ``reference`` (the plain search over frozen states).
ENGINES = ("compact", "reference")


def explore(model: CCPModel, *, max_states: int = 2_000_000, progress: Callable[[int], None] | None = None,
            engine: str = "compact", reduction: str = "none", max_seconds: float | None = None,
            max_memory: int | None = None, visited: str = "exact", collect: bool = False,
            engine_cls: type | None = None) -> CheckReport:
    """R1706: breadth-first search from the initial state; stops at the first violation (shortest path).

    ``progress`` (R2215) is called with the number of distinct states every 4,096 new states.
    ``engine`` and ``reduction`` choose R1716's engine and R1718's reduction; ``max_seconds`` and
    ``max_memory`` (bytes) bound the search like ``max_states`` (R1720).
    """
    s = model.scenario
    report = CheckReport(model.protocol_name, s.agents, len(s.objects), model.max_delay, model.latency)
    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r}; known: {', '.join(ENGINES)}", field="--engine")
    if reduction not in REDUCTIONS:
        raise InputError(f"unknown reduction {reduction!r}; known: {', '.join(REDUCTIONS)}", field="--reduction")
    if engine == "compact":
        explore_compact(model, report, reduction=reduction, max_states=max_states, max_seconds=max_seconds,
                        max_memory=max_memory, visited=visited, progress=progress, collect=collect,
                        engine_cls=engine_cls or CompactEngine)
        return report
    if reduction != "none" or visited != "exact" or collect:
        raise InputError("the reference engine explores every state exactly: it takes only --reduction none",
                         field="--engine")
    return _explore_reference(model, report, max_states=max_states, progress=progress)


def _explore_reference(model: CCPModel, report: CheckReport, *, max_states: int,
                       progress: Callable[[int], None] | None) -> CheckReport:
    """R1716: the reference search (the checker before R1714): a dict of frozen configurations."""
    t0 = time.perf_counter()
    start = model.initial()
    index = {start: 0}
    parent: list[tuple[int, tuple | None]] = [(-1, None)]
    depth = [0]
    queue = deque([start])
    hit: tuple[int, ModelViolation] | None = None
    first_terminal = None
    while queue and hit is None:
        state = queue.popleft()
        sid = index[state]
        end = model.is_terminal(state)
        if end is True:
            report.terminal += 1
            first_terminal = sid if first_terminal is None else first_terminal
            continue
        if isinstance(end, ModelViolation):
            hit = (sid, end)
            break
        for action in model.actions(state):
            nxt, bad = model.apply(state, action)
            report.generated += 1
            if nxt in index:
                if bad is None:
                    continue
            else:
                index[nxt] = len(parent)
                parent.append((sid, action))
                depth.append(depth[sid] + 1)
                report.depth = max(report.depth, depth[-1])
                report.max_step = max(report.max_step, nxt[0])
                queue.append(nxt)
                if progress is not None and not len(parent) & 4095:
                    progress(len(parent))
            if bad is not None:
                hit = (index[nxt], bad)
                if parent[index[nxt]][0] != sid:  # reached before by another path: record this one
                    index[nxt] = len(parent)
                    parent.append((sid, action))
                    depth.append(depth[sid] + 1)
                    hit = (len(parent) - 1, bad)
                break
            if len(parent) > max_states:
                report.verdict = "incomplete"
                queue.clear()
                break
    report.distinct = len(index)
    report.seconds = time.perf_counter() - t0
    if first_terminal is not None:
        report.witness = _path_to(parent, first_terminal)
    if hit is not None:
        sid, bad = hit
        report.verdict = bad.kind if bad.kind in EXIT_CODES else "safety"
        report.violation = bad
        report.path = _path_to(parent, sid)
    report.peak_memory = get_peak_memory_bytes()
    return report


def _path_to(parent: list[tuple[int, tuple | None]], sid: int) -> list[tuple]:
    path = []
    while parent[sid][0] >= 0:
        path.append(parent[sid][1])
        sid = parent[sid][0]
    return path[::-1]


def replay_path(model: CCPModel, path: list[tuple], violation: ModelViolation | None = None
                ) -> list[tuple[str, int, dict]]:
    """R1706: the events of one path (a counterexample) in the chapter 11 vocabulary."""
    events: list[tuple[str, int, dict]] = []
    model.rec = lambda topic, step, record: events.append((topic, step, record))
    model._ids = {}
    try:
        state = model.initial()
        framed = -1
        for action in path:
            if state[1] == 0 and state[0] > framed:
                framed = state[0]
                events.append(("keyframe", framed, model.keyframe(state)))
            state, _ = model.apply(state, action)
        if state[1] == 0 and state[0] > framed:
            events.append(("keyframe", state[0], model.keyframe(state)))
    finally:
        model.rec = None
    # R1710: each message's deliver_at is the step its last copy arrived on this path (a copy still in
    # flight at the path's end could arrive as late as its send step + D)
    arrived: dict[int, int] = {}
    for topic, step, record in events:
        if topic == "message_delivered":
            arrived[record["id"]] = max(step, arrived.get(record["id"], step))
    for topic, step, record in events:
        if topic == "message_sent" and record.get("deliver_at") is None:
            record["deliver_at"] = arrived.get(record["id"], step + model.max_delay)
    # R1711: a violation of safety, consistency or timing stops the run before it could terminate
    verdict = {"deadlock": "deadlock"}.get(violation.kind if violation else "",
                                           "finished" if violation is None else "did_not_terminate")
    c = model.thaw(state)
    agents = [{"id": a.id, "cost": a.finish_step, "state": model._global_state(a), "objects": list(a.tasks)}
              for a in c["agents"]]
    delivered_at = [step for topic, step, r in events if topic == "object" and r.get("event") == "delivered"]
    delivered = sum(1 for o in state[5] if o[3])
    summary = {"verdict": verdict, "terminated": verdict == "finished", "protocol": model.protocol_name,
               "steps": state[0], "budget": model.budget, "objects": len(model.objects),
               "delivered": delivered, "agents": agents,
               "makespan": max(delivered_at, default=0) if delivered == len(model.objects) else None,
               "messages": {"sent": sum(1 for e in events if e[0] == "message_sent"),
                            "delivered": sum(1 for e in events if e[0] == "message_delivered")}}
    if violation is not None:
        summary["detail"] = {"kind": violation.kind, "message": violation.message, "agents": list(violation.agents)}
    events.append(("summary", state[0], summary))
    return events


def get_path_json(path: list[tuple]) -> list:
    """R1712: a path's actions as JSON (tuples become arrays)."""
    def conv(v):
        return [conv(x) for x in v] if isinstance(v, (tuple, list)) else v
    return [conv(a) for a in path]


def parse_path_json(data: object, source: str | None = None) -> list[tuple]:
    """R1712: the actions of a path read back from JSON (arrays become tuples)."""
    def conv(v):
        return tuple(conv(x) for x in v) if isinstance(v, list) else v
    if not isinstance(data, list) or not all(isinstance(a, list) and a and isinstance(a[0], str) for a in data):
        raise InputError("must be an array of actions, each an array starting with its kind", source=source,
                         field="run_config.path")
    return [conv(a) for a in data]


def recheck_path(model: CCPModel, path: list[tuple]) -> tuple[list[tuple[str, int, dict]] | None, ModelViolation | None,
                                                              str | None]:
    """R1713: replay ``path`` through the model, each action checked to be enabled; its events and violation.

    Returns ``(events, violation, problem)``; ``problem`` names the first action that is not enabled.
    """
    state = model.initial()
    bad = None
    for k, action in enumerate(path):
        if bad is not None:
            return None, None, f"action {k} follows the violation at action {k - 1}"
        if action not in model.actions(state):
            return None, None, f"action {k} {get_path_json([action])[0]} is not enabled in its state"
        state, bad = model.apply(state, action)
    if bad is None:
        end = model.is_terminal(state)
        bad = end if isinstance(end, ModelViolation) else None
    return replay_path(model, path, bad), bad, None
