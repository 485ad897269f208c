"""Faulty runs in the fast engine (SPEC.md R1913-R1918, chapter 20).

The fast engine (``ostlab.refimpl.fast.engine``) jumps over quiet steps.  A run with a fault schedule
or a fault-tolerance option has more to do than a fault-free one: agents crash, copies are dropped,
delayed, duplicated and reordered, the reliable layer acknowledges and retransmits, crash recovery
sends heartbeats and suspects agents.  ``ostlab.refimpl.fast.engine.FaultyFastEngine`` is built with the step engine's own channel object
(:class:`~ostlab.refimpl.faults.FaultyChannel` or ``ReliableChannel``, R1935) and calls it where the
step engine does (sending, step (a), the end checks), so every fault decision is the channel's; what
it adds is *when* to look:

* the layer's own steps are interesting (R1914): crash steps, heartbeat and check steps, the next
  retransmission deadline; delayed and duplicated copies are pending messages like any other;
* who runs (R1915): never a crashed agent; every live agent in a crash step; in a check step the
  agents whose suspicions grew; under ``reliable`` or ``recover`` every recipient of a message;
* motion (R1916): a crashed agent and the carriers of a dropped object freeze where they stand.

This module holds the logics; the engine is in ``ostlab.refimpl.fast.engine``.  The logic is composed
(R1913): the protocol's fast logic (analytic sensing, filing at delivery, wake-ups) over the step
logic the channel binds (``FaultyCCPLogic``, ``CCPRecoveryLogic``, ``FaultyHCPLogic``, ...), with the fast logic's shared computations that assume identical replicas
(``FAULT_FREE_ONLY``) replaced by the step logic's fault-hooked ones.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from ...spec.coordination import process_assignment
from ..ccp import compute_coordination_start
from ..configuration import Agent, Message

__all__ = ["FAULTY_FAST_PROTOCOLS", "FAULTY_MIXINS", "FaultyFastLogic", "FaultyFastCCPRounds", "get_faulty_fast_logic"]

#: R1918: protocols whose faulty runs the fast engine runs itself (the others: the step engine).
FAULTY_FAST_PROTOCOLS = frozenset({"ccp", "hcp", "ccp-coordinator", "ccp-batch"})


class FaultyFastLogic:
    """R1913, R1915, R1917: the fault hooks of a fast logic (a mixin placed before it)."""

    engine: Any  # the FaultyFastEngine (ostlab.refimpl.fast.engine)

    def begin_step(self, a: Agent) -> None:
        """R2008 on R1904's analytic sensing: a missed object is never sensed (reported once)."""
        super().begin_step(a)  # type: ignore[misc]
        a.mem["sensed"] = self.engine.channel.filter_sensed(a, a.mem["sensed"])

    def file_message(self, a: Agent, msg: Message) -> bool:
        """R1915: file as the step logic; under ``reliable`` or ``recover`` every message wakes."""
        if msg.kind == "status":  # R2033: the recovery layer's status (every one may complete a set)
            self.file_status(a, msg)  # type: ignore[attr-defined]
            return True
        wakes = super().file_message(a, msg)  # type: ignore[misc]
        return wakes or self.engine.is_tolerant

    def action_abandon(self, a: Agent) -> None:
        """R2032: an agent that abandons its object no longer targets it (R1902's target index)."""
        key = a.target
        super().action_abandon(a)  # type: ignore[misc]
        if key is not None:
            self.engine.by_target.get(key, set()).discard(a.id)

    def compute_wake(self, a: Agent, now: int) -> float:
        """R1917: the fast logic's wake-up, with the timers the fault-tolerance layers change."""
        e = self.engine
        m = a.mem
        overdue = e.channel.reliable and m.get("deadline") is not None and m["deadline"] <= now
        if overdue:  # R2022: an overdue reliable round waits for selections, not for the clock
            saved, m["deadline"] = m["deadline"], None
            try:
                w = super().compute_wake(a, now)  # type: ignore[misc]
            finally:
                m["deadline"] = saved
        else:
            w = super().compute_wake(a, now)  # type: ignore[misc]
        if e.channel.recover and a.modules["comm"] in ("ANNOUNCING", "AWAITING"):
            roster, suspects = m["roster"], m["suspected"]
            if all(j in roster or j in suspects for j in range(e.scenario.agents)):
                alive = [t for j, (t, _) in roster.items() if j not in suspects]
                if alive:  # R2034: S from the unsuspected search ends
                    w = min(w, max(compute_coordination_start(alive, e.scenario.latency), now + 1))
        return w


