"""Semantic, streaming comparison of two traces: the first divergence (spec/TRACE.md R1217-R1220).

Both traces are read step by step, side by side: only one step's events of each trace are in
memory at a time (plus the context window), so traces of any length compare in bounded memory.
The first divergence is the first position, in log order, where the two event sequences
differ; within that event, the first differing field in sorted-key, index order.

>>> compute_first_difference({"a": 1, "b": [1, 2]}, {"a": 1, "b": [1, 3]})
('b[1]', 2, 3)
>>> compute_first_difference({"a": 1}, {"a": 1}) is None
True
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator

from ..spec.errors import InputError
from ..spec.events import TOPICS
from .reader import TraceReader, open_trace

__all__ = ["DiffReport", "Divergence", "diff_traces", "compute_first_difference", "parse_field_pattern",
           "DIFF_FORMAT"]

DIFF_FORMAT = "ostlab-diff/1"
_MISSING = "<absent>"


def parse_field_pattern(text: str) -> tuple[str | None, tuple[str, ...]]:
    """R1218: ``[TOPIC:]a.b[2].c`` as (topic or None, path parts); ``*`` matches any key or index."""
    topic, _, path = text.rpartition(":") if ":" in text else (None, "", text)
    parts: list[str] = []
    for piece in path.replace("[", ".[").split("."):
        if not piece:
            continue
        if piece.startswith("["):
            if not piece.endswith("]") or not (piece[1:-1].isdigit() or piece[1:-1] == "*"):
                raise InputError(f"bad field path {text!r:.60}: index must be [N] or [*]", field="--ignore-field")
            parts.append(piece[1:-1])
        else:
            parts.append(piece)
    if not parts:
        raise InputError(f"bad field path {text!r:.60}: empty", field="--ignore-field")
    if topic is not None and topic not in TOPICS:
        raise InputError(f"unknown channel {topic!r} in field path; channels: {', '.join(TOPICS)}",
                         field="--ignore-field")
    return topic, tuple(parts)


def _strip(value: Any, parts: tuple[str, ...]) -> Any:
    """``value`` without the fields ``parts`` points at (a copy where something changes)."""
    if not parts:
        return value
    head, rest = parts[0], parts[1:]
    if isinstance(value, dict):
        keys = list(value) if head == "*" else [head]
        out = dict(value)
        for k in keys:
            if k in out:
                if rest:
                    out[k] = _strip(out[k], rest)
                else:
                    del out[k]
        return out
    if isinstance(value, list):
        if head == "*":
            idx = range(len(value))
        elif head.isdigit() and int(head) < len(value):
            idx = [int(head)]
        else:
            return value
        out = list(value)
        if not rest:
            return [v for i, v in enumerate(out) if i not in set(idx)]
        for i in idx:
            out[i] = _strip(out[i], rest)
        return out
    return value


def compute_first_difference(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """R1217: the first differing field of two JSON values (keys sorted, lists by index), or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                return sub, a.get(k, _MISSING), b.get(k, _MISSING)
            d = compute_first_difference(a[k], b[k], sub)
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i in range(min(len(a), len(b))):
            d = compute_first_difference(a[i], b[i], f"{path}[{i}]")
            if d is not None:
                return d
        if len(a) != len(b):
            i = min(len(a), len(b))
            return f"{path}[{i}]", a[i] if i < len(a) else _MISSING, b[i] if i < len(b) else _MISSING
        return None
    if type(a) is not type(b) or a != b:
        return path or "<record>", a, b
    return None


def _agent_of(record: dict | None) -> int | None:
    if not isinstance(record, dict):
        return None
    for key in ("agent", "from"):
        if isinstance(record.get(key), int):
            return record[key]
    return None


@dataclass
class Divergence:
    """R1217: where two traces first differ."""

    index: int  # position in the compared event sequence
    step: int
    channel: str
    agent: int | None
    field: str
    a: Any
    b: Any
    a_event: tuple[str, int, dict] | None
    b_event: tuple[str, int, dict] | None
    context: list[tuple[str, int, dict]]

    def to_json(self) -> dict:
        ev = (lambda e: None if e is None else {"channel": e[0], "step": e[1], "record": e[2]})
        return {"index": self.index, "step": self.step, "channel": self.channel, "agent": self.agent,
                "field": self.field, "a": self.a, "b": self.b, "a_event": ev(self.a_event),
                "b_event": ev(self.b_event), "context": [ev(e) for e in self.context]}


