"""The corpus's world-option vectors (CONFORMANCE.md R1834-R1835): the movement metric, the start
cell and the sweep direction (SPEC.md R105-R109, R221-R223, R713) at every level.

Without them an implementation that ignores ``moves``, ``start`` or ``sweep`` passes every other
vector (each of those scenarios has the defaults).  ``build_corpus`` (``vectors.py``) appends what
this module returns under ids of their own (``*/world-NNN-*``), so no other vector changes.
"""

from __future__ import annotations

from ..spec.coordination import Problem, ProblemAgent, ProblemObject, compute_schedule, problem_to_json, schedule_to_json
from .vectors_coverage import build_named_vectors

__all__ = ["WORLD_PROBLEMS", "WORLD_RUNS", "WORLD_AGENTS", "build_world_vectors"]

#: R713, R1835: 4-connected problems whose schedule differs from the 8-connected one;
#: (name, description, objects (id, location, destination, n), agents (id, location, cost)).
WORLD_PROBLEMS = [
    ("moves4-selection", "4-connected moves: the Manhattan reach cost selects object 1 first, where Chebyshev "
     "distance would select object 0 (R106, R704)",
     [(0, (3, 3), (3, 5), 1), (1, (4, 0), (4, 2), 1)], [(0, (0, 0), 0)]),
    ("moves4-threshold-and-carry", "4-connected moves: M_i, the agents assigned and every finish are "
     "Manhattan distances (R106, R704, R705)",
     [(0, (2, 2), (6, 6), 2), (1, (5, 1), (1, 4), 1), (2, (0, 6), (6, 0), 1)],
     [(0, (0, 0), 0), (1, (6, 3), 2), (2, (3, 6), 0)]),
]

#: R1835: run vectors: (name, description, protocol, protocol options, scenario arguments, keyframe interval).
WORLD_RUNS: list[tuple[str, str, str, dict, dict, int]] = [
    ("moves4-ccp", "CCP with 4-connected moves: x first, then y (R107); costs and arrivals in Manhattan "
     "distance", "ccp", {}, dict(n=3, m=5, seed=1, nmax=2, w=10, h=8, moves=4), 10),
    ("start-subarea-ccp", "CCP with every agent starting at its sweep's first waypoint (R221): no walk from "
     "the base, so T_j is the sweep alone", "ccp", {}, dict(n=4, m=5, seed=2, nmax=2, w=12, h=8,
                                                            start="subarea"), 10),
    ("sweep-short-ccp", "CCP with lanes along the subareas' shorter side (R222), 8 x 6 subareas",
     "ccp", {}, dict(n=2, m=5, seed=3, nmax=2, w=16, h=6, sweep="short"), 10),
    ("all-options-hcp", "HCP (priority) with 4-connected moves, subarea starts and short sweeps: the partner "
     "ranking is Manhattan (R1323)", "hcp", {"deadlock": "priority"},
     dict(n=3, m=5, seed=8, nmax=3, w=10, h=8, moves=4, start="subarea", sweep="short"), 20),
    ("moves4-hcp-timeout", "HCP (timeout) with 4-connected moves: the default timeout counts Manhattan "
     "distance (R1332)", "hcp", {"deadlock": "timeout"}, dict(n=3, m=5, seed=13, nmax=3, w=10, h=8, moves=4), 25),
    ("moves4-subarea-batch", "ccp-batch (batch size 2) with 4-connected moves and subarea starts: CA_j = T_j "
     "before the first batch is the sweep's Manhattan length (R1422)", "ccp-batch", {"batch_size": 2},
     dict(n=3, m=5, seed=1, nmax=2, w=10, h=8, moves=4, start="subarea"), 20),
    ("moves4-short-coordinator", "ccp-coordinator with 4-connected moves and short sweeps", "ccp-coordinator",
     {}, dict(n=3, m=4, seed=1, nmax=2, w=12, h=8, moves=4, sweep="short"), 20),
]

