"""The protocols' own rules under faults (SPEC.md chapter 20): the logics a faulty channel binds.

The protocol logics (``ccp.py``, ``hcp.py``, ``ccp_variants.py``) state the protocols over the
perfect channel of chapter 5 and know nothing of faults.  What a protocol does differently when
copies may be lost, late, duplicated or reordered, or agents crash, is here, as subclasses that the
faulty channel and the reliable layer bind instead (R2070-R2074, ``ostlab.refimpl.faults``):

* CCP (R2051, R2022): a duplicated selection is counted once; S by its formula (R702), not by the
  step ``all_searched`` happened to hold in; under the reliable layer a round closes when every
  live agent's selection is in (R2022);
* ccp-coordinator (R2058): a result that does not fit the replica is set aside;
* HCP (R2059): a duplicated copy, and a duplicated answer, are filed once; a stray answer is dropped;
* crash recovery (R2030-R2037): :class:`CCPRecoveryLogic`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, Any

from ..spec.coordination import CoordinationState, Problem, ProblemAgent, ProblemObject, compute_schedule
from ..spec.events import TOPIC_SCHEDULE
from ..spec.variants import is_result_consistent
from ..spec.world import get_distance
from .ccp import CCPLogic, compute_coordination_start
from .ccp_variants import BatchLogic, CoordinatorLogic
from .hcp import HCPLogic

if TYPE_CHECKING:
    from .configuration import Agent, Message

__all__ = ["FaultyCCPLogic", "FaultyCoordinatorLogic", "FaultyBatchLogic", "FaultyHCPLogic", "ReliableCCPLogic",
           "CCPRecoveryLogic", "get_faulty_logic", "get_reliable_logic"]


class FaultyCCPMixin:
    """R2051, R2022: CCP's rules that only faults exercise (placed before a CCP logic)."""

    engine: Any
    latency: int

    def file_message(self, a: "Agent", msg: "Message") -> Any:
        """R2051: a selection already in its round's ballot (a duplicated copy) is counted once."""
        if msg.kind == "select":
            p = msg.payload
            if (msg.sender, p["object"]) in a.mem["ballots"].get(p["round"], ()):
                return None
        return super().file_message(a, msg)  # type: ignore[misc]

    def get_coordination_start(self, a: "Agent") -> int:
        """R2022, R702: S by its formula, max_j T_j + latency (a late ``search_done`` may pass it)."""
        return compute_coordination_start((t for t, _ in a.mem["roster"].values()), self.latency)


class FaultyCCPLogic(FaultyCCPMixin, CCPLogic):
    """R2051, R2022: CCP under channel faults and crashes."""


class FaultyCoordinatorLogic(CoordinatorLogic, FaultyCCPLogic):
    """R2058: ccp-coordinator under faults: a result that does not fit the replica is set aside."""

    def is_result_usable(self, state: CoordinationState, i: int | None, result: dict) -> bool:
        """R2058: a lost or late selection can make a result name an object the replica scheduled."""
        return (i is not None and i in state.unscheduled
                and is_result_consistent(state, i, tuple(result["agents"]), result["start"], result["finish"]))


class FaultyBatchLogic(BatchLogic, FaultyCCPLogic):
    """R2051, R2022: ccp-batch under faults (CCP's rules under faults, batch by batch)."""


class FaultyHCPMixin:
    """R2059: HCP's rules that only faults exercise (placed before an HCP logic)."""

    def file_message(self, a: "Agent", msg: "Message") -> Any:
        """R2059: a duplicated copy is filed once, and so is a duplicated answer."""
        m = a.mem
        seen_ids = m.setdefault("messages_seen", set())
        if msg.id in seen_ids:
            return None
        seen_ids.add(msg.id)
        if msg.kind in ("accept", "release"):
            answer = (msg.sender, msg.kind, msg.payload["attempt"], msg.payload.get("object"))
            seen = m.setdefault("answers_seen", set())
            if answer in seen:
                return None
            seen.add(answer)
        return super().file_message(a, msg)  # type: ignore[misc]

    def _answer(self, a: "Agent", kind: str) -> bool:
        """R2059: answers that match no offer or partnership of the agent (lost, late, duplicated) are stray."""
        m = a.mem
        want = self.get_wanted_answer(a)  # type: ignore[attr-defined]
        while m["answers"] and want != (m["answers"][0][0], m["answers"][0][2]):
            m["answers"].pop(0)
        return super()._answer(a, kind)  # type: ignore[misc]


