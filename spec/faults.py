"""Fault schedules: the ``ostlab-faults/1`` format, its validation and matching (SPEC.md ch. 20).

A fault schedule is data.  It lists channel faults (drop, duplicate, delay, reorder), agent faults
(crash-stop) and sensor faults (miss), explicitly or as rates drawn from a seeded generator.  It
is part of the run configuration, so a faulty run replays exactly.

>>> s = parse_fault_schedule({"format": "ostlab-faults/1", "drop": [{"kind": "select", "from": 1, "nth": 0}],
...                           "crash": [{"agent": 2, "step": 40}]})
>>> s.drop[0].selector.kind, s.crash[0].agent, s.is_empty
('select', 2, False)
>>> parse_fault_schedule(fault_schedule_to_json(s)) == s
True
>>> parse_fault_schedule({"format": "ostlab-faults/1", "drop": [{"kind": 3}]})
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: drop[0].kind: must be a message kind (a string), got 3
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from .errors import InputError, format_field
from .jsontext import get_json_text
from .validate import check_int, check_list, check_object

__all__ = [
    "FAULTS_FORMAT",
    "FAULT_LIMITS",
    "CHANNEL_FAULTS",
    "TRANSPORT_KINDS",
    "PROTOCOL_MESSAGE_KINDS",
    "MessageSelector",
    "ChannelFault",
    "Reorder",
    "Crash",
    "Miss",
    "RandomFaults",
    "FaultSchedule",
    "NO_FAULTS",
    "parse_fault_schedule",
    "fault_schedule_to_json",
    "check_fault_schedule",
    "is_selected",
    "compute_rto",
    "get_recovery_protocol",
    "is_check_step",
    "DEFAULT_HEARTBEAT",
]

#: R2030: (Choice) steps between heartbeats unless the run sets the ``heartbeat`` option.
DEFAULT_HEARTBEAT = 10

#: R2002: the format tag of a fault schedule file.
FAULTS_FORMAT = "ostlab-faults/1"

#: R2009: limits, so no schedule can make the reference allocate or wait without bound.
FAULT_LIMITS = {"entries": 100_000, "steps": 10**9, "by": 10_000, "copies": 16, "delay_max": 1_000,
                "seed": 2**63 - 1, "heartbeat": 10_000, "retries": 1_000}

#: R2003: the channel fault lists, in the order they are applied to a copy (R2010).
CHANNEL_FAULTS = ("drop", "delay", "duplicate")

#: R2020, R2030: message kinds the fault-tolerance layers add (acknowledgement, heartbeat, status).
TRANSPORT_KINDS = ("ack", "alive", "status")

#: R2004: the message kinds of each protocol (R501); a selector naming another kind is refused.
PROTOCOL_MESSAGE_KINDS: dict[str, tuple[str, ...]] = {
    "ccp": ("found", "search_done", "select"),
    "ccp-batch": ("found", "search_done", "select"),
    "ccp-coordinator": ("found", "result", "search_done", "select"),
    "hcp": ("accept", "closed", "delivered", "help", "offer", "release", "search_done"),
}

_KIND = re.compile(r"^[a-z][a-z0-9_]{0,39}$")


@dataclass(frozen=True, slots=True)
class MessageSelector:
    """R2004: which message copies a channel fault applies to."""

    message: int | None = None  # a message number (R504)
    kind: str | None = None
    sender: int | None = None  # JSON "from"
    recipient: int | None = None  # JSON "to"
    nth: int | None = None  # the nth (0-based) message matching kind / from / to, in number order

    def to_json(self) -> dict:
        out: dict[str, Any] = {}
        for name, key in (("message", "message"), ("kind", "kind"), ("sender", "from"),
                          ("recipient", "to"), ("nth", "nth")):
            value = getattr(self, name)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True, slots=True)
class ChannelFault:
    """R2005: a drop, delay (``by`` extra steps) or duplicate (``copies`` extra, ``after`` steps later)."""

    selector: MessageSelector
    by: int = 0
    copies: int = 0
    after: int = 0


@dataclass(frozen=True, slots=True)
class Reorder:
    """R2006: in ``step``, the copies due to ``recipient`` (every agent if None) arrive in reverse order."""

    step: int
    recipient: int | None = None


@dataclass(frozen=True, slots=True)
class Crash:
    """R2007: agent ``agent`` stops for good at the start of step ``step``."""

    agent: int
    step: int


@dataclass(frozen=True, slots=True)
class Miss:
    """R2008: agent ``agent``'s sensor never shows object ``object`` (an id, R301) on its sweep."""

    agent: int
    object: int


