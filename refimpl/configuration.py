"""The configuration the engines step: run options, messages, agents, objects, the run's result (SPEC.md ch. 5-9).

Plain data, shared by the step engine (``ostlab.refimpl.engine``), its channels
(``ostlab.refimpl.channel``, ``ostlab.refimpl.faults``), the protocol logics and the fast engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..spec.faults import FaultSchedule
from ..spec.machines import Protocol, compute_global_state
from ..spec.scenario import ObjectKey
from ..spec.world import Cell

__all__ = ["RunOptions", "Message", "Agent", "WorldObject", "RunResult"]


@dataclass(frozen=True)
class RunOptions:
    """Run configuration besides the scenario (protocol, keyframe interval, budget, options)."""

    protocol: str = "ccp"
    keyframe_interval: int = 100
    budget: int | None = None
    extra: tuple[tuple[str, Any], ...] = ()  # protocol options as sorted (name, value) pairs
    faults: FaultSchedule | None = None  # R2002: the run's fault schedule (chapter 20)

    def option(self, name: str, default: Any = None) -> Any:
        return dict(self.extra).get(name, default)

    def to_json(self) -> dict:
        out = {"protocol": self.protocol, "keyframe_interval": self.keyframe_interval,
               "budget": self.budget, "options": {k: v for k, v in self.extra}}
        if self.faults is not None:
            out["faults"] = self.faults.to_json()  # R2017: recorded so a faulty run replays exactly
        return out


@dataclass
class Message:
    """R501: a message: who sent it, to whom, what, when sent and when due."""

    id: int
    kind: str
    sender: int
    recipients: tuple[int, ...]
    payload: dict
    sent_at: int
    deliver_at: int
    copy: int = 0  # R2010: 0 the original, k >= 1 the k-th duplicate (fault injection only)
    seq: Any = None  # R2020: the reliable layer's sequence number(s)


@dataclass
class WorldObject:
    """R801: an object in the world: where it is and whether it was lifted or delivered."""

    id: int
    key: ObjectKey
    location: Cell
    destination: Cell
    agents_needed: int
    position: Cell
    lifted: bool = False
    moved: bool = False
    delivered: bool = False
    owner: int = 0


@dataclass
class Agent:
    """R502: one agent: its body (position) and its own knowledge; nothing is shared."""

    id: int
    position: Cell
    path: list[Cell]
    waypoint: int = 0
    modules: dict[str, str] = field(default_factory=dict)
    inbox: list[Message] = field(default_factory=list)
    mem: dict[str, Any] = field(default_factory=dict)  # protocol-private knowledge
    target: ObjectKey | None = None  # the object its motion module works on (R802)
    finish_step: int | None = None

    def state(self, protocol: Protocol) -> str:
        """R605: the agent's global state."""
        m = self.modules
        return compute_global_state(protocol, m["search"], m["comm"], m["motion"])


@dataclass
class RunResult:
    """What a run ended with: the summary record and the final engine."""

    summary: dict
    engine: Any  # the engine (``ostlab.refimpl.engine.Engine``) in its final configuration

    @property
    def verdict(self) -> str:
        return self.summary["verdict"]
