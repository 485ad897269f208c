"""The coordination algorithm (paper §3.1), fast: the same schedule as the spec's, bit for bit.

``compute_schedule_fast(problem)`` returns exactly :func:`ostlab.spec.coordination.compute_schedule`'s
:class:`~ostlab.spec.coordination.Schedule` (order, agents, start, finish, makespan, costs), relying
on the rules R1501-R1506 of SPEC.md chapter 15:

- R1501: an agent's selection is its nearest unscheduled object (tie: smaller id), because CA_j is a
  constant offset of C_ij over i; agents standing on the same cell select the same object, so
  selections are kept per *location group*, each with a lazily consumed sorted prefix of objects.
- R1502: C_ij never decreases from one round to the next, so neither does M_i; cached M_i are
  lower bounds, which makes a lazy min-heap over the selected objects exact.
- R1503: M_i and its top set T_i (the n_i agents with the smallest (C_ij, j)) stay valid until an
  agent of T_i is reassigned; only the n_p assigned agents change in a round.

Integer arithmetic is exact in int64 (R711 limits: coordinates <= 1e9, costs <= 1e12, M <= 1e5).
Per round the work is O(N) per recomputed threshold plus amortised O(M) per new location group,
never worse than the paper's O(M N^2) overall and far better in practice.

>>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent, compute_schedule
>>> p = Problem.build(
...     objects=[ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 0)],
... )
>>> compute_schedule_fast(p) == compute_schedule(p)
True
"""

from __future__ import annotations

import heapq

import numpy as np

from ...spec.coordination import Assignment, Problem, Schedule
from ...spec.world import get_distance

__all__ = ["compute_schedule_fast", "SharedRounds", "SmallRounds", "SelectionLog"]

_FIRST_PREFIX = 16  # R1505: a new group's first prefix; each refill doubles it


class _Group:
    """R1501: the agents standing on one cell and their shared selection."""

    __slots__ = ("cell", "members", "prefix", "ptr", "size", "selection")

    def __init__(self, cell: tuple[int, int]):
        self.cell = cell
        self.members: set[int] = set()  # agent indices; only its size is ever used
        self.prefix = np.empty(0, dtype=np.int64)
        self.ptr = 0
        self.size = _FIRST_PREFIX
        self.selection = -1


def compute_schedule_fast(problem: Problem) -> Schedule:
    """R1501-R1506: the coordination schedule of R704-R706, computed with location groups and a lazy heap."""
    return _compute_schedule(problem, check_cache=True)