@dataclass(frozen=True, slots=True)
class RandomFaults:
    """R2011: channel faults drawn per copy from ``Generator(PCG64(seed))`` with these rates."""

    seed: int
    loss: float = 0.0
    duplicate: float = 0.0
    delay_max: int = 0
    reorder: float = 0.0
    kinds: tuple[str, ...] | None = None  # only these kinds are subject to random faults (None: all)

    def to_json(self) -> dict:
        out: dict[str, Any] = {"seed": self.seed, "loss": self.loss, "duplicate": self.duplicate,
                               "delay_max": self.delay_max, "reorder": self.reorder}
        if self.kinds is not None:
            out["kinds"] = list(self.kinds)
        return out

    @property
    def is_empty(self) -> bool:
        return self.loss == 0 and self.duplicate == 0 and self.delay_max == 0 and self.reorder == 0


@dataclass(frozen=True)
class FaultSchedule:
    """R2002: a whole fault schedule; every list is kept in the order the file gives."""

    drop: tuple[ChannelFault, ...] = ()
    delay: tuple[ChannelFault, ...] = ()
    duplicate: tuple[ChannelFault, ...] = ()
    reorder: tuple[Reorder, ...] = ()
    crash: tuple[Crash, ...] = ()
    miss: tuple[Miss, ...] = ()
    random: RandomFaults | None = None

    @property
    def is_empty(self) -> bool:
        """R2001: a schedule with no fault in it (a run with it is the fault-free run)."""
        return not (self.drop or self.delay or self.duplicate or self.reorder or self.crash or self.miss
                    or (self.random is not None and not self.random.is_empty))

    def to_json(self) -> dict:
        return fault_schedule_to_json(self)


#: The empty schedule.
NO_FAULTS = FaultSchedule()


def _fail(path: tuple, message: str) -> InputError:
    return InputError(message, field=format_field(path))


def _check_kind(value: Any, path: tuple) -> str:
    if not isinstance(value, str) or not _KIND.match(value):
        raise _fail(path, f"must be a message kind (a string), got {get_json_text(value)}")
    return value


def _check_rate(value: Any, path: tuple) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(path, f"must be a number in [0, 1], got {get_json_text(value)}")
    if not 0 <= value <= 1:
        raise _fail(path, f"must be in [0, 1], got {value}")
    return float(value)


def _parse_selector(entry: dict, path: tuple) -> MessageSelector:
    keys = {k: entry[k] for k in ("message", "kind", "from", "to", "nth") if k in entry}
    if not keys:
        raise _fail(path, "selects nothing: give message, or some of kind, from, to, nth")
    if "message" in keys and ({"kind", "from", "nth"} & set(keys)):
        raise _fail(path + ("message",), "cannot be combined with kind, from or nth (it names one message)")
    steps = FAULT_LIMITS["steps"]
    return MessageSelector(
        message=check_int(keys["message"], path + ("message",), minimum=0, maximum=steps) if "message" in keys else None,
        kind=_check_kind(keys["kind"], path + ("kind",)) if "kind" in keys else None,
        sender=check_int(keys["from"], path + ("from",), minimum=0) if "from" in keys else None,
        recipient=check_int(keys["to"], path + ("to",), minimum=0) if "to" in keys else None,
        nth=check_int(keys["nth"], path + ("nth",), minimum=0, maximum=steps) if "nth" in keys else None,
    )


