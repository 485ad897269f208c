"""CCP, the coordination-based cooperation protocol: the names in its tables, as code.

Each ``event_*``, ``guard_*``, ``action_*`` and ``activity_*`` method implements the row field of
the same name in ``ostlab.spec.machines`` (CCP_SEARCH, CCP_COMM, CCP_MOTION).  Every agent keeps
its own knowledge in ``agent.mem``; nothing here reads another agent's memory (R502).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

from ..spec.coordination import (
    CoordinationState,
    ProblemObject,
    compute_opt,
    compute_selection,
    compute_threshold,
    process_assignment,
)
from ..spec.events import TOPIC_DECISION, TOPIC_SCHEDULE
from ..spec.search import is_sensed
from .carry import CarryLogic

if TYPE_CHECKING:
    from .configuration import Agent

__all__ = ["CCPLogic"]


def compute_coordination_start(search_ends: Iterable[int], latency: int) -> int:
    """R702: S = max_j T_j + latency over the search ends (R2034: the unsuspected ones under recovery).

    >>> compute_coordination_start([40, 52, 47], 3)
    55
    """
    return max(search_ends) + latency


class CCPLogic(CarryLogic):
    """R610-R613, R701-R710, R801-R806: CCP's events, guards, actions and activities.

    The physical bindings (reach, join, lift, arrive, the activities) come from ``CarryLogic``.
    """

    # -- set-up ------------------------------------------------------------------------------
    def init_agent(self, a: "Agent") -> None:
        """R502: an agent starts knowing the area, N, its subarea and the latency; no objects."""
        own = list(self.get_own_keys(a))
        a.mem.update(
            unfound=own,  # R404: its world: what its sensor can still find in its own subarea
            sensed=[],
            to_announce=[],
            known=set(),
            roster={},  # agent -> (search end step, position), from search_done messages (R701)
            search_end=None,
            coord_start=None,
            deadline=None,
            round=0,
            ballots={},  # round -> [(sender, key)]
            selection=None,
            replica=None,
            key_of=[],
            id_of={},
            tasks=[],
            task_index=0,
            schedule=[],
        )

    def get_own_keys(self, a: "Agent") -> tuple:
        """R402: the keys of the objects in the agent's subarea, ascending (found for all agents at once)."""
        sc = self.engine.scenario

        def compute() -> list[tuple]:
            out: list[list] = [[] for _ in range(sc.agents)]
            for o, owner in zip(sc.objects, sc.object_owners):
                out[owner].append(o.key)
            return [tuple(sorted(keys)) for keys in out]
        return sc.get_derived("own_keys", compute)[a.id]

    def begin_step(self, a: "Agent") -> None:
        """R606 (b): before its modules run, an agent senses and files its delivered messages."""
        m = a.mem
        r = self.scenario.sensor_range
        m["sensed"] = [k for k in m["unfound"] if is_sensed(a.position, (k[0], k[1]), r)] if m["unfound"] else []
        m["sensed"] = self.engine.channel.filter_sensed(a, m["sensed"])  # R524 (R2008: a sensor may miss)
        for msg in a.inbox:
            self.file_message(a, msg)

    def file_message(self, a: "Agent", msg) -> None:
        """R701-R705, R606 (b): file one delivered message into the agent's tables."""
        m = a.mem
        p = msg.payload
        if msg.kind == "found":
            m["known"].add(p["object"])
        elif msg.kind == "search_done":
            m["roster"][msg.sender] = (p["step"], p["position"])
        elif msg.kind == "select":
            m["ballots"].setdefault(p["round"], []).append((msg.sender, p["object"]))

    # -- search module (R611, R404-R405) -----------------------------------------------------
    def event_search_object_found(self, a: "Agent") -> bool:
        """R404: the sensor shows an object of the agent's own subarea it had not found."""
        return bool(a.mem["sensed"])

    def action_record_found(self, a: "Agent") -> None:
        """R404: newly sensed objects join the agent's table and wait to be announced."""
        m = a.mem
        for key in m["sensed"]:
            m["unfound"].remove(key)
            m["known"].add(key)
            m["to_announce"].append(key)
            self.emit_found(a, key)
        m["sensed"] = []

    # -- comm module (R612, R501, R701-R706) -------------------------------------------------
    def event_comm_object_found(self, a: "Agent") -> bool:
        """R501: found objects are waiting to be announced."""
        return bool(a.mem["to_announce"])

    def action_broadcast_found(self, a: "Agent") -> None:
        """R501: every found object is broadcast, one message each, in key order."""
        for key in sorted(a.mem["to_announce"]):
            self.engine.send(a, "found", {"object": key})
        a.mem["to_announce"] = []

    def action_broadcast_search_done(self, a: "Agent") -> None:
        """R701: the end of the search is broadcast with its step and the agent's position."""
        m = a.mem
        m["search_end"] = self.engine.step_no
        m["roster"][a.id] = (self.engine.step_no, a.position)
        self.engine.send(a, "search_done", {"step": self.engine.step_no, "position": a.position,
                                            "found": sum(1 for k in self.get_own_keys(a) if k in m["known"])})

    def event_all_searched(self, a: "Agent") -> bool:
        """R702: coordination starts at S = max_j T_j + latency, once all N search ends are known."""
        roster = a.mem["roster"]
        if len(roster) < self.n:
            return False
        return self.engine.step_no >= compute_coordination_start((t for t, _ in roster.values()), self.latency)

    def action_start_coordination(self, a: "Agent") -> None:
        """R702-R703: build the replica: objects by rank, CA_j = S + M * latency, loc_j from the roster."""
        m = a.mem
        keys = sorted(m["known"])
        start = self.get_coordination_start(a)
        m["coord_start"] = start
        m["key_of"] = keys
        m["id_of"] = {k: i for i, k in enumerate(keys)}
        m["replica"] = self.get_initial_replica(a)
        m["round"] = 0
        if keys:
            self._select_and_broadcast(a)

    def get_coordination_start(self, a: "Agent") -> int:
        """R702: S, the step coordination starts in (the step ``all_searched`` holds; R2022 under faults)."""
        return self.engine.step_no

    def get_initial_replica(self, a: "Agent") -> CoordinationState:
        """R703: the replica at S: objects by rank, CA_j = S + M * latency, loc_j from the roster."""
        m = a.mem
        keys = m["key_of"]
        base_cost = m["coord_start"] + self.get_coordination_length(len(keys))
        return CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost={j: base_cost for j in range(self.n)},
            location={j: tuple(m["roster"][j][1]) for j in range(self.n)},
            unscheduled=list(range(len(keys))),
            moves=self.engine.scenario.moves,
        )

    def get_decision_extra(self, a: "Agent") -> dict:
        """Extra fields a variant adds to its decision records (R1105); CCP adds none."""
        return {}

    def get_coordination_length(self, m: int) -> int:
        """R702: coordinating m objects takes m rounds of one latency each (variants override)."""
        return m * self.latency

    def get_own_selection(self, a: "Agent"):
        """R704 (1): the agent's locally cost-optimal unscheduled object on its replica."""
        return a.mem["key_of"][self.get_selection(a)]

    def _select_and_broadcast(self, a: "Agent") -> None:
        """R704 (1): select the locally cost-optimal object and broadcast it for this round."""
        m = a.mem
        m["selection"] = self.get_own_selection(a)
        m["deadline"] = self.engine.step_no + self.latency
        self.engine.send(a, "select", {"round": m["round"], "object": m["selection"]})

    def get_selection(self, a: "Agent") -> int:
        """R704 (1): the agent's selection on its own replica (an object index)."""
        return compute_selection(a.mem["replica"], a.id)

    def guard_objects_remain(self, a: "Agent") -> bool:
        return bool(a.mem["replica"].unscheduled)

    def guard_no_objects_remain(self, a: "Agent") -> bool:
        return not a.mem["replica"].unscheduled

    def event_comm_schedule_complete(self, a: "Agent") -> bool:
        """R706: the comm module sees its replica complete (its row's guard decides)."""
        return True

    def event_motion_schedule_complete(self, a: "Agent") -> bool:
        """R706: the motion module sees the comm module SCHEDULED."""
        return a.modules["comm"] == "SCHEDULED"

    def event_round_closed(self, a: "Agent") -> bool:
        """R705: round k closes at S + (k+1) * latency, when its selections have arrived."""
        if a.mem["deadline"] is None:
            return False
        return self.engine.step_no >= a.mem["deadline"]

    def action_close_round(self, a: "Agent") -> None:
        """R704-R705: Opt among the round's selections, assign the n_p cheapest, select again."""
        m = a.mem
        state: CoordinationState = m["replica"]
        ballot = [(a.id, m["selection"])] + m["ballots"].pop(m["round"], [])
        ballot.sort()
        candidates = [m["id_of"][k] for _, k in ballot if k in m["id_of"] and m["id_of"][k] in state.unscheduled]
        opt = compute_opt(state, candidates)
        threshold = compute_threshold(state, opt)
        assignment = process_assignment(state, opt)
        world = self.engine.object_by_key
        self.engine.emit(TOPIC_DECISION, {
            "step": self.engine.step_no, "agent": a.id, "round": m["round"],
            "selections": [[s, world[k].id] for s, k in ballot],
            "opt": world[m["key_of"][opt]].id, "threshold": threshold,
            "assigned": list(assignment.agents), "start": assignment.start, "finish": assignment.finish,
            **self.get_decision_extra(a),
        })
        m["round"] += 1
        m["deadline"] = None
        if state.unscheduled:
            self._select_and_broadcast(a)

    def action_adopt_schedule(self, a: "Agent") -> None:
        """R706: the finished replica gives the agent its own tasks, in schedule order."""
        m = a.mem
        state: CoordinationState = m["replica"]
        world = self.engine.object_by_key
        m["schedule"] = [(m["key_of"][x.object], x.agents, x.start, x.finish) for x in state.assignments]
        m["tasks"] = [k for k, agents, _, _ in m["schedule"] if a.id in agents]
        self.engine.emit(TOPIC_SCHEDULE, {
            "step": self.engine.step_no, "agent": a.id,
            "schedule": [{"object": world[k].id, "agents": list(ag), "start": s, "finish": f}
                         for k, ag, s, f in m["schedule"]],
            "makespan": max(state.cost.values()),
        })

    # -- motion module (R613, R801-R806) -----------------------------------------------------
    def event_next_object(self, a: "Agent") -> bool:
        return True

    def event_all_finished(self, a: "Agent") -> bool:
        return True

    def guard_has_next_object(self, a: "Agent") -> bool:
        return a.mem["task_index"] < len(a.mem["tasks"])

    def guard_no_next_object(self, a: "Agent") -> bool:
        return a.mem["task_index"] >= len(a.mem["tasks"])

    def action_finish(self, a: "Agent") -> None:
        """R806: an agent whose schedule is done enters FINISH; that step is its cost."""
        a.finish_step = self.engine.step_no

    def action_take_next_object(self, a: "Agent") -> None:
        """R802: the next object of the agent's own schedule becomes its target."""
        a.target = a.mem["tasks"][a.mem["task_index"]]

    def action_release(self, a: "Agent") -> None:
        """R804: the object is delivered; the agent turns to its next object."""
        self.process_delivery(a)
        a.mem["task_index"] += 1
        a.target = None

    # -- reporting ---------------------------------------------------------------------------
    def agent_view(self, a: "Agent") -> dict:
        target = self.engine.object_by_key[a.target].id if a.target is not None else None
        return {"id": a.id, "position": list(a.position), "state": self.engine.state_of(a.modules),
                "modules": dict(sorted(a.modules.items())), "target": target,
                "task_index": a.mem["task_index"], "waypoint": a.waypoint}

    def agent_summary(self, a: "Agent") -> dict:
        world = self.engine.object_by_key
        return {"objects": [world[k].id for k in a.mem["tasks"]], "search_end": a.mem["search_end"]}

    def run_summary(self) -> dict:
        ends = [a.mem["search_end"] for a in self.engine.agents]
        starts = [a.mem["coord_start"] for a in self.engine.agents]
        return {
            "search_time": max(ends) if all(e is not None for e in ends) else None,
            "coordination_start": starts[0] if starts and len(set(starts)) == 1 else None,
            "coordination_end": (starts[0] + self.get_coordination_length(len(self.engine.agents[0].mem["key_of"]))
                                 if starts and starts[0] is not None and len(set(starts)) == 1 else None),
        }

    # -- liveness (R905) ---------------------------------------------------------------------
    def is_active(self, a: "Agent") -> bool:
        """R905: an agent that moves or awaits a timer can still change the configuration."""
        motion, comm = a.modules["motion"], a.modules["comm"]
        if motion in ("SWEEPING", "HELPING", "MOVING"):
            return True
        if comm == "SELECTING":
            return True
        if comm in ("ANNOUNCING", "AWAITING") and len(a.mem["roster"]) == self.n:
            return True
        return False

    def detect_deadlock(self) -> dict | None:
        """R905: no message in flight and no agent active: nothing can ever happen again."""
        e = self.engine
        if e.pending or e.step_no == 0:
            return None
        final = e.protocol.module("motion").final
        live = [a for a in e.agents if a.modules["motion"] not in final]
        if not live or any(self.is_active(a) for a in live):
            return None
        return {"waiting": [{"agent": a.id, "state": a.state(e.protocol),
                             "target": e.object_by_key[a.target].id if a.target else None} for a in live]}