def _compute_schedule(problem: Problem, check_cache: bool) -> Schedule:
    """The algorithm; ``check_cache=False`` trusts stale thresholds (a wrong variant for negative controls)."""
    objs, agents = problem.objects, problem.agents
    m, n = len(objs), len(agents)
    agent_ids = [a.id for a in agents]
    ca = np.array([a.cost for a in agents], dtype=np.int64)
    ax = np.array([a.location[0] for a in agents], dtype=np.int64)
    ay = np.array([a.location[1] for a in agents], dtype=np.int64)
    if m == 0:
        costs = tuple((agent_ids[j], int(ca[j])) for j in range(n))
        return Schedule((), max(c for _, c in costs), costs)
    ox = np.array([o.location[0] for o in objs], dtype=np.int64)
    oy = np.array([o.location[1] for o in objs], dtype=np.int64)
    need = [o.agents_needed for o in objs]
    carry = [get_distance(o.location, o.destination, problem.moves) for o in objs]
    combine = np.add if problem.moves == 4 else np.maximum  # R106: Manhattan or Chebyshev
    dest = [o.destination for o in objs]
    index = np.arange(m, dtype=np.int64)
    agent_index = np.arange(n, dtype=np.int64)
    base = ca * n + agent_index
    kbuf, tbuf = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    scheduled = np.zeros(m, dtype=bool)
    far = np.int64(1) << np.int64(62)

    # -- selections per location group (R1501) ----------------------------------------------
    groups: dict[tuple[int, int], _Group] = {}
    group_of = [None] * n  # agent index -> its group
    selected_by: dict[int, list[_Group]] = {}  # object index -> groups selecting it
    in_s = np.zeros(m, dtype=bool)

    # unscheduled object indices, their coordinates and two scratch buffers, compacted lazily
    alive = [index, ox, oy, 0, np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)]

    def refill(g: _Group) -> None:
        """R1505: the next ``size`` unscheduled objects nearest to the group's cell, by (distance, id)."""
        if alive[3] * 2 > len(alive[0]):
            keep = alive[0][~scheduled[alive[0]]]
            alive[:] = [keep, ox[keep], oy[keep], 0, alive[4][: len(keep)], alive[5][: len(keep)]]
        ids, xs, ys, key, tmp = alive[0], alive[1], alive[2], alive[4], alive[5]
        np.subtract(xs, g.cell[0], out=key)
        np.abs(key, out=key)
        np.subtract(ys, g.cell[1], out=tmp)
        np.abs(tmp, out=tmp)
        combine(key, tmp, out=key)
        key *= m
        key += ids
        if alive[3]:
            key[scheduled[ids]] = far
        k = min(g.size, len(ids))
        if k < len(ids):
            part = np.argpartition(key, k - 1)[:k]
            part = part[np.argsort(key[part])]
        else:
            part = np.argsort(key)
        part = ids[part]
        g.prefix = part[~scheduled[part]]
        g.ptr = 0
        g.size = min(2 * g.size, m)

    def select(g: _Group) -> int:
        """R1501: the group's nearest unscheduled object (-1 when none is left)."""
        pre, ptr = g.prefix, g.ptr
        while True:
            while ptr < len(pre) and scheduled[pre[ptr]]:
                ptr += 1
            if ptr < len(pre):
                g.ptr = ptr
                return int(pre[ptr])
            refill(g)  # the prefix is used up: every object in it is scheduled
            pre, ptr = g.prefix, 0
            if len(pre) == 0:  # the refill found no unscheduled object at all
                return -1

    heap: list[tuple[int, int, int]] = []
    version = [0] * m
    cached_m = [0] * m
    cached_top: list[np.ndarray | None] = [None] * m
    computed_at = [-1] * m
    last_changed = np.zeros(n, dtype=np.int64)
    stamp = 0

    def enter(i: int, g: _Group) -> None:
        """R1502: object i is selected by one more group; on entering S it gets a heap entry."""
        lst = selected_by.get(i)
        if lst is None:
            selected_by[i] = [g]
            in_s[i] = True
            version[i] += 1
            heapq.heappush(heap, (cached_m[i], i, version[i]))
        else:
            lst.append(g)

    def leave(i: int, g: _Group) -> None:
        lst = selected_by[i]
        lst.remove(g)
        if not lst:
            del selected_by[i]
            in_s[i] = False

    def add_agent(j: int, cell: tuple[int, int]) -> None:
        g = groups.get(cell)
        if g is None:
            g = groups[cell] = _Group(cell)
            g.selection = select(g)
            if g.selection >= 0:
                enter(g.selection, g)
        g.members.add(j)
        group_of[j] = g

    def remove_agent(j: int) -> None:
        g = group_of[j]
        g.members.discard(j)
        if not g.members:
            del groups[g.cell]
            if g.selection >= 0:
                leave(g.selection, g)

    for j in range(n):
        add_agent(j, (int(ax[j]), int(ay[j])))

    # -- thresholds (R704, R1503) ------------------------------------------------------------
    def compute(i: int) -> None:
        """R704: M_i and its top set, the n_i agents with the smallest (C_ij, j), for the current state."""
        # key = C_ij * N + j orders agents by (C_ij, j); base = CA_j * N + j is kept up to date
        key, tmp = kbuf, tbuf
        np.subtract(ax, ox[i], out=key)
        np.abs(key, out=key)
        np.subtract(ay, oy[i], out=tmp)
        np.abs(tmp, out=tmp)
        combine(key, tmp, out=key)
        key *= n
        key += base
        k = need[i]
        if k < n:
            top = np.argpartition(key, k - 1)[:k]
            top.sort()
        else:
            top = agent_index
        cached_m[i] = int(key[top].max()) // n
        cached_top[i] = top
        computed_at[i] = stamp

    def is_clean(i: int) -> bool:
        top = cached_top[i]
        if not check_cache:
            return computed_at[i] >= 0
        return computed_at[i] >= 0 and int(last_changed[top].max()) <= computed_at[i]

    assignments: list[Assignment] = []
    for _ in range(m):
        # Opt: the selected object with the smallest (M_i, i) (R704, R1502).
        while True:
            key, i, ver = heapq.heappop(heap)
            if ver != version[i] or not in_s[i]:
                continue
            clean = is_clean(i)
            if clean and key == cached_m[i]:
                break
            if clean:  # a lower-bound entry of a still valid cache: re-enter at the exact value
                version[i] += 1
                heapq.heappush(heap, (cached_m[i], i, version[i]))
                continue
            compute(i)
            version[i] += 1
            heapq.heappush(heap, (cached_m[i], i, version[i]))
        p = i
        top = cached_top[p]
        start = cached_m[p]
        finish = start + carry[p]
        assignments.append(Assignment(objs[p].id, tuple(agent_ids[j] for j in top.tolist()), start, finish))
        # R705: assigned agents move to d_p with CA = finish; p leaves the problem.
        stamp += 1
        ca[top] = finish
        base[top] = finish * n + top
        ax[top] = dest[p][0]
        ay[top] = dest[p][1]
        last_changed[top] = stamp
        scheduled[p] = True
        alive[3] += 1
        version[p] += 1
        for j in top.tolist():
            remove_agent(j)
        for j in top.tolist():
            add_agent(j, dest[p])
        # Groups that selected p select again (R1501); other selections are unaffected.
        for g in selected_by.pop(p, []):
            nxt = select(g)
            g.selection = nxt
            if nxt >= 0:
                enter(nxt, g)
        in_s[p] = False
    costs = tuple((agent_ids[j], int(ca[j])) for j in range(n))
    return Schedule(tuple(assignments), max(c for _, c in costs), costs)