class FaultyHCPLogic(FaultyHCPMixin, HCPLogic):
    """R2059: HCP under channel faults and crashes."""


class ReliableCCPMixin:
    """R2022: under the reliable layer a CCP round closes once due and every live agent's selection is in."""

    engine: Any

    def event_round_closed(self, a: "Agent") -> bool:
        """R2022: the reliable layer's round end (selections are late, never lost)."""
        return self.engine.channel.is_round_complete(a)


#: R2070: the logic a faulty channel binds for each protocol logic.
FAULTY_LOGICS: dict[type, type] = {CCPLogic: FaultyCCPLogic, CoordinatorLogic: FaultyCoordinatorLogic,
                                   BatchLogic: FaultyBatchLogic, HCPLogic: FaultyHCPLogic}


@lru_cache(maxsize=None)
def get_faulty_logic(logic: type) -> type:
    """R2070: the logic bound under faults: ``logic`` over its protocol's rules under faults.

    >>> get_faulty_logic(CCPLogic).__name__, get_faulty_logic(FaultyCCPLogic) is FaultyCCPLogic
    ('FaultyCCPLogic', True)
    """
    if logic in FAULTY_LOGICS:
        return FAULTY_LOGICS[logic]
    if any(issubclass(logic, f) for f in FAULTY_LOGICS.values()):
        return logic  # already the logic under faults
    for base in logic.__mro__:  # a subclass of a protocol logic: over its nearest protocol's rules
        if base in FAULTY_LOGICS:
            faulty = FAULTY_LOGICS[base]
            return type(f"Faulty{logic.__name__}", (logic, faulty), {"__doc__": faulty.__doc__})
    return logic


@lru_cache(maxsize=None)
def get_reliable_logic(logic: type) -> type:
    """R2071: the logic bound under the reliable layer: CCP's round end of R2022 over ``logic``.

    >>> get_reliable_logic(FaultyCCPLogic) is ReliableCCPLogic, get_reliable_logic(FaultyHCPLogic) is FaultyHCPLogic
    (True, True)
    """
    if logic is FaultyCCPLogic:
        return ReliableCCPLogic
    if not issubclass(logic, CCPLogic):
        return logic  # the reliable layer is defined for ccp only (the channel refuses the run, R2072)
    return type(f"Reliable{logic.__name__}", (ReliableCCPMixin, logic), {"__doc__": ReliableCCPMixin.__doc__})


class ReliableCCPLogic(ReliableCCPMixin, FaultyCCPLogic):
    """R2022: CCP over the reliable layer."""


