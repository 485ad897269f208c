"""The compact successor engine of the model checker (SPEC.md R1714-R1717).

A state is a flat tuple of small ints (R1714): ``(t, phase, turned, flight, world, faults, a_0 .. a_{N-1})``
where each agent's part, the objects and commitments (the world), each message and the multiset
in flight are interned once in tables.  Successors are incremental (R1715): a delivery re-files
one message into one agent, a turn or a settle re-runs one agent against the world, and each of
these is memoised on exactly what it reads (the step, the agent's part, the world), so a local
change that many global states share is computed once.  The transition relation is the model's
(R1702: the same actions in the same order as ``CCPModel.actions``); only the representation and
the bookkeeping differ, and ``decode`` gives back R1703's frozen configuration.

Partial-order reduction (R1718) chooses, where that is sound, one action of a state instead of
all of them; ``get_actions`` is the unreduced relation (the test-only mutants override it).
"""

from __future__ import annotations

from itertools import combinations, permutations

from ..spec.errors import InterpreterBug
from ._model import PHASE_DELIVER, PHASE_SETTLE, PHASE_TURNS, CCPModel, ModelViolation, compute_consistency_violation

__all__ = ["CompactEngine", "DELIVER", "TURNS", "TURN", "SETTLE", "MOVE", "REDUCTIONS"]

#: R1718: the reductions ``ostlab check --reduction`` offers.
REDUCTIONS = ("none", "por")

#: R1714: an action is one int, ``arg * 8 + kind``.
DELIVER, TURNS, TURN, SETTLE, MOVE = range(5)
_T, _PHASE, _TURNED, _FLIGHT, _WORLD, _FAULTS = range(6)
_A = 6  # agent j's part is at index 6 + j


class _Cells(list):
    """R1718: the objects or commitments of a partial configuration, recording the indices an agent touches."""

    __slots__ = ("touched",)

    def __getitem__(self, i):
        self.touched.add(i)
        return list.__getitem__(self, i)

    def __setitem__(self, i, value):
        self.touched.add(i)
        list.__setitem__(self, i, value)

    def __iter__(self):
        self.touched.update(range(len(self)))
        return list.__iter__(self)


class _Agents(list):
    """R1714: the agents of a partial configuration: the acting one is thawed, any other is thawed on access."""

    __slots__ = ("engine", "codes", "thawed", "others")

    def __init__(self, engine: "CompactEngine", codes: tuple, own: int):
        super().__init__(range(len(codes)))
        self.engine, self.codes, self.others = engine, codes, False
        self.thawed = {own: engine.thaw_agent(own, codes[own])}

    def _get(self, j: int):
        a = self.thawed.get(j)
        if a is None:
            self.others = True
            a = self.thawed[j] = self.engine.thaw_agent(j, self.codes[j])
        return a

    def __getitem__(self, j):
        if isinstance(j, slice):
            return [self._get(k) for k in range(len(self.codes))[j]]
        return self._get(j)

    def __iter__(self):
        return iter([self._get(k) for k in range(len(self.codes))])


