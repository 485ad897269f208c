"""The event vocabulary every implementation reports (SPEC.md chapter 11, R1101-R1110).

An implementation (ours or anyone's) reports what happens as ``(topic, step, record)`` triples
to an :class:`EventSink`.  Records are plain JSON-ready dicts whose shapes are fixed here and by
the JSON Schemas in ``spec/schemas/``; ``ostlab.traces`` writes them to MCAP.
"""

from __future__ import annotations

from typing import Protocol

__all__ = [
    "TOPICS",
    "TOPIC_FSA",
    "TOPIC_SENT",
    "TOPIC_DELIVERED",
    "TOPIC_OBJECT",
    "TOPIC_DECISION",
    "TOPIC_SCHEDULE",
    "TOPIC_KEYFRAME",
    "TOPIC_SUMMARY",
    "TOPIC_FAULT",
    "EventSink",
    "get_delivered_emitter",
    "get_fsa_emitter",
    "ListSink",
    "NullSink",
    "VERDICTS",
]

TOPIC_FSA = "fsa"  # R1102: {step, agent, module, from, event, to}
TOPIC_SENT = "message_sent"  # R1103: {step, id, kind, from, to, deliver_at, payload}
TOPIC_DELIVERED = "message_delivered"  # R1103: {step, id, kind, from, to}
TOPIC_OBJECT = "object"  # R1104: {step, object, event, agents, position}
TOPIC_DECISION = "decision"  # R1105: {step, agent, round, selections, opt, threshold, assigned, start, finish}
TOPIC_SCHEDULE = "schedule"  # R1105: {step, agent, schedule, makespan}
TOPIC_KEYFRAME = "keyframe"  # R1106: {step, agents, objects}
TOPIC_SUMMARY = "summary"  # R1107: {verdict, terminated, makespan, ...}
TOPIC_FAULT = "fault"  # R2015: {step, fault, ...fields of the fault kind}

#: R1101: every topic, in the order a step emits them when several occur together.
TOPICS = (TOPIC_KEYFRAME, TOPIC_DELIVERED, TOPIC_FSA, TOPIC_OBJECT, TOPIC_SENT, TOPIC_DECISION,
          TOPIC_SCHEDULE, TOPIC_SUMMARY, TOPIC_FAULT)

#: R904: how a run ends.
VERDICTS = ("finished", "stranded", "deadlock", "did_not_terminate")


class EventSink(Protocol):
    """R1101: where an implementation reports events; it never writes files itself."""

    def emit(self, topic: str, step: int, record: dict) -> None:
        """Report one event of ``topic`` that happened in ``step``."""


def get_delivered_emitter(sink: object):
    """TRACE.md R1280: the sink's ``emit_delivered(step, msg_id, kind, sender, recipients)``, if it has one
    (else None: the engine emits each ``message_delivered`` record itself).

    One call stands for the records ``{step, id: msg_id, kind, from: sender, to: r}`` of every ``r`` of
    ``recipients`` in order (R1103; no ``copy`` field), exactly as that many :meth:`EventSink.emit` calls.
    """
    return getattr(sink, "emit_delivered", None)


def get_fsa_emitter(sink: object):
    """TRACE.md R1281: the sink's ``emit_fsa(step, agent, module, source, event, to, target)``, if it has one
    (else None: the engine builds each ``fsa`` record and calls :meth:`EventSink.emit`).

    One call stands for the record ``{step, agent, module, from: source, event, to}`` (R1102), with
    ``target`` (an object id or None) as its ``target`` field when ``module`` is ``motion`` (R1215;
    ignored otherwise), exactly as the :meth:`EventSink.emit` of that record.
    """
    return getattr(sink, "emit_fsa", None)


class ListSink:
    """Collects every event in memory, in emission order."""

    def __init__(self) -> None:
        self.events: list[tuple[str, int, dict]] = []

    def emit(self, topic: str, step: int, record: dict) -> None:
        self.events.append((topic, step, record))

    def of(self, topic: str) -> list[dict]:
        """The records of one topic."""
        return [r for t, _, r in self.events if t == topic]


class NullSink:
    """Discards every event."""

    def emit(self, topic: str, step: int, record: dict) -> None:  # noqa: D401
        return None
