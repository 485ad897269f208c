"""Provable lower bounds on the makespan (SPEC.md R1540-R1546).

>>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent, compute_schedule
>>> p = Problem.build(
...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
... )
>>> compute_problem_lower_bound(p) <= compute_schedule(p).makespan
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...spec.coordination import Problem, ProblemAgent, ProblemObject
from ...spec.scenario import Scenario
from ...spec.termination import get_coordination_start

__all__ = [
    "LowerBound",
    "compute_state_lower_bound",
    "compute_problem_lower_bound",
    "compute_problem_lower_bound_parts",
    "get_ccp_problem",
    "compute_scenario_lower_bound",
    "compute_any_protocol_lower_bound",
    "compute_coverage_bound",
]


@dataclass(frozen=True)
class LowerBound:
    """R1540: a lower bound and the value of each of its parts (the bound is their maximum)."""

    value: int
    parts: dict


def _ceil_div(a: int, b: int) -> int:
    return -((-a) // b)


def _chebyshev(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """R103 for every pair: the matrix of Chebyshev distances from the cells ``a`` to the cells ``b``."""
    return np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)


def compute_state_lower_bound(objects, ca, locs) -> dict:
    """R1540-R1542: the parts of the bound for unscheduled ``objects`` (ProblemObjects) and agent states."""
    n = len(ca)
    parts = {"agents": max(ca)}
    if not objects:
        parts.update(objects=0, pairs=0, work=parts["agents"])
        return parts
    cost = np.asarray(ca, dtype=np.int64)
    where = np.asarray(locs, dtype=np.int64).reshape(n, 2)
    loc = np.array([o.location for o in objects], dtype=np.int64)
    dest = np.array([o.destination for o in objects], dtype=np.int64)
    need = np.array([o.agents_needed for o in objects], dtype=np.int64)
    # R1541: the n_i-th smallest C_ij (the earliest start of object i) and its carry
    reach = np.sort(cost[None, :] + _chebyshev(loc, where), axis=1)
    thresholds = reach[np.arange(len(objects)), need - 1]
    carries = np.abs(loc - dest).max(axis=1)
    done = thresholds + carries
    parts["objects"] = int(done.max())
    # R1541: two objects that cannot be carried at once (n_a + n_b > N): one waits for the other
    dest_to_loc = _chebyshev(dest, loc)
    after = np.maximum(done[:, None] + dest_to_loc, thresholds[None, :]) + carries[None, :]
    first = np.minimum(after, after.T)  # [a, b]: the better of a-then-b and b-then-a
    clash = (need[:, None] + need[None, :] > n) & np.triu(np.ones((len(objects),) * 2, dtype=bool), 1)
    parts["pairs"] = int(first[clash].max()) if clash.any() else 0
    # R1542: the work: every object's n_i carriers must come from an agent or another destination
    np.fill_diagonal(dest_to_loc, np.iinfo(np.int64).max)  # another object's destination (used above)
    r = np.minimum(_chebyshev(where, loc).min(axis=0), dest_to_loc.min(axis=0))
    work = int(cost.sum()) + int((need * (r + carries)).sum())
    parts["work"] = _ceil_div(work, n)
    return parts


def compute_problem_lower_bound_parts(problem: Problem) -> LowerBound:
    """R1540-R1542: the bound on every schedule of ``problem`` (any order, any agent sets), with its parts."""
    parts = compute_state_lower_bound(list(problem.objects), [a.cost for a in problem.agents],
                                      [a.location for a in problem.agents])
    return LowerBound(max(parts.values()), parts)


def compute_problem_lower_bound(problem: Problem) -> int:
    """R1540-R1542: a makespan no schedule of ``problem`` under the coordination cost model can beat."""
    return compute_problem_lower_bound_parts(problem).value


def get_ccp_problem(scenario: Scenario) -> Problem:
    """R1543: the coordination problem CCP solves: agent j at its sweep's end with CA_j = S + M * latency."""
    s = get_coordination_start(scenario)
    ca0 = s + len(scenario.objects) * scenario.latency
    agents = []
    for j in range(scenario.agents):
        path = scenario.sweep_paths[j]
        agents.append(ProblemAgent(j, path[-1] if path else scenario.base, ca0))
    objects = [ProblemObject(o.id, o.location, o.destination, o.agents_needed) for o in scenario.objects]
    return Problem.build(objects, agents, scenario.moves)


def compute_scenario_lower_bound(scenario: Scenario) -> LowerBound:
    """R1544: a bound on every search-then-coordinate run (CCP with any schedule of its problem)."""
    return compute_problem_lower_bound_parts(get_ccp_problem(scenario))


def compute_coverage_bound(scenario: Scenario) -> int:
    """R1546: steps needed before every cell of the area has been within sensor range of some agent."""
    w, h, r, n = scenario.area.width, scenario.area.height, scenario.sensor_range, scenario.agents
    bx, by = scenario.base
    far = max(bx, w - 1 - bx, by, h - 1 - by)
    per_step = n * (4 * r + 1)
    first = min((2 * r + 1) ** 2, w * h)
    return max(far - r, _ceil_div(max(w * h - first, 0), per_step), 0)


def compute_any_protocol_lower_bound(scenario: Scenario) -> LowerBound:
    """R1545-R1546: a bound on every run of every protocol (agents start at the base at step 0)."""
    objects = [ProblemObject(o.id, o.location, o.destination, o.agents_needed) for o in scenario.objects]
    parts = compute_state_lower_bound(objects, [0] * scenario.agents, [scenario.base] * scenario.agents)
    parts["coverage"] = compute_coverage_bound(scenario)
    return LowerBound(max(parts.values()), parts)
