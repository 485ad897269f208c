"""The coordination algorithm of paper section 3.1 as pure functions (SPEC.md chapter 7).

Written for clarity, not speed: ``ostlab.refimpl.fast.coord`` computes the same schedule quickly
and is tested against :func:`compute_schedule`.

>>> p = Problem.build(
...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
... )
>>> [(a.object, a.agents, a.start, a.finish) for a in compute_schedule(p).assignments]
[(1, (0,), 1, 4), (0, (0, 1), 8, 12)]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable

from .errors import InputError
from .jsontext import get_json_text
from .validate import check_cell, check_int, check_list, check_object
from .world import Cell, get_distance

__all__ = [
    "ProblemObject",
    "ProblemAgent",
    "Problem",
    "Assignment",
    "Schedule",
    "CoordinationState",
    "get_reach_cost",
    "compute_selection",
    "compute_threshold",
    "compute_opt",
    "compute_assigned_agents",
    "process_assignment",
    "compute_schedule",
    "parse_problem",
    "problem_to_json",
    "schedule_to_json",
    "PROBLEM_LIMITS",
]

#: R711: size limits for a coordination problem read from a file.
PROBLEM_LIMITS = {"objects": 100_000, "agents": 10_000, "coordinate": 10**9, "cost": 10**12}


@dataclass(frozen=True, slots=True)
class ProblemObject:
    """R701: an object o_i = (l_i, d_i, n_i) with its id."""

    id: int
    location: Cell
    destination: Cell
    agents_needed: int


@dataclass(frozen=True, slots=True)
class ProblemAgent:
    """R701: an agent with its location loc_j and accumulated cost CA_j."""

    id: int
    location: Cell
    cost: int


@dataclass(frozen=True)
class Problem:
    """R701: a coordination problem: objects and agents, each sorted by id."""

    objects: tuple[ProblemObject, ...]
    agents: tuple[ProblemAgent, ...]
    moves: int = 8  # R106: the world's metric (distances are steps)

    @classmethod
    def build(cls, objects: Iterable[ProblemObject], agents: Iterable[ProblemAgent], moves: int = 8) -> "Problem":
        return cls(tuple(sorted(objects, key=lambda o: o.id)), tuple(sorted(agents, key=lambda a: a.id)), moves)


@dataclass(frozen=True, slots=True)
class Assignment:
    """R705: one scheduled object: its agents (ascending), start M_p and finish M_p + dist(l_p, d_p)."""

    object: int
    agents: tuple[int, ...]
    start: int
    finish: int


@dataclass(frozen=True)
class Schedule:
    """R706: the assignments in the order the algorithm fixed them, and the makespan max_j CA_j."""

    assignments: tuple[Assignment, ...]
    makespan: int
    costs: tuple[tuple[int, int], ...] = ()  # (agent id, final CA_j)


@dataclass
class CoordinationState:
    """R702: one replica of the coordination state: unscheduled objects, CA_j and loc_j for all j."""

    objects: dict[int, ProblemObject]
    cost: dict[int, int]
    location: dict[int, Cell]
    unscheduled: list[int] = field(default_factory=list)  # ascending object ids
    assignments: list[Assignment] = field(default_factory=list)
    moves: int = 8  # R106: the world's metric

    @classmethod
    def from_problem(cls, problem: Problem) -> "CoordinationState":
        return cls(
            objects={o.id: o for o in problem.objects},
            cost={a.id: a.cost for a in problem.agents},
            location={a.id: a.location for a in problem.agents},
            unscheduled=sorted(o.id for o in problem.objects),
            moves=problem.moves,
        )

    @property
    def agent_ids(self) -> list[int]:
        return sorted(self.cost)


def get_reach_cost(state: CoordinationState, object_id: int, agent_id: int) -> int:
    """R703: C_ij = CA_j + dist(loc_j, l_i), the time at which agent j could be at object i."""
    return state.cost[agent_id] + get_distance(state.location[agent_id], state.objects[object_id].location, state.moves)


def compute_selection(state: CoordinationState, agent_id: int) -> int | None:
    """R704 (step 1): agent j selects the unscheduled object with the smallest (C_ij, i)."""
    best = None
    for i in state.unscheduled:
        key = (get_reach_cost(state, i, agent_id), i)
        if best is None or key < best:
            best = key
    return None if best is None else best[1]


def _ranked_agents(state: CoordinationState, object_id: int) -> list[tuple[int, int]]:
    return sorted((get_reach_cost(state, object_id, j), j) for j in state.cost)


def compute_threshold(state: CoordinationState, object_id: int) -> int:
    """R704 (step 2): M_i, the n_i-th smallest C_ij over all agents j."""
    need = state.objects[object_id].agents_needed
    return _ranked_agents(state, object_id)[need - 1][0]


def compute_opt(state: CoordinationState, selections: Iterable[int]) -> int:
    """R704 (step 2): Opt, the selected object with the smallest (M_i, i)."""
    candidates = sorted(set(selections))
    if not candidates:
        raise ValueError("compute_opt needs at least one selected object")
    return min(candidates, key=lambda i: (compute_threshold(state, i), i))


def compute_assigned_agents(state: CoordinationState, object_id: int) -> tuple[int, ...]:
    """R705 (step 3): the n_p agents with the smallest (C_pj, j), listed in ascending id."""
    need = state.objects[object_id].agents_needed
    return tuple(sorted(j for _, j in _ranked_agents(state, object_id)[:need]))


def process_assignment(state: CoordinationState, object_id: int) -> Assignment:
    """R705 (step 3): schedule Opt; each assigned agent sets CA_j = M_p + dist(l_p, d_p), loc_j = d_p."""
    obj = state.objects[object_id]
    start = compute_threshold(state, object_id)
    finish = start + get_distance(obj.location, obj.destination, state.moves)
    agents = compute_assigned_agents(state, object_id)
    for j in agents:
        state.cost[j] = finish
        state.location[j] = obj.destination
    state.unscheduled.remove(object_id)
    a = Assignment(object_id, agents, start, finish)
    state.assignments.append(a)
    return a


def compute_schedule(problem: Problem) -> Schedule:
    """R704-R706: repeat select / Opt / assign until every object is scheduled (paper 3.1)."""
    state = CoordinationState.from_problem(problem)
    while state.unscheduled:
        selections = [compute_selection(state, j) for j in state.agent_ids]
        process_assignment(state, compute_opt(state, [s for s in selections if s is not None]))
    costs = tuple((j, state.cost[j]) for j in state.agent_ids)
    return Schedule(tuple(state.assignments), max(c for _, c in costs), costs)


def parse_problem(data: Any, source: str | None = None) -> Problem:
    """R711: validate a decoded coordination problem (the ``ostlab schedule`` input shape)."""
    try:
        return _parse_problem(data)
    except InputError as err:
        raise err.with_source(source) if source else err


def _parse_problem(data: Any) -> Problem:
    root = check_object(data, (), ("objects", "agents"), ("moves",))
    moves = root.get("moves", 8)
    if type(moves) is not int or moves not in (8, 4):
        raise InputError(f"must be 8 or 4, got {get_json_text(moves)} (R713)", field="moves")
    lim = PROBLEM_LIMITS
    raw_agents = check_list(root["agents"], ("agents",), max_length=lim["agents"])
    if not raw_agents:
        raise InputError("must list at least one agent", field="agents")
    agents, seen_agents = [], {}
    for k, a in enumerate(raw_agents):
        p = ("agents", k)
        a = check_object(a, p, ("id", "location", "cost"))
        aid = check_int(a["id"], p + ("id",), minimum=0)
        if aid in seen_agents:
            raise InputError(f"id {aid} repeats agents[{seen_agents[aid]}]", field=f"agents[{k}].id")
        seen_agents[aid] = k
        loc = check_cell(a["location"], p + ("location",))
        for c, v in enumerate(loc):
            check_int(v, p + ("location", c), maximum=lim["coordinate"])
        agents.append(ProblemAgent(aid, loc, check_int(a["cost"], p + ("cost",), minimum=0, maximum=lim["cost"])))
    raw_objects = check_list(root["objects"], ("objects",), max_length=lim["objects"])
    objects, seen_ids, seen_keys = [], {}, {}
    n = len(agents)
    for k, o in enumerate(raw_objects):
        p = ("objects", k)
        o = check_object(o, p, ("id", "location", "destination", "agents_needed"))
        oid = check_int(o["id"], p + ("id",), minimum=0)
        if oid in seen_ids:
            raise InputError(f"id {oid} repeats objects[{seen_ids[oid]}]", field=f"objects[{k}].id")
        seen_ids[oid] = k
        loc = check_cell(o["location"], p + ("location",))
        dst = check_cell(o["destination"], p + ("destination",))
        for name, cell in (("location", loc), ("destination", dst)):
            for c, v in enumerate(cell):
                check_int(v, p + (name, c), maximum=lim["coordinate"])
        need = check_int(o["agents_needed"], p + ("agents_needed",), minimum=1)
        if need > n:
            raise InputError(f"needs {need} agents but the problem has only {n} (R204)",
                             field=f"objects[{k}].agents_needed")
        key = (loc, dst, need)
        if key in seen_keys:
            raise InputError(f"duplicates objects[{seen_keys[key]}] (same attributes, R301)", field=f"objects[{k}]")
        seen_keys[key] = k
        objects.append(ProblemObject(oid, loc, dst, need))
    return Problem.build(objects, agents, moves)


def problem_to_json(problem: Problem) -> dict:
    """R711, R713: the JSON form of a problem (``moves`` only when it is not the default 8)."""
    out = {
        "objects": [
            {"id": o.id, "location": list(o.location), "destination": list(o.destination),
             "agents_needed": o.agents_needed}
            for o in problem.objects
        ],
        "agents": [{"id": a.id, "location": list(a.location), "cost": a.cost} for a in problem.agents],
    }
    if problem.moves != 8:
        out["moves"] = problem.moves
    return out


def schedule_to_json(schedule: Schedule) -> dict:
    """R712: the ``ostlab schedule`` output shape."""
    return {
        "schedule": [
            {"object": a.object, "agents": list(a.agents), "start": a.start, "finish": a.finish}
            for a in schedule.assignments
        ],
        "makespan": schedule.makespan,
    }