class SelectionLog:
    """R1953, R1992: every round's selections of a fleet, held as the changes from round to round.

    ``log[k]`` is round k's selection of every agent (a new list), ``log.get(k, j)`` agent j's alone.
    Only the agents that select again change their selection from one round to the next (R1501), so
    the log holds, for each round after the first, those agents and their selections of the round
    before: O(changes) memory instead of O(M N), with the newest round's selections kept whole.
    """

    __slots__ = ("current", "changes")

    def __init__(self, current: list):
        self.current = current  # the newest round's selections (the owner updates it in place)
        self.changes: list[tuple[tuple, tuple]] = []  # round k >= 1: (agents, their selections in round k-1)

    def __len__(self) -> int:
        return len(self.changes) + 1

    def record(self, agents: tuple, previous: tuple) -> None:
        """A new round: ``agents`` select again; ``previous`` are their selections of the round before."""
        self.changes.append((agents, previous))

    def _check(self, k: int) -> int:
        newest = len(self.changes)
        if k < 0:
            k += newest + 1
        if not 0 <= k <= newest:
            raise IndexError(f"round {k} has no selections yet")
        return k

    def get(self, k: int, j: int):
        """Agent j's selection of round k (the newest rounds are read in O(1))."""
        k = self._check(k)
        value = self.current[j]
        for agents, previous in reversed(self.changes[k:]):
            if j in agents:
                value = previous[agents.index(j)]
        return value

    def __getitem__(self, k: int) -> list:
        k = self._check(k)
        out = list(self.current)
        for agents, previous in reversed(self.changes[k:]):
            for j, v in zip(agents, previous):
                out[j] = v
        return out


