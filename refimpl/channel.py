"""The channel the engines talk to: the perfect channel (SPEC.md chapter 5, R520-R531).

An engine is built with one channel object (R520): it sends and delivers every message, says which
agents are live and which may move, whether the run is over and why it stalled, and adds its part
to the summary.  The engine's step (R606) calls these methods and nothing else of the channel; it
never asks which channel it has.  This module is the perfect channel of chapter 5 (every message
reaches every recipient exactly once, ``latency`` steps after it was sent, R503-R504); the faulty
channel and the reliable layer of chapter 20 are in ``ostlab.refimpl.faults``.
"""

from __future__ import annotations

from typing import Any, Callable

from .configuration import Agent, Message

__all__ = ["PerfectChannel", "Receive", "INF"]

#: R525: "no step": the perfect channel has no timers of its own.
INF = float("inf")

#: R523: how a channel hands a delivered copy to its recipient: ``receive(recipient, message)``.
Receive = Callable[[int, Message], Any]


class PerfectChannel:
    """R520-R531: the perfect channel: every copy is due ``latency`` steps after its send, exactly once."""

    def __init__(self, options: Any = None):
        self.options = options
        self.engine: Any = None

    # -- what the engine binds (R521) ------------------------------------------------------------
    def get_protocol(self, protocol: Any) -> Any:
        """R521: the tables the engine executes (the perfect channel changes none)."""
        return protocol

    def get_logic(self, logic: type) -> type:
        """R521: the protocol logic the engine binds to the tables (the perfect channel changes none)."""
        return logic

    def attach(self, engine: Any) -> None:
        """R521: the channel joins the engine once its agents, objects and logic exist."""
        self.engine = engine
        self.final = frozenset(engine.protocol.module("motion").final)

    # -- messages (R522-R523) -----------------------------------------------------------------------
    def send(self, msg: Message, extra: dict | None = None) -> None:
        """R522, R503: report the send, then queue the message for its due step."""
        e = self.engine
        if e.recording:
            e.report_sent(msg, extra)
        e.pending.setdefault(msg.deliver_at, []).append(msg)

    def deliver(self, due: list[Message], receive: Receive | None) -> None:
        """R523, R504: the messages due now reach their recipients, in id order, then recipient order.

        ``receive=None``: the engine knows the copies' contents already (R1907); they are only reported.
        """
        e = self.engine
        recording = e.recording
        for msg in due:
            recipients = msg.recipients
            if receive is not None:
                for r in recipients:
                    receive(r, msg)
            if recording:
                e.report_delivered_all(msg, recipients)
            e.messages_delivered += len(recipients)

    # -- agents (R524) --------------------------------------------------------------------------------
    def filter_sensed(self, a: Agent, sensed: list) -> list:
        """R524: the objects agent ``a``'s sensor reports (a perfect sensor misses none, R404)."""
        return sensed

    def live_agents(self) -> list[Agent]:
        """R524: the agents that run their modules this step (all of them)."""
        return self.engine.agents

    def is_live(self, j: int) -> bool:
        """R524: whether agent ``j`` runs (always)."""
        return True

    def may_move(self, a: Agent) -> bool:
        """R524: whether agent ``a`` performs its motion activity this step (always)."""
        return True

    def get_next_event_step(self, step: int) -> float:
        """R525: the next step at which the channel itself acts, not before ``step`` (never)."""
        return INF

    # -- the end of a run (R526-R527) ------------------------------------------------------------------
    def is_done(self) -> bool:
        """R526, R901: every agent is in a final motion state."""
        final = self.final
        return all(a.modules["motion"] in final for a in self.engine.agents)

    def detect_deadlock(self) -> dict | None:
        """R526, R904: the protocol's own account of a certain deadlock, if it has one."""
        return self.engine.logic.detect_deadlock()

    def explain(self, verdict: str, detail: dict) -> dict:
        """R527: the verdict's detail with the channel's part of its cause (the perfect channel has none)."""
        return detail

    def add_summary(self, summary: dict) -> None:
        """R527, R1107: the channel's part of the summary record (the perfect channel has none)."""
