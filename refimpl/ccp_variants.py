"""The CCP variants of paper 3.3 and 6: a coordinator agent, and batched coordination.

Both reuse CCP's search, announcement and execution (``CCPLogic``); they differ in how the
coordination rounds of chapter 7 run (SPEC.md chapter 14).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..spec.coordination import (
    Assignment,
    CoordinationState,
    ProblemObject,
    compute_opt,
    compute_threshold,
    process_assignment,
)
from ..spec.events import TOPIC_DECISION, TOPIC_SCHEDULE
from ..spec.options import parse_protocol_options
from ..spec.termination import get_search_end
from ..spec.variants import COORDINATOR, DEFAULT_BATCH_SIZE, compute_batch_trigger, is_result_consistent
from .ccp import CCPLogic

if TYPE_CHECKING:
    from .configuration import Agent

__all__ = ["CoordinatorLogic", "BatchLogic", "process_result"]


class CoordinatorLogic(CCPLogic):
    """R1410-R1415: CCP with agent 0 as the coordinator (paper 3.3)."""

    def __init__(self, engine):
        super().__init__(engine)
        parse_protocol_options("ccp-coordinator", dict(engine.options.extra))  # R1403: it takes none

    def init_agent(self, a: "Agent") -> None:
        super().init_agent(a)
        a.mem.update(results={}, decide_at=None, result_at=None, decided=False)

    def begin_step(self, a: "Agent") -> None:
        """R1411: besides CCP's messages, an agent files the coordinator's results by round."""
        super().begin_step(a)
        for msg in a.inbox:
            if msg.kind == "result":
                a.mem["results"][msg.payload["round"]] = msg.payload

    def get_coordination_length(self, m: int) -> int:
        """R1412: each of the m rounds takes two latencies: selections in, result out."""
        return 2 * m * self.latency

    def _select_and_broadcast(self, a: "Agent") -> None:
        """R1411: select as in CCP; send the selection to the coordinator only (it keeps its own)."""
        m = a.mem
        m["selection"] = self.get_own_selection(a)
        now = self.engine.step_no
        m["decide_at"] = now + self.latency
        m["result_at"] = now + 2 * self.latency
        m["decided"] = False
        if a.id != COORDINATOR:
            self.engine.send(a, "select", {"round": m["round"], "object": m["selection"]}, recipients=(COORDINATOR,))

    def guard_is_coordinator(self, a: "Agent") -> bool:
        return a.id == COORDINATOR

    def event_selections_in(self, a: "Agent") -> bool:
        """R1412: the coordinator decides round k at S + (2k+1) * latency, when all selections are in."""
        m = a.mem
        return m["result_at"] is not None and not m["decided"] and self.engine.step_no >= m["decide_at"]

    def action_decide_round(self, a: "Agent") -> None:
        """R1412: the coordinator runs steps 2-3 of the algorithm and broadcasts the result."""
        m = a.mem
        state: CoordinationState = m["replica"]
        ballot = sorted([(a.id, m["selection"])] + m["ballots"].pop(m["round"], []))
        candidates = [m["id_of"][k] for _, k in ballot if k in m["id_of"] and m["id_of"][k] in state.unscheduled]
        opt = compute_opt(state, candidates)
        threshold = compute_threshold(state, opt)
        x = process_assignment(state, opt)
        world = self.engine.object_by_key
        self.engine.emit(TOPIC_DECISION, {
            "step": self.engine.step_no, "agent": a.id, "round": m["round"],
            "selections": [[s, world[k].id] for s, k in ballot],
            "opt": world[m["key_of"][opt]].id, "threshold": threshold,
            "assigned": list(x.agents), "start": x.start, "finish": x.finish,
        })
        self.engine.send(a, "result", {"round": m["round"], "object": m["key_of"][opt], "agents": list(x.agents),
                                       "start": x.start, "finish": x.finish})
        m["decided"] = True

    def guard_round_pending(self, a: "Agent") -> bool:
        return a.mem["result_at"] is not None

    def event_result_in(self, a: "Agent") -> bool:
        """R1413: round k's result is applied at S + (2k+2) * latency, by every agent."""
        m = a.mem
        if m["result_at"] is None or self.engine.step_no < m["result_at"]:
            return False
        return a.id == COORDINATOR or m["round"] in m["results"]

    def action_apply_result(self, a: "Agent") -> None:
        """R1413: update the replica from the result (cost, location, schedule); select again."""
        m = a.mem
        state: CoordinationState = m["replica"]
        if a.id != COORDINATOR:
            r = m["results"].pop(m["round"])
            i = m["id_of"].get(r["object"])
            if self.is_result_usable(state, i, r):
                process_result(state, i, tuple(r["agents"]), r["start"], r["finish"])
        m["round"] += 1
        m["result_at"] = m["decide_at"] = None
        if state.unscheduled:
            self._select_and_broadcast(a)

    def is_result_usable(self, state: CoordinationState, i: int | None, result: dict) -> bool:
        """R1413: over the perfect channel every result fits the replica (``process_result`` checks; R2058 under faults)."""
        return True

    def guard_no_objects_remain(self, a: "Agent") -> bool:
        return not a.mem["replica"].unscheduled and a.mem["result_at"] is None


