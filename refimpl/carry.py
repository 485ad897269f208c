"""The physical part every protocol shares: reach, join, lift, carry, deliver (R803-R804).

A protocol logic class (``CCPLogic``, ``HCPLogic``, ...) inherits these bindings so that the
physics is the same whatever decides *which* object an agent works on: an object lifts when at
least ``n_i`` agents stand WAITING for it at its location, it moves with its carriers, and it is
delivered when they stand on its destination.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..spec.events import TOPIC_OBJECT

if TYPE_CHECKING:
    from .configuration import Agent

__all__ = ["CarryLogic"]


class CarryLogic:
    """R802-R804: the shared physical bindings: targets, joining, lifting, carrying, delivery."""

    def __init__(self, engine: Any):
        self.engine = engine
        self.scenario = engine.scenario
        self.n = engine.scenario.agents
        self.latency = engine.scenario.latency

    # -- motion events and actions -----------------------------------------------------------
    def event_reach(self, a: "Agent") -> bool:
        """R802: the agent stands at its target object's location."""
        return a.position == (a.target[0], a.target[1])

    def event_enough_agents(self, a: "Agent") -> bool:
        """R803: at least n_i agents stand at the object, each WAITING for it or MOVING with it."""
        obj = self.engine.object_by_key[a.target]
        if obj.delivered or obj.position != obj.location:
            return False
        return self.engine.committed.get(a.target, 0) >= obj.agents_needed

    def action_join(self, a: "Agent") -> None:
        """R803: an agent that reaches its object waits there for it (counted among its carriers)."""
        self.engine.committed[a.target] = self.engine.committed.get(a.target, 0) + 1

    def process_unjoin(self, a: "Agent") -> None:
        """R803: an agent that stops waiting for an object no longer counts among its carriers."""
        self.engine.committed[a.target] -= 1

    def action_lift(self, a: "Agent") -> None:
        """R803: the agent grips the object; it moves with its carriers from the move phase on."""
        obj = self.engine.object_by_key[a.target]
        obj.lifted = True

    def event_arrive(self, a: "Agent") -> bool:
        """R804: the carried object is at its destination."""
        return a.position == (a.target[2], a.target[3])

    def process_delivery(self, a: "Agent") -> None:
        """R804: the object is delivered (reported once, by its first carrier to release it)."""
        obj = self.engine.object_by_key[a.target]
        if not obj.delivered:
            obj.delivered = True
            carriers = sorted(x.id for x in self.engine.agents
                              if x.target == a.target and x.modules["motion"] == "MOVING")
            self.engine.emit(TOPIC_OBJECT, {"step": self.engine.step_no, "object": obj.id, "event": "delivered",
                                            "agents": carriers, "position": list(obj.position)})
        self.engine.committed[a.target] -= 1

    # -- activities (R606 d) -----------------------------------------------------------------
    def event_search_search_complete(self, a: "Agent") -> bool:
        """R405, R1305: the sweep is complete once the agent has stood on its last waypoint."""
        return a.waypoint >= len(a.path)

    def event_search_complete(self, a: "Agent") -> bool:
        """R612-R613, R1305: the other modules see the search module DONE."""
        return a.modules["search"] == "DONE"

    def emit_found(self, a: "Agent", key) -> None:
        """R404, R1104: report that agent ``a`` found the object ``key``."""
        obj = self.engine.object_by_key[key]
        self.engine.emit(TOPIC_OBJECT, {"step": self.engine.step_no, "object": obj.id, "event": "found",
                                        "agents": [a.id], "position": list(obj.position)})

    def activity_sweep(self, a: "Agent") -> None:
        """R403, R405: move toward the next waypoint of the sweep."""
        if a.waypoint < len(a.path):
            self.engine.move_agent(a, a.path[a.waypoint])
            self.engine._advance_waypoints(a)

    def activity_go_to_object(self, a: "Agent") -> None:
        """R802: move toward the target object."""
        self.engine.move_agent(a, (a.target[0], a.target[1]))

    def activity_carry(self, a: "Agent") -> None:
        """R804: move toward the destination with the object."""
        self.engine.move_agent(a, (a.target[2], a.target[3]))

    # -- reporting ---------------------------------------------------------------------------
    def payload_to_json(self, payload: dict) -> dict:
        """Message payloads as JSON: object keys become object ids, tuples become lists."""
        out = {}
        for k, v in payload.items():
            if k == "object":
                out[k] = self.engine.object_by_key[v].id
            elif isinstance(v, tuple):
                out[k] = list(v)
            else:
                out[k] = v
        return out
