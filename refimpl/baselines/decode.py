"""The coordination cost model applied to a given object order (SPEC.md R1510-R1512).

>>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent, compute_schedule
>>> p = Problem.build(
...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
... )
>>> [(a.object, a.agents, a.start, a.finish) for a in compute_order_schedule(p, [0, 1]).assignments]
[(0, (0, 1), 5, 9), (1, (0,), 17, 20)]
>>> compute_order_makespan(p, [1, 0]) == compute_schedule(p).makespan
True
"""

from __future__ import annotations

from typing import Iterable, Sequence

from ...spec.coordination import Assignment, Problem, Schedule
from ...spec.errors import InputError

__all__ = ["compute_order_schedule", "compute_order_makespan", "compute_explicit_schedule", "check_order",
           "make_makespan_decoder"]


def check_order(problem: Problem, order: Sequence[int]) -> None:
    """R1510: an order lists every object id of the problem exactly once."""
    ids = sorted(o.id for o in problem.objects)
    if sorted(order) != ids:
        raise InputError("must list every object id exactly once", field="order")


def _decode(problem: Problem, order: Sequence[int], keep: bool):
    by_id = {o.id: o for o in problem.objects}
    agent_ids = [a.id for a in problem.agents]
    n = len(agent_ids)
    ca = [a.cost for a in problem.agents]
    xs = [a.location[0] for a in problem.agents]
    ys = [a.location[1] for a in problem.agents]
    out = []
    for oid in order:
        o = by_id[oid]
        lx, ly = o.location
        c = [ca[j] + max(abs(xs[j] - lx), abs(ys[j] - ly)) for j in range(n)]
        top = sorted(range(n), key=c.__getitem__)[: o.agents_needed]  # stable: ties go to the smaller id
        start = c[top[-1]]
        finish = start + max(abs(lx - o.destination[0]), abs(ly - o.destination[1]))
        dx, dy = o.destination
        for j in top:
            ca[j], xs[j], ys[j] = finish, dx, dy
        if keep:
            out.append(Assignment(oid, tuple(agent_ids[j] for j in sorted(top)), start, finish))
    return out, ca, agent_ids


def compute_order_schedule(problem: Problem, order: Sequence[int]) -> Schedule:
    """R1510: schedule the objects in ``order``, each on its n_p agents with the smallest (C_pj, j)."""
    check_order(problem, order)
    out, ca, agent_ids = _decode(problem, order, True)
    costs = tuple(zip(agent_ids, ca))
    return Schedule(tuple(out), max(ca), costs)


def compute_order_makespan(problem: Problem, order: Sequence[int]) -> int:
    """R1510: the makespan max_j CA_j of :func:`compute_order_schedule` (no validation: the GA's hot path)."""
    return max(_decode(problem, order, False)[1])


def make_makespan_decoder(problem: Problem):
    """R1510: a function order -> makespan equal to :func:`compute_order_makespan`, with distances tabulated.

    Agents only ever stand on their start cells or on destinations, so the distance from every
    such cell to every object location is computed once.
    """
    objs = problem.objects
    n = len(problem.agents)
    cells = sorted(set([a.location for a in problem.agents] + [o.destination for o in objs]))
    cell_index = {c: k for k, c in enumerate(cells)}
    table = {o.id: [max(abs(c[0] - o.location[0]), abs(c[1] - o.location[1])) for c in cells] for o in objs}
    info = {o.id: (table[o.id], o.agents_needed,
                   max(abs(o.location[0] - o.destination[0]), abs(o.location[1] - o.destination[1])),
                   cell_index[o.destination]) for o in objs}
    ca0 = [a.cost for a in problem.agents]
    pos0 = [cell_index[a.location] for a in problem.agents]
    agents = range(n)

    def decode(order: Sequence[int]) -> int:
        ca, pos = list(ca0), list(pos0)
        for oid in order:
            row, k, carry, dest = info[oid]
            c = [ca[j] + row[pos[j]] for j in agents]
            top = sorted(agents, key=c.__getitem__)[:k]
            finish = c[top[-1]] + carry
            for j in top:
                ca[j] = finish
                pos[j] = dest
        return max(ca)

    return decode


def compute_explicit_schedule(problem: Problem, steps: Iterable[tuple[int, Iterable[int]]]) -> Schedule:
    """R1511: schedule (object, agent set) pairs in order; start = max over the set of C_pj.

    Every object appears exactly once, each with exactly n_p distinct agents of the problem.
    """
    by_id = {o.id: o for o in problem.objects}
    state = {a.id: (a.cost, a.location) for a in problem.agents}
    seen: set[int] = set()
    out = []
    for k, (oid, agents) in enumerate(steps):
        agents = tuple(sorted(agents))
        if oid not in by_id or oid in seen:
            raise InputError(f"object {oid} is unknown or repeats", field=f"steps[{k}]")
        seen.add(oid)
        o = by_id[oid]
        if len(set(agents)) != o.agents_needed or any(j not in state for j in agents):
            raise InputError(f"object {oid} needs {o.agents_needed} distinct known agents", field=f"steps[{k}]")
        start = max(state[j][0] + max(abs(state[j][1][0] - o.location[0]), abs(state[j][1][1] - o.location[1]))
                    for j in agents)
        finish = start + max(abs(o.location[0] - o.destination[0]), abs(o.location[1] - o.destination[1]))
        for j in agents:
            state[j] = (finish, o.destination)
        out.append(Assignment(oid, agents, start, finish))
    if len(seen) != len(by_id):
        raise InputError("must schedule every object", field="steps")
    costs = tuple((j, state[j][0]) for j in sorted(state))
    return Schedule(tuple(out), max(c for _, c in costs), costs)
