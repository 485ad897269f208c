"""A read-only view of an event stream, indexed for the trace predicates (R1602).

The view only reads ``(topic, step, record)`` triples as spec/events.py defines them, so it
works on the events of any implementation: a ``ListSink``, a trace file read through
``ostlab.traces``, or a stream produced by someone else's simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable

from ..spec.errors import InputError
from ..spec.events import (
    TOPIC_DECISION,
    TOPIC_DELIVERED,
    TOPIC_FSA,
    TOPIC_KEYFRAME,
    TOPIC_OBJECT,
    TOPIC_SCHEDULE,
    TOPIC_SENT,
    TOPIC_SUMMARY,
    TOPICS,
)
from ..spec.machines import PROTOCOLS, Protocol

__all__ = ["TraceView", "Event", "REQUIRED_FIELDS", "PROGRESS_TOPICS"]

Event = tuple[str, int, dict]

#: R1602: the fields each topic's record must carry for the predicates to read it.
REQUIRED_FIELDS: dict[str, tuple[str, ...]] = {
    TOPIC_FSA: ("agent", "module", "from", "event", "to"),
    TOPIC_SENT: ("id", "kind", "from", "to"),
    TOPIC_DELIVERED: ("id", "kind", "from", "to"),
    TOPIC_OBJECT: ("object", "event", "agents"),
    TOPIC_DECISION: ("agent", "selections", "opt", "threshold", "assigned", "start", "finish"),
    TOPIC_SCHEDULE: ("agent", "schedule"),
    TOPIC_KEYFRAME: ("agents", "objects"),
    TOPIC_SUMMARY: ("verdict",),
}

#: R1612: the topics whose events count as progress (everything but keyframes and the summary).
PROGRESS_TOPICS = frozenset(TOPICS) - {TOPIC_KEYFRAME, TOPIC_SUMMARY}


@dataclass
class TraceView:
    """R1602: the events of one run, grouped by topic, each with its position in the stream."""

    events: list[Event]
    fsa: list[tuple[int, int, dict]] = field(default_factory=list)  # (index, step, record)
    sent: dict[int, tuple[int, int, dict]] = field(default_factory=dict)  # id -> (index, step, record)
    sent_list: list[tuple[int, int, dict]] = field(default_factory=list)
    delivered: list[tuple[int, int, dict]] = field(default_factory=list)
    objects: list[tuple[int, int, dict]] = field(default_factory=list)
    decisions: dict[int, list[tuple[int, int, dict]]] = field(default_factory=dict)
    schedules: dict[int, list[tuple[int, int, dict]]] = field(default_factory=dict)
    keyframes: list[tuple[int, int, dict]] = field(default_factory=list)
    summary: dict | None = None
    summary_step: int | None = None
    last_step: int = 0

    @classmethod
    def build(cls, events: Iterable[Event]) -> "TraceView":
        """R1602: index a stream; a record lacking a field the predicates read is bad input."""
        if isinstance(events, TraceView):
            return events
        view = cls(events=[])
        for index, item in enumerate(events):
            try:
                topic, step, record = item
            except (TypeError, ValueError):
                raise InputError("is not a (topic, step, record) triple", field=f"events[{index}]") from None
            if not isinstance(step, int) or isinstance(step, bool) or not isinstance(record, dict):
                raise InputError("step must be an integer and record an object", field=f"events[{index}]")
            for name in REQUIRED_FIELDS.get(topic, ()):
                if name not in record:
                    raise InputError(f"{topic} record lacks field {name!r}", field=f"events[{index}]")
            view.events.append((topic, step, record))
            view.last_step = max(view.last_step, step)
            entry = (index, step, record)
            if topic == TOPIC_FSA:
                view.fsa.append(entry)
            elif topic == TOPIC_SENT:
                view.sent.setdefault(record["id"], entry)
                view.sent_list.append(entry)
            elif topic == TOPIC_DELIVERED:
                view.delivered.append(entry)
            elif topic == TOPIC_OBJECT:
                view.objects.append(entry)
            elif topic == TOPIC_DECISION:
                view.decisions.setdefault(record["agent"], []).append(entry)
            elif topic == TOPIC_SCHEDULE:
                view.schedules.setdefault(record["agent"], []).append(entry)
            elif topic == TOPIC_KEYFRAME:
                view.keyframes.append(entry)
            elif topic == TOPIC_SUMMARY:
                view.summary, view.summary_step = record, step
        return view

    # -- derived views ------------------------------------------------------------------------
    @property
    def protocol_name(self) -> str:
        """The protocol the summary names, else ``ccp`` (R1602)."""
        if self.summary and isinstance(self.summary.get("protocol"), str):
            return self.summary["protocol"]
        return "ccp"

    def get_protocol(self, name: str | None = None) -> Protocol | None:
        """The tables of the run's protocol, or None when this ostlab does not know it."""
        return PROTOCOLS.get(name or self.protocol_name)

    @property
    def end_step(self) -> int:
        """The step the run ended in: the summary's step, else the last step seen."""
        return self.summary_step if self.summary_step is not None else self.last_step

    def agent_transitions(self) -> dict[int, list[tuple[int, dict]]]:
        """Per agent, its global-state transitions (module ``agent``) as (step, record)."""
        out: dict[int, list[tuple[int, dict]]] = {}
        for _, step, r in self.fsa:
            if r["module"] == "agent":
                out.setdefault(r["agent"], []).append((step, r))
        return out

    def object_events(self, kind: str) -> dict[int, list[tuple[int, dict]]]:
        """Per object, its events of one kind (found, pickup, delivered) as (step, record)."""
        out: dict[int, list[tuple[int, dict]]] = {}
        for _, step, r in self.objects:
            if r["event"] == kind:
                out.setdefault(r["object"], []).append((step, r))
        return out

    def final_schedule(self, agent: int) -> list[dict] | None:
        """R1621: an agent's replica is its last schedule record (None if it reported none)."""
        recs = self.schedules.get(agent)
        return list(recs[-1][2]["schedule"]) if recs else None

    def search_positions(self) -> dict[int, tuple[int, int]]:
        """R1641: each agent's position as its ``search_done`` message reports it."""
        out = {}
        for _, _, r in self.sent_list:
            p = r.get("payload") or {}
            if r["kind"] == "search_done" and isinstance(p.get("position"), (list, tuple)):
                out.setdefault(r["from"], (int(p["position"][0]), int(p["position"][1])))
        return out


def as_int_tuple(value: Any) -> tuple[int, ...]:
    """A list of agent ids as a sorted tuple."""
    return tuple(sorted(int(v) for v in value))