_SELECTOR_FIELDS = ("message", "kind", "from", "to", "nth")


def _parse_channel(kind: str, value: Any) -> tuple[ChannelFault, ...]:
    out = []
    for k, entry in enumerate(check_list(value, (kind,), max_length=FAULT_LIMITS["entries"])):
        path = (kind, k)
        if kind == "drop":
            e = check_object(entry, path, (), _SELECTOR_FIELDS)
            out.append(ChannelFault(_parse_selector(e, path)))
        elif kind == "delay":
            e = check_object(entry, path, ("by",), _SELECTOR_FIELDS)
            by = check_int(e["by"], path + ("by",), minimum=1, maximum=FAULT_LIMITS["by"])
            out.append(ChannelFault(_parse_selector(e, path), by=by))
        else:
            e = check_object(entry, path, (), _SELECTOR_FIELDS + ("copies", "after"))
            copies = check_int(e.get("copies", 1), path + ("copies",), minimum=1, maximum=FAULT_LIMITS["copies"])
            after = check_int(e.get("after", 0), path + ("after",), minimum=0, maximum=FAULT_LIMITS["by"])
            out.append(ChannelFault(_parse_selector(e, path), copies=copies, after=after))
    return tuple(out)


def parse_fault_schedule(data: Any, source: str | None = None) -> FaultSchedule:
    """R2002-R2011: validate a decoded ``ostlab-faults/1`` document (shape only, see R2012)."""
    try:
        return _parse(data)
    except InputError as err:
        raise err.with_source(source) if source else err


def _parse(data: Any) -> FaultSchedule:
    root = check_object(data, (), ("format",), ("drop", "delay", "duplicate", "reorder", "crash", "miss", "random"))
    fmt = root["format"]
    if fmt != FAULTS_FORMAT:
        if isinstance(fmt, str) and fmt.startswith("ostlab-faults/"):
            raise InputError(f"unknown format version {fmt!r}; this ostlab reads {FAULTS_FORMAT}", field="format")
        raise InputError(f"must be {FAULTS_FORMAT!r}, got {get_json_text(fmt)}", field="format")
    limit = FAULT_LIMITS["entries"]
    steps = FAULT_LIMITS["steps"]
    reorder = []
    for k, entry in enumerate(check_list(root.get("reorder", []), ("reorder",), max_length=limit)):
        e = check_object(entry, ("reorder", k), ("step",), ("to",))
        reorder.append(Reorder(check_int(e["step"], ("reorder", k, "step"), minimum=0, maximum=steps),
                               check_int(e["to"], ("reorder", k, "to"), minimum=0) if "to" in e else None))
    crash = []
    seen_crash: set[int] = set()
    for k, entry in enumerate(check_list(root.get("crash", []), ("crash",), max_length=limit)):
        e = check_object(entry, ("crash", k), ("agent", "step"))
        agent = check_int(e["agent"], ("crash", k, "agent"), minimum=0)
        if agent in seen_crash:
            raise _fail(("crash", k, "agent"), f"agent {agent} already crashes in an earlier entry")
        seen_crash.add(agent)
        crash.append(Crash(agent, check_int(e["step"], ("crash", k, "step"), minimum=0, maximum=steps)))
    miss = []
    seen_miss: set[tuple[int, int]] = set()
    for k, entry in enumerate(check_list(root.get("miss", []), ("miss",), max_length=limit)):
        e = check_object(entry, ("miss", k), ("agent", "object"))
        m = Miss(check_int(e["agent"], ("miss", k, "agent"), minimum=0),
                 check_int(e["object"], ("miss", k, "object"), minimum=0))
        if (m.agent, m.object) in seen_miss:
            raise _fail(("miss", k), f"agent {m.agent} already misses object {m.object} in an earlier entry")
        seen_miss.add((m.agent, m.object))
        miss.append(m)
    rnd = None
    if "random" in root:
        r = check_object(root["random"], ("random",), ("seed",), ("loss", "duplicate", "delay_max", "reorder", "kinds"))
        kinds = None
        if "kinds" in r:
            kinds = tuple(sorted({_check_kind(v, ("random", "kinds", i))
                                  for i, v in enumerate(check_list(r["kinds"], ("random", "kinds"), max_length=64))}))
        rnd = RandomFaults(
            seed=check_int(r["seed"], ("random", "seed"), minimum=0, maximum=FAULT_LIMITS["seed"]),
            loss=_check_rate(r.get("loss", 0), ("random", "loss")),
            duplicate=_check_rate(r.get("duplicate", 0), ("random", "duplicate")),
            delay_max=check_int(r.get("delay_max", 0), ("random", "delay_max"), minimum=0,
                                maximum=FAULT_LIMITS["delay_max"]),
            reorder=_check_rate(r.get("reorder", 0), ("random", "reorder")),
            kinds=kinds,
        )
    return FaultSchedule(
        drop=_parse_channel("drop", root.get("drop", [])),
        delay=_parse_channel("delay", root.get("delay", [])),
        duplicate=_parse_channel("duplicate", root.get("duplicate", [])),
        reorder=tuple(reorder),
        crash=tuple(crash),
        miss=tuple(miss),
        random=rnd,
    )