class CCPRecoveryLogic(FaultyCCPLogic):
    """R2032-R2036: CCP whose survivors detect crashes by heartbeats and re-coordinate."""

    def init_agent(self, a: "Agent") -> None:
        super().init_agent(a)
        a.mem.update(suspected=[], missed_beat={}, accounted=[], epoch=0, statuses={}, lifted=[], unrecoverable=[],
                     unassignable=[])

    def begin_step(self, a: "Agent") -> None:
        """R2033: status messages are filed by epoch and sender."""
        super().begin_step(a)
        for msg in a.inbox:
            self.file_status(a, msg)

    def file_status(self, a: "Agent", msg: "Message") -> bool:
        """R2033: a status message is filed by epoch and sender; False for any other message."""
        if msg.kind != "status":
            return False
        a.mem["statuses"].setdefault(msg.payload["epoch"], {})[msg.sender] = msg.payload
        return True

    def _pending(self, a: "Agent") -> bool:
        """R2032: the agent knows of a crash its current schedule does not account for."""
        m = a.mem
        return any(j not in m["accounted"] for j in m["suspected"])

    # -- search end and coordination without the crashed (R2034) ----------------------------------
    def event_all_searched(self, a: "Agent") -> bool:
        """R2034: every agent has reported its search end or is suspected; S from the reported ends."""
        m = a.mem
        roster = m["roster"]
        if any(j not in roster and j not in m["suspected"] for j in range(self.n)):
            return False
        alive = [t for j, (t, _) in roster.items() if j not in m["suspected"]]
        return self.engine.step_no >= compute_coordination_start(alive, self.latency)

    def action_start_coordination(self, a: "Agent") -> None:
        """R2034: the replica leaves out suspected agents and objects that need more agents than remain."""
        m = a.mem
        suspects = set(m["suspected"])
        if not suspects:
            return super().action_start_coordination(a)
        agents = [j for j in range(self.n) if j not in suspects]
        keys = sorted(m["known"])
        m["unassignable"] = [k for k in keys if k[4] > len(agents)]
        keys = [k for k in keys if k[4] <= len(agents)]
        start = self.engine.step_no  # R2034: the step it starts in, the same for every survivor
        base_cost = start + len(keys) * self.latency
        m["coord_start"] = start
        m["key_of"] = keys
        m["id_of"] = {k: i for i, k in enumerate(keys)}
        m["accounted"] = sorted(suspects)
        m["replica"] = CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost={j: base_cost for j in agents},
            location={j: tuple(m["roster"][j][1]) for j in agents},
            unscheduled=list(range(len(keys))),
            moves=self.engine.scenario.moves,
        )
        m["round"] = 0
        if keys:
            self._select_and_broadcast(a)

    def action_lift(self, a: "Agent") -> None:
        super().action_lift(a)
        a.mem["lifted"].append(a.target)

    # -- detection and abandoning (R2032) -------------------------------------------------------
    def event_crash_detected(self, a: "Agent") -> bool:
        """R2032: a crash not yet accounted for is known, or a re-coordination is under way."""
        return self._pending(a) or a.modules["comm"] == "RECOVERING"

    def event_comm_crash_detected(self, a: "Agent") -> bool:
        return self._pending(a)

    def guard_holds_dropped(self, a: "Agent") -> bool:
        """R2032: a carrier abandons its object only if a crashed fellow carrier dropped it."""
        return self.engine.channel.is_holding_dropped(a)

    def event_motion_schedule_complete(self, a: "Agent") -> bool:
        return super().event_motion_schedule_complete(a) and not self._pending(a)

    def action_abandon(self, a: "Agent") -> None:
        """R2032: the agent lets go of its current object and stands still until re-coordinated."""
        e = self.engine
        if a.target is not None and a.modules["motion"] in ("WAITING", "MOVING"):
            e.committed[a.target] = e.committed.get(a.target, 0) - 1
            if a.modules["motion"] == "MOVING":
                e.object_by_key[a.target].lifted = False
        a.target = None

    # -- status and re-coordination (R2033, R2035) ----------------------------------------------
    def _status(self, a: "Agent") -> dict:
        e = self.engine
        m = a.mem
        pos, free = a.position, e.step_no
        if a.modules["motion"] == "MOVING" and a.target is not None:
            dest = (a.target[2], a.target[3])
            free = e.step_no + get_distance(pos, dest, e.scenario.moves)
            pos = dest
        return {"epoch": m["epoch"], "position": pos, "free_at": free, "done": sorted(m["lifted"])}

    def action_broadcast_status(self, a: "Agent") -> None:
        """R2033: the agent tells the others where and when it is free and what it has lifted."""
        st = self._status(a)
        a.mem["statuses"].setdefault(st["epoch"], {})[a.id] = st
        self.engine.send(a, "status", st)

    def event_statuses_complete(self, a: "Agent") -> bool:
        """R2035: every agent not suspected has sent its status of this epoch."""
        m = a.mem
        got = m["statuses"].get(m["epoch"], {})
        return all(j in got or j in m["suspected"] for j in range(self.n))

    def action_recoordinate(self, a: "Agent") -> None:
        """R2035: the coordination algorithm over the remaining objects and the free survivors."""
        e = self.engine
        m = a.mem
        suspects = set(m["suspected"])
        got = {j: st for j, st in m["statuses"].pop(m["epoch"]).items() if j not in suspects}
        done = {tuple(k) for st in got.values() for k in st["done"]}
        free = sorted(got)
        now = e.step_no
        remaining, unrecoverable, unassignable = [], [], []
        entries = {k: (agents, start) for k, agents, start, _ in m["schedule"]}
        excluded = set(m["unrecoverable"]) | set(m["unassignable"])
        for k in m["key_of"]:
            if k in done or k in excluded:
                continue
            agents, start = entries.get(k, ((), 0))
            if agents and all(j in suspects for j in agents) and all(start < m["missed_beat"][j] for j in agents):
                unrecoverable.append(k)  # R2035: only crashed agents could know whether it was moved
            elif k[4] > len(free):
                unassignable.append(k)
            else:
                remaining.append(k)
        m["unrecoverable"] = sorted(set(m["unrecoverable"]) | set(unrecoverable))
        m["unassignable"] = sorted(set(m["unassignable"]) | set(unassignable))
        idx = {k: i for i, k in enumerate(m["key_of"])}
        problem = Problem.build(
            objects=[ProblemObject(idx[k], (k[0], k[1]), (k[2], k[3]), k[4]) for k in remaining],
            agents=[ProblemAgent(j, tuple(got[j]["position"]), max(got[j]["free_at"], now)) for j in free],
        )
        sched = compute_schedule(problem) if remaining and free else None
        new = [(m["key_of"][x.object], x.agents, x.start, x.finish) for x in (sched.assignments if sched else ())]
        keep = m["task_index"] + (1 if a.modules["motion"] == "MOVING" and a.target is not None else 0)
        m["tasks"] = m["tasks"][:keep] + [k for k, agents, _, _ in new if a.id in agents]
        m["schedule"] = [x for x in m["schedule"] if x[0] in done] + new
        m["accounted"] = sorted(suspects)
        m["epoch"] += 1
        world = e.object_by_key
        e.emit(TOPIC_SCHEDULE, {
            "step": now, "agent": a.id, "epoch": m["epoch"],
            "schedule": [{"object": world[k].id, "agents": list(ag), "start": s, "finish": f} for k, ag, s, f in new],
            "makespan": sched.makespan if sched else now,
            "excluded": sorted(world[k].id for k in unrecoverable + unassignable),
        })

    # -- reporting -----------------------------------------------------------------------------
    def payload_to_json(self, payload: dict) -> dict:
        out = super().payload_to_json(payload)
        if "done" in out:
            out["done"] = [self.engine.object_by_key[tuple(k)].id for k in payload["done"]]
        return out

    def is_active(self, a: "Agent") -> bool:
        """R2037: an agent re-coordinating waits for statuses, not for a timer; R2034: awaiting S is active."""
        if a.modules["comm"] == "RECOVERING" and a.modules["motion"] not in ("HELPING", "MOVING"):
            return False
        m = a.mem
        if a.modules["comm"] in ("ANNOUNCING", "AWAITING") and all(j in m["roster"] or j in m["suspected"]
                                                                   for j in range(self.n)):
            return True  # R2034: awaiting S, which is known
        return super().is_active(a)

    def agent_summary(self, a: "Agent") -> dict:
        out = super().agent_summary(a)
        out["suspected"] = list(a.mem["suspected"])
        return out
