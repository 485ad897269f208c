"""Optimal-OST (paper §2.1) by depth-first branch and bound (SPEC.md R1530-R1535).

The search space is every object order combined with every agent combination for each object;
decoding is R1511 (start = max over the chosen agents of C_pj). Pruning: the R1540 bound of the
remaining objects, transpositions (R1532) and interchangeable agents (R1533).

>>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent, compute_schedule
>>> p = Problem.build(
...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
... )
>>> r = compute_optimal_schedule(p)
>>> r.makespan, r.proven, r.makespan <= compute_schedule(p).makespan
(12, True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

from ...spec.coordination import Problem, Schedule, compute_schedule
from ...spec.errors import InputError
from .decode import compute_explicit_schedule

__all__ = ["OptimalResult", "compute_optimal_schedule", "OPTIMAL_LIMITS"]

#: R1535: the largest problems Optimal-OST accepts, and the default node budget.
OPTIMAL_LIMITS = {"objects": 10, "agents": 8, "nodes": 2_000_000}


@dataclass(frozen=True)
class OptimalResult:
    """R1534: the best schedule found, whether it is proven optimal, and the nodes expanded."""

    schedule: Schedule
    makespan: int
    proven: bool
    nodes: int


def _cheb(a, b) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def compute_optimal_schedule(problem: Problem, max_nodes: int | None = None) -> OptimalResult:
    """R1530-R1535: the schedule with the smallest makespan over every order and every agent combination."""
    m, n = len(problem.objects), len(problem.agents)
    if m > OPTIMAL_LIMITS["objects"] or n > OPTIMAL_LIMITS["agents"]:
        raise InputError(f"Optimal-OST takes at most {OPTIMAL_LIMITS['objects']} objects and "
                         f"{OPTIMAL_LIMITS['agents']} agents, got M={m}, N={n}", field="objects")
    budget = OPTIMAL_LIMITS["nodes"] if max_nodes is None else max_nodes
    objs = problem.objects
    need = [o.agents_needed for o in objs]
    lloc = [o.location for o in objs]
    dloc = [o.destination for o in objs]
    carry = [_cheb(o.location, o.destination) for o in objs]
    agent_ids = [a.id for a in problem.agents]
    index_of = {a: j for j, a in enumerate(agent_ids)}
    obj_index = {o.id: i for i, o in enumerate(objs)}
    # R1531: the incumbent starts as CCP's schedule (an order with explicit agent sets).
    ccp = compute_schedule(problem)
    best = [ccp.makespan, [(obj_index[a.object], tuple(index_of[j] for j in a.agents)) for a in ccp.assignments]]
    # Positions an agent can occupy (start cells and destinations), as indices of distinct cells.
    cells = sorted(set([a.location for a in problem.agents] + dloc))
    cell_index = {c: k for k, c in enumerate(cells)}
    start_pos = tuple(cell_index[a.location] for a in problem.agents)
    dest_pos = [cell_index[c] for c in dloc]
    dist = [[_cheb(c, lloc[i]) for i in range(m)] for c in cells]  # dist[pos][i] = dist(pos, l_i)
    d2l = [dist[dest_pos[k]] for k in range(m)]
    conflict = [[need[a] + need[b] > n for b in range(m)] for a in range(m)]
    combos = {k: list(combinations(range(n), k)) for k in sorted(set(need))}
    visited: set = set()
    nodes = [0]
    path: list[tuple[int, tuple[int, ...]]] = []
    agents_range = range(n)

    def bound(rest: list[int], ca: tuple, loc: tuple) -> int:
        """R1540-R1542 for the remaining objects, inlined for speed."""
        lb = max(ca)
        work = sum(ca)
        thr = {}
        rows = [dist[p] for p in loc]
        for i in rest:
            c = sorted([ca[j] + rows[j][i] for j in agents_range])
            t = c[need[i] - 1]
            thr[i] = t
            if t + carry[i] > lb:
                lb = t + carry[i]
            r = min([row[i] for row in rows])
            for k in rest:
                if k != i and d2l[k][i] < r:
                    r = d2l[k][i]
            work += need[i] * (r + carry[i])
        w = -((-work) // n)
        if w > lb:
            lb = w
        for x in range(len(rest)):
            a = rest[x]
            for y in range(x + 1, len(rest)):
                b = rest[y]
                if conflict[a][b]:
                    ab = max(thr[a] + carry[a] + d2l[a][b], thr[b]) + carry[b]
                    ba = max(thr[b] + carry[b] + d2l[b][a], thr[a]) + carry[a]
                    v = ab if ab < ba else ba
                    if v > lb:
                        lb = v
        return lb

    def search(rest: list[int], ca: tuple, loc: tuple) -> bool:
        """Explore below this state; False when the node budget ran out."""
        if not rest:
            value = max(ca)
            if value < best[0]:
                best[0], best[1] = value, list(path)
            return True
        key = (tuple(rest), tuple(sorted(zip(ca, loc))))
        if key in visited:  # R1532: the value of a state depends on the state only
            return True
        visited.add(key)
        if bound(rest, ca, loc) >= best[0]:
            return True
        nodes[0] += 1
        if nodes[0] > budget:
            return False
        # R1533: agents in identical states are interchangeable; keep each class's smallest ids.
        prev_same = [-1] * n
        for j in agents_range:
            for q in range(j - 1, -1, -1):
                if ca[q] == ca[j] and loc[q] == loc[j]:
                    prev_same[j] = q
                    break
        children = []
        for i in rest:
            cr = carry[i]
            c = [ca[j] + dist[loc[j]][i] for j in agents_range]
            for combo in combos[need[i]]:
                ok = True
                for j in combo:
                    q = prev_same[j]
                    if q >= 0 and q not in combo:
                        ok = False
                        break
                if not ok:
                    continue
                finish = max([c[j] for j in combo]) + cr
                if finish >= best[0]:
                    continue
                children.append((finish, i, combo))
        children.sort()
        for finish, i, combo in children:
            if finish >= best[0]:
                break
            nca, nloc = list(ca), list(loc)
            for j in combo:
                nca[j], nloc[j] = finish, dest_pos[i]
            path.append((i, combo))
            ok = search([k for k in rest if k != i], tuple(nca), tuple(nloc))
            path.pop()
            if not ok:
                return False
        return True

    proven = search(list(range(m)), tuple(a.cost for a in problem.agents), start_pos)
    steps = [(objs[i].id, [agent_ids[j] for j in combo]) for i, combo in best[1]]
    schedule = compute_explicit_schedule(problem, steps)
    if schedule.makespan != best[0]:  # pragma: no cover - a broken invariant of this module
        from ...spec.errors import InterpreterBug

        raise InterpreterBug("Optimal-OST path does not decode to its makespan")
    return OptimalResult(schedule, schedule.makespan, proven, nodes[0])