class _RoundsAccess:
    """What :class:`SharedRounds` and :class:`SmallRounds` share: rounds closed on demand from ``keys``,
    ``selections`` and ``rounds`` (each subclass's ``_close`` appends one round)."""

    keys: list
    selections: list
    rounds: list
    _id_of: dict | None
    _ballot: tuple | None

    def _close(self) -> None:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    @property
    def id_of(self) -> dict:
        """R703: each object key's rank among the keys (computed once, shared by the replicas)."""
        if self._id_of is None:
            self._id_of = {k: i for i, k in enumerate(self.keys)}
        return self._id_of

    def get_selection(self, k: int, j: int):
        """R704 (1): agent j's selection of round k (an object index)."""
        return self.selections[k][j]

    def close_rounds(self, k: int) -> None:
        """Close every round up to ``k`` (without building a ballot)."""
        while len(self.rounds) <= k:
            self._close()

    def get_round(self, k: int) -> tuple:
        """The closing of round ``k``: (ballot, Opt, M_opt, its agents, start, finish) (R704-R705)."""
        self.close_rounds(k)
        if self._ballot is None or self._ballot[0] != k:
            keys = self.keys
            self._ballot = (k, [(j, keys[s]) for j, s in enumerate(self.selections[k])])
        return (self._ballot[1],) + self.rounds[k][1:]