class FaultyFastCCPRounds:
    """R1917: CCP's shared rounds (R1905) while an agent's ballots are the shared ones, else its own replica.

    An agent whose every ballot so far equals its group's has the group's replica (same inputs,
    same rounds, R702-R705); at its first different ballot (a lost, late or missing selection) it
    takes a replica of its own, the group's initial one with the group's first rounds replayed,
    and decides on it as the step logic does from then on.
    """

    step_logic: type

    def action_start_coordination(self, a: Agent) -> None:
        m = a.mem
        if m.get("suspected"):  # R2034: a replica without the suspected agents: the step logic's
            m["group"] = None
            return self.step_logic.action_start_coordination(self, a)
        return super().action_start_coordination(a)  # type: ignore[misc]

    def get_selection(self, a: Agent) -> int | None:
        """R704 (1) on the agent's own replica, vectorised: the least (C_ij, i) over unscheduled i."""
        m = a.mem
        state = m["replica"]
        if not state.unscheduled:
            return None
        keys = m["key_of"]
        if m.get("key_xy") is None or m["key_xy"][0] is not keys:  # the object locations, once per table
            m["key_xy"] = (keys, np.array([k[0] for k in keys], dtype=np.int64),
                           np.array([k[1] for k in keys], dtype=np.int64))
        _, lx, ly = m["key_xy"]
        u = np.array(state.unscheduled, dtype=np.int64)
        x, y = state.location[a.id]
        reach = (np.add if state.moves == 4 else np.maximum)(np.abs(lx[u] - x), np.abs(ly[u] - y))  # R106: C_ij - CA_j
        return int(u[int(reach.argmin())])  # the first least entry: the least i (unscheduled ascends)

    def action_close_round(self, a: Agent) -> None:
        m = a.mem
        g = m["group"]
        if g is not None:
            k = m["round"]
            if sorted([(a.id, m["selection"])] + m["ballots"].get(k, [])) == g.get_round(k)[0]:
                return super().action_close_round(a)  # type: ignore[misc]
            m["replica"], m["group"] = self.get_group_replica(a, g, k), None
        return self.step_logic.action_close_round(self, a)

    def get_group_replica(self, a: Agent, g: Any, k: int) -> Any:
        """R1917: the group's replica before round ``k``: its initial one with rounds 0 .. k-1 replayed."""
        replica = self.get_initial_replica(a)  # type: ignore[attr-defined]
        for r in range(k):
            process_assignment(replica, g.get_round(r)[1])
        return replica


def _on_own_replica(name: str) -> Any:
    """R1917: ``name`` of the fast logic while on the group's replica, else of the step logic."""

    def method(self: FaultyFastCCPRounds, a: Agent) -> Any:
        if a.mem["group"] is None:
            return getattr(self.step_logic, name)(self, a)
        return getattr(super(FaultyFastCCPRounds, self), name)(a)

    method.__name__ = name
    method.__doc__ = f"R1917: {name} on the group's replica or on the agent's own."
    return method


for _name in ("_select_and_broadcast", "get_own_selection", "guard_objects_remain", "guard_no_objects_remain",
              "action_adopt_schedule"):
    setattr(FaultyFastCCPRounds, _name, _on_own_replica(_name))
del _name

#: R1917: the fault-aware fast pieces of a protocol, placed before its fast logic.
FAULTY_MIXINS: dict[str, tuple[type, ...]] = {"ccp": (FaultyFastCCPRounds,)}


@lru_cache(maxsize=None)
def get_faulty_fast_logic(fast: type, step: type, mixins: tuple[type, ...] = ()) -> type:
    """R1913: ``fast``'s sensing, filing and wake-ups over ``step``'s fault-hooked decisions.

    ``step`` is the logic class the channel binds (``channel.get_logic``, R521); every name in
    ``fast.FAULT_FREE_ONLY`` is taken from it, so no shared computation assumes equal replicas.

    >>> from ostlab.refimpl.ccp import CCPLogic
    >>> from ostlab.refimpl.fast.engine import FastCCPLogic
    >>> cls = get_faulty_fast_logic(FastCCPLogic, CCPLogic)
    >>> cls.action_close_round is CCPLogic.action_close_round, cls.compute_wake is FaultyFastLogic.compute_wake
    (True, True)
    """
    body = {name: getattr(step, name) for name in getattr(fast, "FAULT_FREE_ONLY", ())
            if not any(hasattr(x, name) for x in mixins)}
    body["__doc__"] = f"R1913: {fast.__name__} under faults, deciding as {step.__name__}."
    body["step_logic"] = step
    return type(f"Faulty{fast.__name__}", (FaultyFastLogic, *mixins, fast, step), body)
