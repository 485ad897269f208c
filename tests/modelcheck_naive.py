"""A deliberately naive explorer of a checker model, for the completeness tests only (SPEC.md R1722).

Written again from the text of R1702-R1705, sharing no successor code with the checker: neither
``ostlab.properties._compact``/``_search`` nor the model's ``actions``/``apply``/``process_*``/
``is_terminal``.  It takes from the model only what R1702 leaves to the protocol: filing a message
into its recipient (``_file``), sensing (``_sense``), running one module to a fixpoint
(``_run_module``), whether a motion row is enabled (``_enabled_row``), the move phase (``_move``),
the liveness of an agent (``_is_live``, R905/R1335), the final motion states and the step budget,
and R1703's frozen form (``thaw``/``freeze``) so its states can be compared with the checker's.
It copies the whole configuration for every successor and keeps every state: slow on purpose.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class NaiveResult:
    """What the naive explorer found: every state, the terminal ones, and the violation kinds seen."""

    states: set = field(default_factory=set)
    terminals: set = field(default_factory=set)
    kinds: set = field(default_factory=set)

    @property
    def verdict(self) -> str:
        return "ok" if not self.kinds else ",".join(sorted(self.kinds))


def _prefix_conflict(seqs: list) -> bool:
    """R1705 (consistency): some two replicas' assignment sequences are not prefixes of one another."""
    for x in seqs:
        for y in seqs:
            n = min(len(x), len(y))
            if list(x[:n]) != list(y[:n]):
                return True
    return False


def _judge(model, c: dict) -> str | bool:
    """R1704, read again: at the start of a step, terminal (True), a violation kind, or False."""
    final = [a.modules[2] in model.final_motion for a in c["agents"]]
    if all(final):
        return "termination" if any(not o[3] for o in c["objects"]) else True
    if c["t"] > model.budget:
        return "termination"
    if not c["inflight"] and not any(model._is_live(c, a) for a, f in zip(c["agents"], final) if not f):
        return "deadlock"
    return False


def _step(model, frozen: tuple, change) -> tuple[tuple, str | None]:
    """One successor: a fresh copy of the configuration, changed by ``change``; and the violation kind it shows."""
    c = model.thaw(frozen)
    model._violation = None
    change(c)
    kind = model._violation.kind if model._violation is not None else None
    if kind is None and _prefix_conflict([a.replica.assignments for a in c["agents"] if a.replica is not None]):
        kind = "consistency"
    return model.freeze(c), kind


def naive_successors(model, frozen: tuple) -> list[tuple[tuple, str | None]]:
    """R1702, read again: every successor of a configuration."""
    t, phase, turned = frozen[0], frozen[1], frozen[2]
    inflight = frozen[3]
    n = len(frozen[4])
    out = []
    if phase == 0:  # (1) deliveries: a message sent in step s arrives in any step s+1 .. s+D, one at a time
        for m in sorted(set(inflight)):
            if t >= m[0] + 1:
                def deliver(c, m=m):
                    c["inflight"].remove(m)
                    model._file(c, m)
                    c["turned"] = (-1,)  # R1703: the step has begun
                out.append(_step(model, frozen, deliver))
        if all(t < m[0] + model.max_delay for m in inflight):  # nothing must arrive in this step any more
            def begin_turns(c):
                c["phase"], c["turned"] = 1, ()
            out.append(_step(model, frozen, begin_turns))
    elif phase == 1:  # (2) each agent takes its turn once, in any order: sense, then search, motion, comm
        for j in range(n):
            if j in turned:
                continue
            def turn(c, j=j):
                a = c["agents"][j]
                model._sense(c, a)
                model._run_module(c, a, "search")
                model._run_module(c, a, "motion")
                model._run_module(c, a, "comm")
                done = tuple(sorted(set(c["turned"]) | {j}))
                c["phase"], c["turned"] = (2, ()) if len(done) == n else (1, done)
            out.append(_step(model, frozen, turn))
    else:  # (3) settle: any agent with an enabled motion row, in any order; (4) then the move, and time advances
        c = model.thaw(frozen)
        ready = [a.id for a in c["agents"] if model._enabled_row(c, a, "motion") is not None]
        for j in ready:
            out.append(_step(model, frozen, lambda c, j=j: model._run_module(c, c["agents"][j], "motion")))
        if not ready:
            def move(c):
                model._move(c)
                c["t"] += 1
                c["phase"], c["turned"] = 0, ()
            out.append(_step(model, frozen, move))
    return out


def naive_explore(model, limit: int = 200_000) -> NaiveResult:
    """Every configuration reachable from the initial one (R1706's search without its stops), and what it shows."""
    result = NaiveResult()
    start = model.initial()
    result.states.add(start)
    queue = deque([start])
    while queue:
        frozen = queue.popleft()
        if frozen[1] == 0 and frozen[2] == ():
            end = _judge(model, model.thaw(frozen))
            if end is True:
                result.terminals.add(frozen)
                continue
            if end:
                result.kinds.add(end)
                continue
        for nxt, kind in naive_successors(model, frozen):
            if kind is not None:
                result.kinds.add(kind)
                continue  # the checker stops a path at its violation
            if nxt not in result.states:
                result.states.add(nxt)
                queue.append(nxt)
                if len(result.states) > limit:
                    raise AssertionError(f"the naive explorer passed {limit} states")
    return result