class SharedRounds(_RoundsAccess):
    """R1953: CCP's coordination rounds (R702-R706) for a fleet, incrementally (the fast engine's R1905).

    Round k's selections (``selections[k]``, an object index per agent), and its closing
    ``get_round(k) = (ballot, opt, threshold, assigned, start, finish)``, exactly as R704-R705
    define them, where the ballot is ``[(j, keys[selections[k][j]]) for j]``. Per round only the
    agents whose selection was Opt or who were assigned select again (R1501: the others' nearest
    unscheduled object is unchanged), agents on one cell share one computation, and thresholds
    are cached with their top sets in a lazy heap (R1502-R1503), so a round costs O(M) per new
    selection cell plus O(N) per recomputed threshold, not O(N^2 log N).
    """

    def __init__(self, keys: list, base_cost: int | list[int], locations: list, n: int, moves: int = 8):
        # base_cost: the common CA_j (R703), or one CA_j per agent (a ccp-batch batch, R1912)
        self.keys = keys
        m = len(keys)
        self.n = n
        self.lx = np.array([k[0] for k in keys], dtype=np.int64)
        self.ly = np.array([k[1] for k in keys], dtype=np.int64)
        self.carry = [get_distance((k[0], k[1]), (k[2], k[3]), moves) for k in keys]
        self._combine = np.add if moves == 4 else np.maximum  # R106: Manhattan or Chebyshev
        self.need = [k[4] for k in keys]
        self.cost = (np.array(base_cost, dtype=np.int64) if isinstance(base_cost, (list, tuple))
                     else np.full(n, base_cost, dtype=np.int64))
        self.ax = np.array([c[0] for c in locations], dtype=np.int64)
        self.ay = np.array([c[1] for c in locations], dtype=np.int64)
        self._big = np.int64(1 << 62)
        self._masked = np.zeros(m, dtype=np.int64)  # 0 = unscheduled, big = scheduled
        self._base = self.cost * n + np.arange(n, dtype=np.int64)  # (CA_j, j) as one key
        self._kbuf, self._tbuf = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        self._dbuf, self._ebuf = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
        self._heap: list[tuple[int, int]] = []
        self._cached_m = [0] * m
        self._cached_top: list[list[int] | None] = [None] * m
        self._computed_at = [-1] * m
        self._last_changed = [0] * n
        self._stamp = 0
        self._selectors: dict[int, set[int]] = {}  # object index -> agents selecting it
        self._ballot: tuple[int, list] | None = None
        self._id_of: dict | None = None
        self.rounds: list[tuple] = []  # round -> (None, opt, threshold, assigned, start, finish)
        if m:
            self.current = [-1] * n
            self._reselect(range(n))
        else:
            self.current = [None] * n
        self.selections = SelectionLog(self.current)  # round -> selection (object index) of each agent (R1992)

    def _nearest(self, x: int, y: int) -> int:
        """R704 (1): the unscheduled object with the smallest (dist(loc, l_i), i) (CA_j is a constant offset)."""
        d, e = self._dbuf, self._ebuf
        np.subtract(self.lx, x, out=d)
        np.abs(d, out=d)
        np.subtract(self.ly, y, out=e)
        np.abs(e, out=e)
        self._combine(d, e, out=d)
        d += self._masked
        return int(d.argmin())

    def _reselect(self, agents) -> None:
        """R704 (1) for ``agents`` (one computation per cell, R1501), updating the selector sets."""
        cur, by_cell = self.current, {}
        ax, ay = self.ax.tolist(), self.ay.tolist()
        for j in agents:
            cell = (ax[j], ay[j])
            i = by_cell.get(cell)
            if i is None:
                i = by_cell[cell] = self._nearest(*cell)
            old = self._selectors.get(cur[j])
            if old is not None:
                old.discard(j)
                if not old:
                    del self._selectors[cur[j]]
            cur[j] = i
            sel = self._selectors.get(i)
            if sel is None:
                self._selectors[i] = {j}
                heapq.heappush(self._heap, (self._cached_m[i], i))  # R1502: a lower bound
            else:
                sel.add(j)

    def _compute(self, i: int) -> None:
        """R704 (2): M_i and its top set, the n_i agents with the smallest (C_ij, j)."""
        n = self.n
        key, tmp = self._kbuf, self._tbuf
        np.subtract(self.ax, self.lx[i], out=key)
        np.abs(key, out=key)
        np.subtract(self.ay, self.ly[i], out=tmp)
        np.abs(tmp, out=tmp)
        self._combine(key, tmp, out=key)
        key *= n
        key += self._base
        k = self.need[i]
        top = np.argpartition(key, k - 1)[:k] if k < n else np.arange(n)
        self._cached_m[i] = int(key[top].max()) // n
        self._cached_top[i] = sorted(top.tolist())
        self._computed_at[i] = self._stamp

    def _is_clean(self, i: int) -> bool:
        """R1503: the cached M_i holds while no agent of its top set was reassigned since."""
        at = self._computed_at[i]
        if at < 0:
            return False
        last = self._last_changed
        return all(last[j] <= at for j in self._cached_top[i])

    def _opt(self) -> int:
        """R704 (2): the selected object with the smallest (M_i, i), from the lazy heap (R1502)."""
        heap, selectors, cached = self._heap, self._selectors, self._cached_m
        while True:
            value, i = heap[0]
            if i not in selectors:
                heapq.heappop(heap)
                continue
            if self._is_clean(i):
                if value == cached[i]:
                    return i
                heapq.heapreplace(heap, (cached[i], i))
                continue
            self._compute(i)
            heapq.heapreplace(heap, (cached[i], i))

    def _close(self) -> None:
        opt = self._opt()
        th = self._cached_m[opt]
        agents = tuple(self._cached_top[opt])
        finish = th + self.carry[opt]
        dest = self.keys[opt]
        n = self.n
        self._stamp += 1
        for j in agents:
            self.cost[j] = finish
            self._base[j] = finish * n + j
            self.ax[j], self.ay[j] = dest[2], dest[3]
            self._last_changed[j] = self._stamp
        self._masked[opt] = self._big
        redo = sorted(set(agents) | self._selectors.pop(opt))
        self.rounds.append((None, opt, th, agents, th, finish))
        if len(self.rounds) < len(self.keys):
            cur = self.current
            self.selections.record(tuple(redo), tuple(cur[j] for j in redo))
            self._reselect(redo)

    def get_selection(self, k: int, j: int):
        """R704 (1): agent j's selection of round k, from the log (R1992)."""
        return self.selections.get(k, j)

    def get_final_state(self) -> tuple[list[int], list[tuple[int, int]]]:
        """Every agent's CA_j and loc_j after the rounds closed so far."""
        return self.cost.tolist(), list(zip(self.ax.tolist(), self.ay.tolist()))

    @property
    def makespan(self) -> int:
        return int(self.cost.max())