def process_result(state: CoordinationState, object_id: int, agents: tuple[int, ...], start: int,
                   finish: int) -> Assignment:
    """R1413: apply a received result: the agents' CA_j = finish, loc_j = the destination."""
    obj = state.objects[object_id]
    if not is_result_consistent(state, object_id, agents, start, finish):
        from ..spec.errors import InterpreterBug

        raise InterpreterBug(f"result for object {object_id} disagrees with the replica")
    for j in agents:
        state.cost[j] = finish
        state.location[j] = obj.destination
    state.unscheduled.remove(object_id)
    x = Assignment(object_id, agents, start, finish)
    state.assignments.append(x)
    return x


class BatchLogic(CCPLogic):
    """R1420-R1426: CCP whose coordination runs in batches during the search (paper 6)."""

    def __init__(self, engine):
        super().__init__(engine)
        given = dict(engine.options.extra)
        parse_protocol_options("ccp-batch", given)
        self.batch_size = given.get("batch_size", DEFAULT_BATCH_SIZE)

    def init_agent(self, a: "Agent") -> None:
        super().init_agent(a)
        sc = self.scenario
        a.mem.update(
            announced={},  # R1421: key -> the step its found message was sent
            batched=set(),
            batches=[],  # (start step, size)
            cost={j: get_search_end(sc, j) for j in range(self.n)},  # R1422: CA_j before any batch
            location={j: sc.sweep_paths[j][-1] for j in range(self.n)},
        )

    def begin_step(self, a: "Agent") -> None:
        """R1421: besides CCP's filing, note when each found message was sent."""
        super().begin_step(a)
        for msg in a.inbox:
            if msg.kind == "found":
                a.mem["announced"][msg.payload["object"]] = msg.sent_at

    def action_broadcast_found(self, a: "Agent") -> None:
        for key in sorted(a.mem["to_announce"]):
            a.mem["announced"][key] = self.engine.step_no
        super().action_broadcast_found(a)

    def event_comm_search_complete(self, a: "Agent") -> bool:
        return a.modules["search"] == "DONE"

    def guard_search_unannounced(self, a: "Agent") -> bool:
        return a.mem["search_end"] is None

    def _unbatched(self, a: "Agent") -> list:
        """R1421: announced(t): objects whose found message was sent at or before t - latency."""
        m = a.mem
        limit = self.engine.step_no - self.latency
        return sorted(k for k, s in m["announced"].items() if s <= limit and k not in m["batched"])

    def event_batch_due(self, a: "Agent") -> bool:
        """R1421, R1423: K announced objects wait, or the search is over and any object waits."""
        unbatched = self._unbatched(a)
        if self.event_all_searched(a):
            return bool(unbatched)
        return compute_batch_trigger(len(unbatched) + len(a.mem["batched"]), len(a.mem["batched"]),
                                     self.batch_size)

    def action_start_batch(self, a: "Agent") -> None:
        """R1422: the batch's replica: its objects by rank; CA_j = max(CA_j, B + m * latency)."""
        m = a.mem
        keys = self._unbatched(a)
        start = self.engine.step_no
        end = start + len(keys) * self.latency
        for j in m["cost"]:
            m["cost"][j] = max(m["cost"][j], end)
        m["batched"].update(keys)
        m["batches"].append((start, len(keys)))
        if m["coord_start"] is None:
            m["coord_start"] = start
        m["key_of"] = keys
        m["id_of"] = {k: i for i, k in enumerate(keys)}
        m["replica"] = CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost=m["cost"], location=m["location"], unscheduled=list(range(len(keys))), moves=self.engine.scenario.moves,
        )
        self._select_and_broadcast(a)

    def get_decision_extra(self, a: "Agent") -> dict:
        """R1428: a decision record names its batch: index, start step, objects (by id)."""
        m = a.mem
        world = self.engine.object_by_key
        start, _ = m["batches"][-1]
        return {"batch": {"index": len(m["batches"]) - 1, "start": start,
                          "objects": [world[k].id for k in m["key_of"]]}}

    def action_adopt_batch(self, a: "Agent") -> None:
        """R1424: the batch's assignments extend the agent's schedule and its own tasks."""
        m = a.mem
        state: CoordinationState = m["replica"]
        part = [(m["key_of"][x.object], x.agents, x.start, x.finish) for x in state.assignments]
        m["schedule"] = m["schedule"] + part
        m["tasks"] = m["tasks"] + [k for k, agents, _, _ in part if a.id in agents]
        self._emit_schedule(a)
        m["coord_end"] = self.engine.step_no

    def _emit_schedule(self, a: "Agent") -> None:
        m = a.mem
        world = self.engine.object_by_key
        self.engine.emit(TOPIC_SCHEDULE, {
            "step": self.engine.step_no, "agent": a.id,
            "schedule": [{"object": world[k].id, "agents": list(ag), "start": s, "finish": f}
                         for k, ag, s, f in m["schedule"]],
            "makespan": max(m["cost"].values()),
        })

    def action_finish_coordination(self, a: "Agent") -> None:
        """R1423: coordination is over; the complete schedule is reported once more."""
        m = a.mem
        if m["coord_start"] is None:
            m["coord_start"] = m["coord_end"] = self.engine.step_no
            for j in m["cost"]:
                m["cost"][j] = max(m["cost"][j], self.engine.step_no)
        self._emit_schedule(a)

    def event_batch_complete(self, a: "Agent") -> bool:
        """R1424: the comm module sees its batch complete (its row's guard decides)."""
        return True

    def event_all_scheduled(self, a: "Agent") -> bool:
        """R1423: coordination is over when the search is over and every object is in a batch."""
        return self.event_all_searched(a) and not self._unbatched(a)

    def event_tasks_ready(self, a: "Agent") -> bool:
        """R1425: an idle agent has a task to do, or knows coordination is over."""
        return self.guard_has_next_object(a) or a.modules["comm"] == "SCHEDULED"

    def event_await_batch(self, a: "Agent") -> bool:
        return True

    def guard_all_scheduled_and_done(self, a: "Agent") -> bool:
        return self.guard_no_next_object(a) and a.modules["comm"] == "SCHEDULED"

    def guard_awaiting_batch(self, a: "Agent") -> bool:
        return self.guard_no_next_object(a) and a.modules["comm"] != "SCHEDULED"

    def is_active(self, a: "Agent") -> bool:
        """R905: besides CCP's activity, a listening agent with the roster complete can still act."""
        if a.modules["comm"] == "LISTENING" and len(a.mem["roster"]) == self.n:
            return True
        if a.modules["comm"] == "LISTENING" and a.mem["announced"]:
            return True
        return super().is_active(a)

    def run_summary(self) -> dict:
        a0 = self.engine.agents[0].mem
        ends = [a.mem["search_end"] for a in self.engine.agents]
        return {
            "search_time": max(ends) if all(e is not None for e in ends) else None,
            "coordination_start": a0["coord_start"], "coordination_end": a0.get("coord_end"),
            "batches": len(a0["batches"]), "largest_batch": max((n for _, n in a0["batches"]), default=0),
            "batch_size": self.batch_size,
        }