@dataclass
class DiffReport:
    """R1219: the result of :func:`diff_traces`: first divergence, per-channel counts, truncation."""

    a_path: str
    b_path: str
    first: Divergence | None
    channels: dict[str, dict[str, int]]
    truncated: dict[str, int | None]
    compared_through_step: int | None
    ignored_channels: list[str] = field(default_factory=list)
    ignored_fields: list[str] = field(default_factory=list)

    @property
    def equivalent(self) -> bool:
        """R1219: no divergence in the compared steps and the same truncation point (both complete)."""
        return self.first is None and self.truncated["a"] == self.truncated["b"]

    def to_json(self) -> dict:
        """R1220: the machine-readable report (``ostlab diff --json``)."""
        return {"format": DIFF_FORMAT, "a": self.a_path, "b": self.b_path, "equivalent": self.equivalent,
                "first_divergence": self.first.to_json() if self.first else None,
                "channels": {t: {"a": c["a"], "b": c["b"], "differ": c["differ"]} for t, c in self.channels.items()},
                "truncated": self.truncated,
                "compared_through_step": self.compared_through_step,
                "ignored": {"channels": self.ignored_channels, "fields": self.ignored_fields},
                "differing_events": sum(c["differ"] for c in self.channels.values())}

    def format_text(self) -> str:
        """R1220: the readable report."""
        from json import dumps

        def show(v: Any) -> str:
            text = v if v == _MISSING else dumps(v, sort_keys=True)
            return text if len(text) <= 200 else text[:197] + "..."

        def line(e):
            return f"    step {e[1]:>6}  {e[0]:<17} {show(e[2])}"

        out = [f"ostlab diff: A = {self.a_path}", f"              B = {self.b_path}"]
        for side, path in (("a", self.a_path), ("b", self.b_path)):
            t = self.truncated[side]
            if t is not None:
                out.append(f"  {side.upper()} is truncated after step {t}; compared through step "
                           f"{self.compared_through_step}")
        if self.first is None:
            out.append("  no divergence" + (" in the compared steps" if not self.equivalent else
                                            ": the traces are equivalent"))
        else:
            d = self.first
            who = f", agent {d.agent}" if d.agent is not None else ""
            out.append(f"  first divergence at event {d.index}: step {d.step}, channel {d.channel}{who}")
            out.append(f"    field {d.field}:  A = {show(d.a)}  B = {show(d.b)}")
            if d.context:
                out.append(f"  the {len(d.context)} event(s) before it (equal in both):")
                out.extend(line(e) for e in d.context)
            out.append("  A: " + (line(d.a_event).strip() if d.a_event else f"(no event here: A has none left in step {d.step})"))
            out.append("  B: " + (line(d.b_event).strip() if d.b_event else f"(no event here: B has none left in step {d.step})"))
        # R2281: columns named for what they count, and a legend saying how events are paired
        out.append(f"  {'channel':<18} {'events A':>9} {'events B':>9} {'same':>9} {'changed':>8} {'only A':>7} "
                   f"{'only B':>7}")
        for ch, c in self.channels.items():
            same = c["a"] - c["changed"] - c["a_only"]
            out.append(f"  {ch:<18} {c['a']:>9} {c['b']:>9} {same:>9} {c['changed']:>8} {c['a_only']:>7} "
                       f"{c['b_only']:>7}")
        out.append("  (in each step, the k-th event of a channel in A is paired with the k-th in B: same or changed;")
        out.append("   only A / only B: the events of a step beyond the other trace's number of them there)")
        if self.ignored_channels or self.ignored_fields:
            out.append(f"  ignored: channels {', '.join(self.ignored_channels) or '-'}; fields "
                       f"{', '.join(self.ignored_fields) or '-'}")
        return "\n".join(out)


class _Event:
    """One event of a compared trace: its raw JSON and, decoded on demand, its record (fields stripped)."""

    __slots__ = ("topic", "step", "raw", "_rec", "_reader", "_strip")

    def __init__(self, topic: str, step: int, raw: bytes, reader: TraceReader, strip: list):
        self.topic, self.step, self.raw = topic, step, raw
        self._rec, self._reader, self._strip = None, reader, strip

    @property
    def rec(self) -> Any:
        if self._rec is None:
            rec = self._reader.decode(self.raw, self.topic, self.step)
            for pat in self._strip:
                rec = _strip(rec, pat)
            self._rec = rec
        return self._rec

    def as_tuple(self) -> tuple[str, int, Any]:
        return self.topic, self.step, self.rec


def _is_same(x: _Event, y: _Event) -> bool:
    """R1217: equal decoded records (equal canonical bytes are a shortcut when nothing is stripped)."""
    if x.raw == y.raw and not x._strip:
        return True
    return compute_first_difference(x.rec, y.rec) is None


def _steps(reader: TraceReader, topics: tuple[str, ...], limit: int | None,
           strip: dict[str | None, list[tuple[str, ...]]]) -> Iterator[tuple[int, list[_Event]]]:
    """The trace's events grouped by step (one step in memory)."""
    group: list[_Event] = []
    current = None
    patterns = {t: strip.get(None, []) + strip.get(t, []) for t in topics}
    for topic, step, raw in reader.raw_events(topics):
        if limit is not None and step > limit:
            break
        if step != current and group:
            yield current, group
            group = []
        current = step
        group.append(_Event(topic, step, raw, reader, patterns[topic]))
    if group:
        yield current, group


