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

from ...spec.coordination import Problem, ProblemAgent, ProblemObject
from ...spec.scenario import Scenario
from ...spec.termination import get_coordination_start
from ...spec.world import get_distance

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


def compute_state_lower_bound(objects, ca, locs) -> dict:
    """R1540-R1542: the parts of the bound for unscheduled ``objects`` (ProblemObjects) and agent states."""
    n = len(ca)
    parts = {"agents": max(ca)}
    if not objects:
        parts.update(objects=0, pairs=0, work=parts["agents"])
        return parts
    thresholds, carries = [], []
    best_single = 0
    for o in objects:
        c = sorted(ca[j] + get_distance(locs[j], o.location) for j in range(n))
        m_i = c[o.agents_needed - 1]
        carry = get_distance(o.location, o.destination)
        thresholds.append(m_i)
        carries.append(carry)
        best_single = max(best_single, m_i + carry)
    parts["objects"] = best_single
    best_pair = 0
    for a in range(len(objects)):
        oa = objects[a]
        for b in range(a + 1, len(objects)):
            ob = objects[b]
            if oa.agents_needed + ob.agents_needed <= n:
                continue
            a_first = max(thresholds[a] + carries[a] + get_distance(oa.destination, ob.location), thresholds[b]) + carries[b]
            b_first = max(thresholds[b] + carries[b] + get_distance(ob.destination, oa.location), thresholds[a]) + carries[a]
            best_pair = max(best_pair, min(a_first, b_first))
    parts["pairs"] = best_pair
    work = sum(ca)
    for k, o in enumerate(objects):
        r = min(get_distance(loc, o.location) for loc in locs)
        for q, other in enumerate(objects):
            if q != k:
                r = min(r, get_distance(other.destination, o.location))
        work += o.agents_needed * (r + carries[k])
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
    return Problem.build(objects, agents)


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