class SmallRounds(_RoundsAccess):
    """R1953: the rounds of a small group (a ccp-batch batch) computed as R704-R705 state them, in plain Python.

    Same interface and same rounds as :class:`SharedRounds` (``keys``, ``selections``, ``rounds``,
    ``get_round``, ``close_rounds``, ``id_of``, ``get_final_state``); for a few objects and agents
    numpy's per-call cost outweighs the incremental bookkeeping.  Each round every agent selects
    its unscheduled object with the smallest (distance, index) (CA_j is a constant offset, R1501),
    Opt is the selected object with the smallest (M_i, i) and its agents the n_i smallest (C_ij, j).
    """

    def __init__(self, keys: list, base_cost: int | list[int], locations: list, n: int, moves: int = 8):
        self.keys = keys
        self.n = n
        self.moves = moves
        self.cost = list(base_cost) if isinstance(base_cost, (list, tuple)) else [base_cost] * n
        self.loc = [tuple(c) for c in locations]
        self.carry = [get_distance((k[0], k[1]), (k[2], k[3]), moves) for k in keys]
        self._left = list(range(len(keys)))  # unscheduled object indices, ascending
        self._ballot: tuple[int, list] | None = None
        self._id_of: dict | None = None
        self.rounds: list[tuple] = []  # round -> (None, opt, threshold, assigned, start, finish)
        self.selections: list[list] = [self._select() if keys else [None] * n]

    def _select(self) -> list[int]:
        """R704 (1): each agent's unscheduled object with the smallest (dist(loc_j, l_i), i), once per cell
        (R106: Manhattan with 4 moves, else Chebyshev)."""
        keys, left, four, by_cell, out = self.keys, self._left, self.moves == 4, {}, []
        for cell in self.loc:
            i = by_cell.get(cell)
            if i is None:
                x, y = cell
                best = None
                for o in left:  # ascending: the first of equal distances has the smallest index
                    k = keys[o]
                    dx, dy = abs(k[0] - x), abs(k[1] - y)
                    d = dx + dy if four else (dx if dx > dy else dy)
                    if best is None or d < best:
                        best, i = d, o
                by_cell[cell] = i
            out.append(i)
        return out

    def _ranked(self, i: int) -> list[int]:
        """R704 (2): the agents by (C_ij, j) for object i, as the keys ``C_ij x N + j``, ascending."""
        x, y, n, four = self.keys[i][0], self.keys[i][1], self.n, self.moves == 4
        out = []
        for j, (c, (px, py)) in enumerate(zip(self.cost, self.loc)):
            dx, dy = abs(px - x), abs(py - y)
            out.append((c + (dx + dy if four else (dx if dx > dy else dy))) * n + j)
        out.sort()
        return out

    def _close(self) -> None:
        """R704 (2)-R705: Opt among the round's selections, its M_opt and agents; they move to d_opt."""
        keys, n = self.keys, self.n
        best = None
        for i in sorted(set(self.selections[len(self.rounds)])):
            ranked = self._ranked(i)
            th = ranked[min(keys[i][4], n) - 1] // n  # n_i > N: all N agents (as SharedRounds)
            if best is None or (th, i) < best[:2]:
                best = (th, i, ranked)
        th, opt, ranked = best
        agents = tuple(sorted(k % n for k in ranked[:keys[opt][4]]))
        finish = th + self.carry[opt]
        dest = (keys[opt][2], keys[opt][3])
        for j in agents:
            self.cost[j] = finish
            self.loc[j] = dest
        self._left.remove(opt)
        self.rounds.append((None, opt, th, agents, th, finish))
        if self._left:
            self.selections.append(self._select())

    def get_final_state(self) -> tuple[list[int], list[tuple[int, int]]]:
        """Every agent's CA_j and loc_j after the rounds closed so far."""
        return list(self.cost), list(self.loc)

    @property
    def makespan(self) -> int:
        return max(self.cost)
