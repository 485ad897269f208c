"""The configuration the engines step: run options, messages, agents, objects, the run's result (SPEC.md ch. 5-9).

Plain data, shared by the step engine (``ostlab.refimpl.engine``), its channels
(``ostlab.refimpl.channel``, ``ostlab.refimpl.faults``), the protocol logics and the fast engine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ..spec.faults import FaultSchedule
from ..spec.machines import Protocol, compute_global_state
from ..spec.scenario import ObjectKey
from ..spec.world import Cell

__all__ = ["RunOptions", "Broadcast", "Message", "Agent", "WorldObject", "RunResult"]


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


class Broadcast(Sequence):
    """R501, R1988: the recipients of a broadcast: every agent but the sender, in id order, held in O(1).

    A sequence equal to the tuple it stands for; a broadcast to N agents holds two numbers, not N - 1.

    >>> b = Broadcast(4, 1)
    >>> list(b), len(b), b[2], 1 in b, b == (0, 2, 3)
    ([0, 2, 3], 3, 3, False, True)
    """

    __slots__ = ("n", "sender")

    def __init__(self, n: int, sender: int):
        self.n = n
        self.sender = sender

    def __len__(self) -> int:
        return self.n - 1 if 0 <= self.sender < self.n else self.n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self)[i]
        k = len(self)
        if i < 0:
            i += k
        if not 0 <= i < k:
            raise IndexError("broadcast recipient index out of range")
        return i + 1 if i >= self.sender else i

    def __iter__(self):
        yield from range(min(self.sender, self.n))
        yield from range(self.sender + 1, self.n)

    def __contains__(self, j) -> bool:
        return isinstance(j, int) and 0 <= j < self.n and j != self.sender

    def __eq__(self, other) -> bool:
        if isinstance(other, Broadcast):
            return len(self) == len(other) and tuple(self) == tuple(other)
        if isinstance(other, (tuple, list)):
            return len(other) == len(self) and tuple(self) == tuple(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __repr__(self) -> str:
        return f"Broadcast(n={self.n}, sender={self.sender})"


@dataclass
class Message:
    """R501: a message: who sent it, to whom, what, when sent and when due."""

    id: int
    kind: str
    sender: int
    recipients: tuple[int, ...] | Broadcast  # R1988: a broadcast's recipients are held in O(1)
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