def diff_traces(a_path: str, b_path: str, *, ignore_topics=(), ignore_fields=(), context: int = 3) -> DiffReport:
    """R1217-R1219: compare two traces event by event, streaming; report the first divergence.

    Parameters
    ----------
    a_path, b_path : str
        The traces.
    ignore_topics : iterable of str
        Event channels left out of the comparison (and of the counts).
    ignore_fields : iterable of str
        Field paths ``[CHANNEL:]a.b[N].c`` (``*`` for any key or index) removed before comparing.
    context : int
        How many preceding (equal) events to report with the first divergence.
    """
    if context < 0:
        raise InputError(f"context must be >= 0, got {context}", field="--context")
    unknown = sorted(set(ignore_topics) - set(TOPICS))
    if unknown:
        raise InputError(f"unknown channel {unknown[0]!r}; channels: {', '.join(TOPICS)}", field="--ignore")
    strip: dict[str | None, list[tuple[str, ...]]] = {}
    for text in ignore_fields:
        topic, parts = parse_field_pattern(text)
        strip.setdefault(topic, []).append(parts)
    topics = tuple(t for t in TOPICS if t not in set(ignore_topics))
    with open_trace(a_path) as ra, open_trace(b_path) as rb:
        ta, tb = ra.truncated_after, rb.truncated_after
        limits = [t for t in (ta, tb) if t is not None]
        limit = min(limits) if limits else None
        counts = {t: {"a": 0, "b": 0, "differ": 0, "changed": 0, "a_only": 0, "b_only": 0} for t in topics}
        window: deque = deque(maxlen=context or None)
        first: Divergence | None = None
        index = 0
        last_step = None
        ga, gb = _steps(ra, topics, limit, strip), _steps(rb, topics, limit, strip)
        sa, sb = next(ga, None), next(gb, None)
        while sa is not None or sb is not None:
            if sb is None or (sa is not None and sa[0] < sb[0]):
                step, ea, eb = sa[0], sa[1], []
                sa = next(ga, None)
            elif sa is None or sb[0] < sa[0]:
                step, ea, eb = sb[0], [], sb[1]
                sb = next(gb, None)
            else:
                step, ea, eb = sa[0], sa[1], sb[1]
                sa, sb = next(ga, None), next(gb, None)
            last_step = step
            _count(counts, ea, eb)
            _check_records(ea, eb)
            if first is None:
                for i in range(max(len(ea), len(eb))):
                    x = ea[i] if i < len(ea) else None
                    y = eb[i] if i < len(eb) else None
                    d = _compare(x, y)
                    if d is not None:
                        ctx = [e.as_tuple() for e in list(window)[-context:]] if context else []
                        ev = x or y
                        first = Divergence(index + i, ev.step, d[0], _agent_of(ev.rec), d[1], d[2], d[3],
                                           x.as_tuple() if x else None, y.as_tuple() if y else None, ctx)
                        break
                    if context:
                        window.append(x)
                index += max(len(ea), len(eb))
        return DiffReport(str(a_path), str(b_path), first, counts, {"a": ta, "b": tb},
                          limit if limit is not None else last_step, sorted(ignore_topics), list(ignore_fields))


def _compare(x, y) -> tuple[str, str, Any, Any] | None:
    """(channel, field, A value, B value) of the first difference of two events, or None."""
    if x is None or y is None:
        ev = x or y
        return ev.topic, "<event>", _MISSING if x is None else x.topic, _MISSING if y is None else y.topic
    if x.topic != y.topic:
        return x.topic, "<channel>", x.topic, y.topic
    if _is_same(x, y):
        return None
    d = compute_first_difference(x.rec, y.rec)
    return x.topic, d[0], d[1], d[2]


def _check_records(ea: list, eb: list) -> None:
    """TRACE.md R1234: every record of the step is decoded and checked against its schema, B's only where
    its bytes are not those of an A record of the same channel (equal bytes, equal verdict)."""
    for e in ea:
        e.rec
    if eb:
        seen = {(e.topic, e.raw) for e in ea}
        for e in eb:
            if (e.topic, e.raw) not in seen:
                e.rec


def _count(counts: dict, ea: list, eb: list) -> None:
    """R1219: per channel, events in A, in B, and how many differ (the k-th of a channel in a step
    against the k-th of the same channel in the same step of the other trace)."""
    by_a: dict[str, list] = {}
    by_b: dict[str, list] = {}
    for e in ea:
        by_a.setdefault(e.topic, []).append(e)
    for e in eb:
        by_b.setdefault(e.topic, []).append(e)
    for t in sorted(set(by_a) | set(by_b)):
        la, lb = by_a.get(t, []), by_b.get(t, [])
        c = counts[t]
        c["a"] += len(la)
        c["b"] += len(lb)
        changed = sum(1 for x, y in zip(la, lb) if not _is_same(x, y))
        c["changed"] += changed
        c["a_only"] += max(0, len(la) - len(lb))
        c["b_only"] += max(0, len(lb) - len(la))
        c["differ"] += changed + abs(len(la) - len(lb))