class CompactEngine:
    """R1714-R1718: interned states and memoised, incremental successors over a model's bindings."""

    def __init__(self, model: CCPModel, reduction: str = "none"):
        if reduction not in REDUCTIONS:
            raise ValueError(f"unknown reduction {reduction!r}")
        for name in ("actions", "apply"):
            if getattr(type(model), name) is not getattr(CCPModel, name):
                raise InterpreterBug(f"{type(model).__name__} overrides {name}: the compact engine uses the model's "
                                     f"per-agent operations (R1715), not its whole-state transitions")
        self.model = model
        self.n = model.n
        self.max_delay = model.max_delay
        self.reduction = reduction
        self.full = (1 << self.n) - 1
        self._agent_index: dict[tuple, int] = {}
        self.agents: list[tuple] = []
        self._seq: list[int] = []  # agent code -> code of its replica's assignment sequence
        self._seq_index: dict = {}
        self.seqs: list = []
        self._msg_index: dict[tuple, int] = {}
        self.msgs: list[tuple] = []
        self._world_index: dict[tuple, int] = {}
        self.worlds: list[tuple] = []
        self._flight_index: dict[tuple, int] = {}
        self.flights: list[tuple] = []
        self._file: dict = {}  # (agent code, message code) -> (agent code, violation)
        self._local: dict[int, dict] = {}  # t -> {(kind, j, agent code, world code): result}
        self._enabled: dict[int, dict] = {}  # t -> {(agent code, world code): settle enabled}
        self._deliverable: dict = {}  # (t, flight code) -> (deliverable message codes, may end deliveries)
        self._remove: dict = {}
        self._merge: dict = {}
        self._consistent: dict = {}
        self._commutes: dict = {}
        self._inert: dict = {}
        self.local_hits = 0
        self.local_misses = 0

    # -- interning (R1714) ----------------------------------------------------------------------
    def _agent(self, fr: tuple) -> int:
        code = self._agent_index.get(fr)
        if code is None:
            code = self._agent_index[fr] = len(self.agents)
            self.agents.append(fr)
            rep = fr[11]
            seq = None if rep is None else rep[3]
            s = self._seq_index.get(seq)
            if s is None:
                s = self._seq_index[seq] = len(self.seqs)
                self.seqs.append(seq)
            self._seq.append(s)
        return code

    def _msg(self, m: tuple) -> int:
        code = self._msg_index.get(m)
        if code is None:
            code = self._msg_index[m] = len(self.msgs)
            self.msgs.append(m)
        return code

    def _world(self, objects: tuple, committed: tuple) -> int:
        key = (objects, committed)
        code = self._world_index.get(key)
        if code is None:
            code = self._world_index[key] = len(self.worlds)
            self.worlds.append(key)
        return code

    def _flight(self, codes: list[int]) -> int:
        """R1714: a multiset of messages in flight, kept in the order of the messages themselves (R1702)."""
        msgs = self.msgs
        key = tuple(sorted(codes, key=msgs.__getitem__))
        code = self._flight_index.get(key)
        if code is None:
            code = self._flight_index[key] = len(self.flights)
            self.flights.append(key)
        return code

    def encode(self, frozen: tuple) -> tuple:
        """R1714: a frozen configuration (R1703) as a compact state."""
        t, phase, turned, inflight, agents, objects, committed, faults = frozen
        if phase == PHASE_TURNS:
            mark = sum(1 << j for j in turned)
        else:
            mark = 1 if turned else 0
        return (t, phase, mark, self._flight([self._msg(m) for m in inflight]), self._world(objects, committed),
                faults) + tuple(self._agent(a) for a in agents)

    def decode(self, state: tuple) -> tuple:
        """R1714: the frozen configuration (R1703) of a compact state."""
        t, phase, mark, flight, world, faults = state[:_A]
        if phase == PHASE_TURNS:
            turned = tuple(j for j in range(self.n) if mark >> j & 1)
        else:
            turned = (-1,) if mark else ()
        objects, committed = self.worlds[world]
        return (t, phase, turned, tuple(self.msgs[k] for k in self.flights[flight]),
                tuple(self.agents[a] for a in state[_A:]), objects, committed, faults)

    def thaw_agent(self, j: int, code: int):
        return self.model.thaw_agent(j, self.agents[code])

    def initial(self) -> tuple:
        return self.encode(self.model.initial())

    def get_action_tuple(self, action: int) -> tuple:
        """R1712: an action code as the model's action tuple (the vocabulary of paths)."""
        kind, arg = action & 7, action >> 3
        if kind == DELIVER:
            return ("deliver", self.msgs[arg])
        if kind == TURNS:
            return ("turns",)
        if kind == TURN:
            return ("turn", arg)
        if kind == SETTLE:
            return ("settle", arg)
        return ("move",)

    # -- the transition relation (R1702 over compact states) ------------------------------------
    def _get_deliverable(self, t: int, flight: int) -> tuple[tuple[int, ...], bool]:
        key = (t, flight)
        hit = self._deliverable.get(key)
        if hit is None:
            out, overdue, seen = [], False, set()
            for k in self.flights[flight]:
                sent = self.msgs[k][0]
                if sent + 1 <= t and k not in seen:
                    seen.add(k)
                    out.append(k)
                overdue = overdue or sent + self.max_delay <= t
            hit = self._deliverable[key] = (tuple(out), not overdue)
        return hit

    def get_actions(self, state: tuple) -> list[int]:
        """R1702: the enabled actions of a state, in ``CCPModel.actions``' order."""
        t, phase = state[_T], state[_PHASE]
        if phase == PHASE_DELIVER:
            deliverable, may_end = self._get_deliverable(t, state[_FLIGHT])
            out = [k << 3 for k in deliverable]
            if may_end:
                out.append(TURNS)
            return out
        if phase == PHASE_TURNS:
            mark = state[_TURNED]
            return [j << 3 | TURN for j in range(self.n) if not mark >> j & 1]
        out = [j << 3 | SETTLE for j in range(self.n) if self._settle_enabled(state, j)]
        return out or [MOVE]

    def _settle_enabled(self, state: tuple, j: int) -> bool:
        return self._settle_info(state, j)[0]

    def _settle_info(self, state: tuple, j: int) -> tuple[bool, bool]:
        """R1702 (3): whether agent j may settle, and whether that reads only its own part (R1718)."""
        t = state[_T]
        memo = self._enabled.get(t)
        if memo is None:
            memo = self._enabled[t] = {}
        key = (state[_A + j], state[_WORLD])
        hit = memo.get(key)
        if hit is None:
            c = self._partial(t, PHASE_SETTLE, state[_A:], state[_WORLD], j, state[_FAULTS])
            hit = (self.model.is_settle_enabled(c, c["agents"][j]), not c["cells"] and not c["agents"].others)
            if not c["agents"].others:
                memo[key] = hit
        return hit

    def _partial(self, t: int, phase: int, codes: tuple, world: int, own: int, faults: int = 0) -> dict:
        """R1715: a configuration in which only agent ``own`` is thawed (others on access, which is recorded)."""
        objects, committed = self.worlds[world]
        cells: set = set()
        objs = _Cells([list(o) for o in objects])
        objs.touched = cells
        comm = _Cells(committed)
        comm.touched = cells
        return {"t": t, "phase": phase, "turned": (), "inflight": [], "agents": _Agents(self, codes, own),
                "objects": objs, "committed": comm, "faults": faults, "cells": cells}

    def _run_local(self, kind: int, state: tuple, j: int) -> tuple:
        """R1715: a turn or a settle of agent j, memoised on (step, kind, j, its part, the world).

        Returns ``(changed, sent, world, violation, touched cells, reads others, replicas changed)``:
        ``changed`` the new codes of the agents it changed, as ``((j, code), ...)``.
        """
        t = state[_T]
        memo = self._local.get(t)
        if memo is None:
            memo = self._local[t] = {}
        key = (j << 3 | kind, state[_A + j], state[_WORLD])
        hit = memo.get(key)
        if hit is not None:
            self.local_hits += 1
            return hit
        self.local_misses += 1
        model = self.model
        c = self._partial(t, PHASE_TURNS if kind == TURN else PHASE_SETTLE, state[_A:], state[_WORLD], j,
                          state[_FAULTS])
        agents = c["agents"]
        a = agents[j]
        model._violation = None
        if kind == TURN:
            model.process_turn(c, a)
        else:
            model.process_settle(c, a)
        seq = self._seq
        changed = tuple(sorted((k, self._agent(b.freeze())) for k, b in agents.thawed.items()))
        changed = tuple((k, code) for k, code in changed if code != state[_A + k])
        replicas = any(seq[code] != seq[state[_A + k]] for k, code in changed)
        world = self._world(tuple(tuple(o) for o in list.__iter__(c["objects"])),
                            tuple(list.__iter__(c["committed"])))
        sent = tuple(self._msg(m) for m in c["inflight"])
        result = (changed, sent, world, model._violation, frozenset(c["cells"]), agents.others, replicas)
        if not agents.others:  # R1718: a step that read another agent is not memoised on its own part
            memo[key] = result
        return result

    def successor(self, state: tuple, action: int) -> tuple[tuple, ModelViolation | None]:
        """R1702, R1715: the successor of a compact state under an action and the violation it shows."""
        kind = action & 7
        t = state[_T]
        if kind == TURN or kind == SETTLE:
            j = action >> 3
            memo = self._local.get(t)
            hit = None if memo is None else memo.get((action, state[_A + j], state[_WORLD]))
            changed, sent, world, bad, _, _, replicas = hit or self._run_local(kind, state, j)
            flight = self._merge_in(state[_FLIGHT], sent) if sent else state[_FLIGHT]
            if kind == TURN:
                mark = state[_TURNED] | 1 << j
                head = (t, PHASE_SETTLE, 0, flight, world, state[_FAULTS]) if mark == self.full else \
                    (t, PHASE_TURNS, mark, flight, world, state[_FAULTS])
            else:
                head = (t, PHASE_SETTLE, 0, flight, world, state[_FAULTS])
            if not changed:
                nxt = head + state[_A:]
            elif len(changed) == 1:
                k, code = changed[0]
                nxt = head + state[_A:_A + k] + (code,) + state[_A + k + 1:]
            else:
                agents = list(state[_A:])
                for k, code in changed:
                    agents[k] = code
                nxt = head + tuple(agents)
            if replicas:
                return nxt, self._consistency(nxt, bad)
            return nxt, bad
        if kind == DELIVER:
            arg = action >> 3
            r = self.msgs[arg][3]
            code, bad, replicas = self._deliver(state[_A + r], arg, r)
            nxt = (t, PHASE_DELIVER, 1, self._remove_one(state[_FLIGHT], arg), state[_WORLD], state[_FAULTS]) + \
                state[_A:_A + r] + (code,) + state[_A + r + 1:]
            if replicas:
                return nxt, self._consistency(nxt, bad)
            return nxt, bad
        if kind == TURNS:
            return (t, PHASE_TURNS, 0) + state[_FLIGHT:], None
        if kind == MOVE:
            model = self.model
            c = model.thaw(self.decode(state))
            model._violation = None
            model._move(c)
            c["t"] += 1
            c["phase"] = PHASE_DELIVER
            model._check_consistency(c)
            return self.encode(model.freeze(c)), model._violation
        raise InterpreterBug(f"unknown action code {action}")

    def _consistency(self, nxt: tuple, bad: ModelViolation | None) -> ModelViolation | None:
        """R1705: the replicas are judged again only when an assignment sequence changed (memoised on them)."""
        seq = self._seq
        key = tuple(seq[code] for code in nxt[_A:])
        hit = self._consistent.get(key, False)
        if hit is False:
            hit = self._consistent[key] = compute_consistency_violation(tuple(self.seqs[s] for s in key))
        return bad if bad is not None else hit

    def _deliver(self, code: int, msg: int, r: int) -> tuple[int, ModelViolation | None, bool]:
        """R1715: filing a message reads and changes its recipient only: memoised on (its part, the message)."""
        key = (code, msg)
        hit = self._file.get(key)
        if hit is None:
            model = self.model
            codes = tuple(code if k == r else 0 for k in range(self.n))
            c = self._partial(None, PHASE_DELIVER, codes, 0, r)  # R1715: filing reads no clock
            model._violation = None
            model.process_delivery(c, self.msgs[msg])
            if c["agents"].others or c["cells"] or c["inflight"]:
                raise InterpreterBug(f"filing a message read or changed more than its recipient {r} (R1715)")
            new = self._agent(c["agents"][r].freeze())
            hit = self._file[key] = (new, model._violation, self._seq[new] != self._seq[code])
        return hit

    def _remove_one(self, flight: int, msg: int) -> int:
        key = (flight, msg)
        hit = self._remove.get(key)
        if hit is None:
            codes = list(self.flights[flight])
            codes.remove(msg)
            hit = self._remove[key] = self._flight(codes)
        return hit

    def _merge_in(self, flight: int, sent: tuple) -> int:
        key = (flight, sent)
        hit = self._merge.get(key)
        if hit is None:
            hit = self._merge[key] = self._flight(list(self.flights[flight]) + list(sent))
        return hit

    # -- partial-order reduction (R1718) --------------------------------------------------------
    def get_reduced_actions(self, state: tuple, actions: list[int]) -> list[int]:
        """R1718: an ample subset of the enabled actions; all of them where no reduction is sound."""
        if self.reduction == "none" or len(actions) < 2:
            return actions
        phase = state[_PHASE]
        if phase == PHASE_DELIVER:
            t = state[_T]
            deadline = t - self.max_delay
            for a in actions:
                if a & 7 == DELIVER and self.msgs[a >> 3][0] <= deadline and self._is_commuting(state, a >> 3):
                    return [a]  # (a) an overdue message: it is delivered in this step on every path
            if self.model.filing_commutes:
                last = deadline + 1
                for a in actions:
                    if a & 7 == DELIVER and self.msgs[a >> 3][0] == last and self._is_inert(state, a >> 3):
                        return [a]  # (b) a message its recipient does not act on in this step
            return actions
        if phase == PHASE_TURNS:
            writers = False
            for a in actions:
                changed, sent, world, bad, cells, others, _ = self._run_local(TURN, state, a >> 3)
                if others:
                    raise InterpreterBug("a turn read another agent's state: partial-order reduction needs "
                                         "every turn to read only its own agent and the world (R1718)")
                if not cells:
                    return [a]  # a local turn: independent of every other turn of this step
                writers = writers or world != state[_WORLD]
            return actions if writers else actions[:1]
        return actions

    def _is_commuting(self, state: tuple, msg: int) -> bool:
        """R1718: delivering ``msg`` commutes with every sequence of the recipient's other deliverable messages."""
        r = self.msgs[msg][3]
        t = state[_T]
        deliverable, _ = self._get_deliverable(t, state[_FLIGHT])
        others = tuple(k for k in deliverable if k != msg and self.msgs[k][3] == r)
        if not others:
            return True
        key = (state[_A + r], msg, others)
        hit = self._commutes.get(key)
        if hit is None:
            hit = True
            if len(others) > 4:
                hit = False
            else:
                start = state[_A + r]
                for size in range(1, len(others) + 1):
                    for seq in permutations(others, size):
                        before = self._deliver(start, msg, r)[0]
                        after = start
                        for k in seq:
                            before = self._deliver(before, k, r)[0]
                            after = self._deliver(after, k, r)[0]
                        if self._deliver(after, msg, r)[0] != before:
                            hit = False
                            break
                    if not hit:
                        break
            self._commutes[key] = hit
        return hit

    def _is_inert(self, state: tuple, msg: int) -> bool:
        """R1718 (b): delivering ``msg`` now or in the next step gives the same recipient after this step.

        For every subset of the recipient's other optional messages (each delivered or not in this
        step, the overdue ones always), its turn with and without ``msg`` reads only its own part,
        sends the same messages, shows the same violation and ends in states that differ by the
        filing of ``msg`` alone; its settle is then disabled on its own part either way; and filing
        changes no replica.
        """
        r = self.msgs[msg][3]
        t = state[_T]
        deliverable, _ = self._get_deliverable(t, state[_FLIGHT])
        deadline = t - self.max_delay
        mine = [k for k in deliverable if k != msg and self.msgs[k][3] == r]
        must = [k for k in mine if self.msgs[k][0] <= deadline]
        may = [k for k in mine if self.msgs[k][0] > deadline]
        key = (t, state[_A + r], state[_WORLD], state[_FAULTS], tuple(must), tuple(may), msg)
        hit = self._inert.get(key)
        if hit is not None:
            return hit
        self._inert[key] = False
        if len(may) > 7:
            return False
        code0 = state[_A + r]
        for size in range(len(may) + 1):
            for extra in combinations(may, size):
                a = code0
                for k in must + list(extra):
                    a = self._deliver(a, k, r)[0]
                a_m, _, replicas = self._deliver(a, msg, r)
                if replicas:
                    return False
                without = self._hypothetical_turn(state, r, a)
                with_m = self._hypothetical_turn(state, r, a_m)
                if without is None or with_m is None:
                    return False
                if (without[1], without[2], without[3]) != (with_m[1], with_m[2], with_m[3]):
                    return False
                after = without[0][0][1] if without[0] else a
                after_m = with_m[0][0][1] if with_m[0] else a_m
                if self._deliver(after, msg, r)[0] != after_m:
                    return False
                for code in (after, after_m):
                    probe = state[:_A + r] + (code,) + state[_A + r + 1:]
                    enabled, own = self._settle_info(probe, r)
                    if enabled or not own:
                        return False
        self._inert[key] = True
        return True

    def _hypothetical_turn(self, state: tuple, r: int, code: int) -> tuple | None:
        """R1718: agent r's turn with part ``code`` in this step, if it reads only its own part."""
        probe = (state[_T], PHASE_TURNS, 0) + state[_FLIGHT:_A + r] + (code,) + state[_A + r + 1:]
        result = self._run_local(TURN, probe, r)
        if result[4] or result[5]:
            return None
        return result

    def forget_before(self, t: int) -> None:
        """R1716: memos keyed by a step below every queued state's step can never be used again."""
        for memo in (self._local, self._enabled):
            for old in [k for k in memo if k < t]:
                del memo[old]
        self._inert = {k: v for k, v in self._inert.items() if k[0] >= t}
        self._deliverable = {k: v for k, v in self._deliverable.items() if k[0] >= t}
