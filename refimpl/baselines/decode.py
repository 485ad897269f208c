"""The coordination cost model applied to a given object order (SPEC.md R1510-R1513).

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

import numpy as np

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
    """R1513: a function orders -> makespans (numpy array), each equal to :func:`compute_order_makespan`.

    ``orders`` is a ``(B, M)`` integer array whose rows are permutations of the object *indices*
    (positions in ``problem.objects``). All B orders are decoded together, one object position
    at a time, on a ``(B, N)`` array of packed agent states ``CA_j << S | j << c | cell(loc_j)``:
    agents only ever stand on their start cells or on destinations, so ``cell`` numbers those
    cells and the distance from each to every object is tabulated once. Adding an object's
    distance (shifted by S) gives the key ``C_pj << S | j << c``, which orders agents by
    (C_pj, j) as R1510 does; the n_p-th smallest key of a row (one sort) is M_p with its agent,
    and the agents at or below it are the n_p chosen. If a makespan could exceed the packed range
    the function falls back to :func:`compute_order_makespan` per order.

    >>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent
    >>> p = Problem.build(
    ...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
    ...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
    ... )
    >>> make_makespan_decoder(p)(np.array([[0, 1], [1, 0]])).tolist()
    [20, 12]
    >>> [compute_order_makespan(p, o) for o in ([0, 1], [1, 0])]
    [20, 12]
    """
    objs = problem.objects
    ids = [o.id for o in objs]
    n = len(problem.agents)
    cells = sorted(set([a.location for a in problem.agents] + [o.destination for o in objs]))
    cell_index = {c: k for k, c in enumerate(cells)}
    dist = [[max(abs(c[0] - o.location[0]), abs(c[1] - o.location[1])) for c in cells] for o in objs]
    carry = [max(abs(o.location[0] - o.destination[0]), abs(o.location[1] - o.destination[1])) for o in objs]
    cb = max(1, (len(cells) - 1).bit_length())  # bits of the cell field
    shift = cb + max(1, (n - 1).bit_length())  # S: bits of the agent and cell fields
    # Every CA_j stays below max CA_0 + sum over objects of (farthest cell + carry), by induction on R1510.
    bound = max([a.cost for a in problem.agents], default=0) + sum(max(d) + c for d, c in zip(dist, carry))
    packed = (bound + 1) << shift < 2 ** 62

    def decode_reference(orders) -> np.ndarray:
        return np.array([compute_order_makespan(problem, [ids[k] for k in row]) for row in np.asarray(orders)],
                        dtype=object if not packed else np.int64)

    if not packed or n == 0 or not objs:
        return decode_reference
    table = np.zeros((len(objs), 1 << cb), dtype=np.int64)
    table[:, : len(cells)] = np.array(dist, dtype=np.int64) << shift
    table = table.ravel()  # table[i << cb | cell] = dist(cell, l_i) << S
    # Per object, full rows of N values, so that the loop below never broadcasts (slow on small arrays).
    m = len(objs)
    row_of = np.repeat((np.arange(m, dtype=np.int64) << cb)[:, None], n, axis=1)  # i << c
    kth_of = np.repeat(np.array([o.agents_needed - 1 for o in objs], dtype=np.int64)[:, None], n, axis=1)
    finish_add = (np.array(carry, dtype=np.int64) << shift) + np.array([cell_index[o.destination] for o in objs])
    j_field = np.arange(n, dtype=np.int64) << cb
    add_of = finish_add[:, None] + j_field  # (carry_i << S) + cell(d_i), plus each agent's own field
    state0 = (np.array([a.cost for a in problem.agents], dtype=np.int64) << shift) + j_field + np.array(
        [cell_index[a.location] for a in problem.agents], dtype=np.int64)
    cell_mask = np.int64((1 << cb) - 1)
    high = np.int64(-(1 << shift))  # clears the agent and cell fields

    def decode(orders) -> np.ndarray:
        steps = np.asarray(orders, dtype=np.int64).T  # steps[t]: the t-th object of every order
        b = steps.shape[1]
        row, add = row_of[steps], add_of[steps]  # (M, B, N)
        kth_at = kth_of[steps] + np.arange(0, b * n, n, dtype=np.int64)[:, None]  # flat index of the n_p-th key
        state = np.tile(state0, (b, 1))
        ranked = np.empty_like(state)
        for t in range(m):
            key = state + table[(state & cell_mask) | row[t]]  # C_pj << S | j << c | cell
            np.copyto(ranked, key)
            ranked.sort(axis=1)
            kth = ranked.take(kth_at[t])  # each row's n_p-th smallest key: M_p << S | its agent | cell
            np.copyto(state, (kth & high) + add[t], where=key <= kth)
        return state.max(axis=1) >> shift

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