#: R1834-R1835: agent vectors: (name, description, protocol, protocol options, scenario arguments, played).
WORLD_AGENTS: list[tuple[str, str, str, dict, dict, list[int]]] = [
    ("moves4-ccp", "CCP with 4-connected moves; the implementation plays agent 1", "ccp", {},
     dict(n=3, m=5, seed=1, nmax=2, w=10, h=8, moves=4), [1]),
    ("subarea-short-ccp", "CCP with subarea starts and short sweeps; the implementation plays agents 0 and 2",
     "ccp", {}, dict(n=3, m=5, seed=4, nmax=2, w=15, h=6, start="subarea", sweep="short"), [0, 2]),
    ("moves4-subarea-batch", "ccp-batch (batch size 2) with 4-connected moves and subarea starts; the "
     "implementation plays agent 0, whose CA_j = T_j are Manhattan sweep lengths (R1422)", "ccp-batch",
     {"batch_size": 2}, dict(n=3, m=5, seed=1, nmax=2, w=10, h=8, moves=4, start="subarea"), [0]),
    ("moves4-short-coordinator", "ccp-coordinator with 4-connected moves and short sweeps; the implementation "
     "plays the coordinator", "ccp-coordinator", {}, dict(n=3, m=4, seed=1, nmax=2, w=12, h=8, moves=4,
                                                           sweep="short"), [0]),
    # hcpagent (CONFORMANCE R1828, R1856): HCP agents in a non-default world.
    ("hcp-all-options", "HCP (priority) with 4-connected moves, subarea starts and short sweeps; the "
     "implementation plays agents 0 and 1, which request, offer and are accepted (partner ranking in "
     "Manhattan distance, R1323)", "hcp", {"deadlock": "priority"},
     dict(n=3, m=5, seed=8, nmax=3, w=10, h=8, moves=4, start="subarea", sweep="short"), [0, 1]),
    ("hcp-moves4-timeout", "HCP (timeout) with 4-connected moves: the default timeout 2 x D + 4 x latency with "
     "D the Manhattan diameter (R110, R1828); the implementation plays agents 0 and 2, whose requests time out",
     "hcp", {"deadlock": "timeout"}, dict(n=3, m=5, seed=13, nmax=3, w=10, h=8, moves=4), [0, 2]),
]


def _problem(objects: list[tuple], agents: list[tuple]) -> Problem:
    return Problem.build([ProblemObject(i, tuple(l), tuple(d), n) for i, l, d, n in objects],
                         [ProblemAgent(j, tuple(l), c) for j, l, c in agents], moves=4)


def build_world_vectors(levels: tuple[str, ...]) -> tuple[list[dict], dict[str, bytes]]:
    """R1835: (vectors, blobs) of the world options, for the levels asked."""
    vectors: list[dict] = []
    if "schedule" in levels:
        for k, (name, desc, objs, agents) in enumerate(WORLD_PROBLEMS, start=1):
            problem = _problem(objs, agents)
            vectors.append({"id": f"schedule/world-{k:03d}-{name}", "level": "schedule", "kind": "positive",
                            "description": desc, "rules": ["R713", "R1811", "R1835"],
                            "request": {"type": "schedule", "problem": problem_to_json(problem)},
                            "expect": {"reply": "schedule_ok", **schedule_to_json(compute_schedule(problem))}})
        vectors.append({"id": "negative/schedule-world-001-moves-not-4-or-8", "level": "schedule",
                        "kind": "negative", "description": "a problem's moves is 8 or 4, never 6 (R713)",
                        "rules": ["R713", "R1812", "R1835"],
                        "request": {"type": "schedule", "problem": dict(problem_to_json(_problem(*WORLD_PROBLEMS[0][2:])),
                                                                        moves=6)},
                        "expect": {"error": "bad_input"}})
    more, blobs = build_named_vectors(levels, "world", WORLD_RUNS, WORLD_AGENTS, ["R1813", "R1814", "R1835"],
                                      ["R1820", "R1827", "R1834", "R1835"])
    return vectors + more, blobs