def fault_schedule_to_json(s: FaultSchedule) -> dict:
    """R2002: the canonical JSON form (empty lists left out; parse_fault_schedule reads it back)."""
    out: dict[str, Any] = {"format": FAULTS_FORMAT}
    if s.drop:
        out["drop"] = [f.selector.to_json() for f in s.drop]
    if s.delay:
        out["delay"] = [{**f.selector.to_json(), "by": f.by} for f in s.delay]
    if s.duplicate:
        out["duplicate"] = [{**f.selector.to_json(), "copies": f.copies, "after": f.after} for f in s.duplicate]
    if s.reorder:
        out["reorder"] = [{"step": r.step, **({"to": r.recipient} if r.recipient is not None else {})}
                          for r in s.reorder]
    if s.crash:
        out["crash"] = [{"agent": c.agent, "step": c.step} for c in s.crash]
    if s.miss:
        out["miss"] = [{"agent": m.agent, "object": m.object} for m in s.miss]
    if s.random is not None:
        out["random"] = s.random.to_json()
    return out


def check_fault_schedule(s: FaultSchedule, agents: int, object_owners: list[int], protocol: str,
                         source: str | None = None) -> None:
    """R2012: the schedule fits the scenario: agents and objects exist, kinds are the protocol's.

    ``object_owners[i]`` is the agent whose subarea holds object i (R402).
    """
    try:
        _check(s, agents, object_owners, protocol)
    except InputError as err:
        raise err.with_source(source) if source else err


def _check(s: FaultSchedule, n: int, owners: list[int], protocol: str) -> None:
    kinds = PROTOCOL_MESSAGE_KINDS.get(protocol)
    known = None if kinds is None else set(kinds) | set(TRANSPORT_KINDS)

    def agent(value: int | None, path: tuple) -> None:
        if value is not None and value >= n:
            raise _fail(path, f"agent {value} does not exist (the scenario has {n} agents)")

    def kind(value: str | None, path: tuple) -> None:
        if value is not None and known is not None and value not in known:
            raise _fail(path, f"{protocol} sends no {value!r} messages; kinds: {', '.join(sorted(known))}")

    for name in CHANNEL_FAULTS:
        for k, f in enumerate(getattr(s, name)):
            agent(f.selector.sender, (name, k, "from"))
            agent(f.selector.recipient, (name, k, "to"))
            kind(f.selector.kind, (name, k, "kind"))
            if f.selector.sender is not None and f.selector.sender == f.selector.recipient:
                raise _fail((name, k, "to"), "an agent sends no message to itself")
    for k, r in enumerate(s.reorder):
        agent(r.recipient, ("reorder", k, "to"))
    for k, c in enumerate(s.crash):
        agent(c.agent, ("crash", k, "agent"))
    for k, m in enumerate(s.miss):
        agent(m.agent, ("miss", k, "agent"))
        if m.object >= len(owners):
            raise _fail(("miss", k, "object"), f"object {m.object} does not exist (the scenario has {len(owners)})")
        if owners[m.object] != m.agent:
            raise _fail(("miss", k, "object"), f"object {m.object} lies in agent {owners[m.object]}'s subarea, "
                        f"not agent {m.agent}'s: only its owner senses it (R404)")
    if s.random is not None and s.random.kinds is not None:
        for i, v in enumerate(s.random.kinds):
            kind(v, ("random", "kinds", i))


def is_selected(sel: MessageSelector, msg_id: int, kind: str, sender: int, recipient: int, rank: int | None) -> bool:
    """R2004: whether the copy of message ``msg_id`` for ``recipient`` is selected.

    ``rank`` is the message's 0-based index among the messages matching the selector's kind, from
    and to fields, in number order (only needed when the selector has ``nth``).
    """
    if sel.message is not None and sel.message != msg_id:
        return False
    if sel.kind is not None and sel.kind != kind:
        return False
    if sel.sender is not None and sel.sender != sender:
        return False
    if sel.recipient is not None and sel.recipient != recipient:
        return False
    if sel.nth is not None and rank != sel.nth:
        return False
    return True


def is_check_step(step: int, latency: int, heartbeat: int) -> bool:
    """R2030: heartbeats are sent in steps k * H; step k * H + latency checks they all arrived."""
    return step >= latency and (step - latency) % heartbeat == 0


def compute_rto(latency: int) -> int:
    """R2021: the retransmission timeout of the reliable layer: one round trip plus one step."""
    return 2 * latency + 1


# -- crash recovery tables (R2031) ------------------------------------------------------------------
def _with_rows(machine: Any, rows: tuple, states: tuple[str, ...] = ()) -> Any:
    """``machine`` with ``rows`` tried before the original rows of the same source state."""
    from dataclasses import replace

    out = []
    for s in machine.states + states:
        out.extend(t for t in rows if t.source == s)
        out.extend(t for t in machine.transitions if t.source == s)
    return replace(machine, states=machine.states + states, transitions=tuple(out))


def get_recovery_protocol(protocol: Any) -> Any:
    """R2031: a protocol's tables extended with crash detection and re-coordination rows.

    >>> from .machines import CCP
    >>> p = get_recovery_protocol(CCP)
    >>> [t.target for t in p.module("motion").outgoing("WAITING")]
    ['IDLE', 'MOVING']
    """
    from dataclasses import replace

    from .machines import ProjectionRule, Transition as T

    if protocol.name != "ccp":
        raise ValueError(f"crash recovery is defined for ccp only, not {protocol.name}")
    g = _with_rows(protocol.global_machine, tuple(
        T(s, "crash_detected", "SELECTING", action="abandon")
        for s in ("DECISION", "HELPING", "WAITING", "MOVING", "FINISH")))
    motion = protocol.module("motion")
    motion = _with_rows(motion, tuple(
        T(s, "crash_detected", "IDLE", guard="holds_dropped" if s == "MOVING" else None, action="abandon",
          realizes="crash_detected") for s in ("DECISION", "HELPING", "WAITING", "MOVING", "FINISH")))
    comm = _with_rows(protocol.module("comm"), (
        T("SCHEDULED", "crash_detected", "RECOVERING", action="broadcast_status"),
        T("RECOVERING", "statuses_complete", "SCHEDULED", action="recoordinate"),
    ), states=("RECOVERING",))
    modules = tuple({"motion": motion, "comm": comm}.get(m.name, m) for m in protocol.modules)
    projection = protocol.projection[:-1] + (ProjectionRule(None, "RECOVERING", "IDLE", "SELECTING"),
                                             protocol.projection[-1])
    return replace(protocol, global_machine=g, modules=modules, projection=projection)
