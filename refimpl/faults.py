"""The faulty channel and the reliable layer of the reference simulator (SPEC.md chapter 20).

The engines are built with one channel (``ostlab.refimpl.channel``, R520).  A run with a non-empty
fault schedule gets a :class:`FaultyChannel` (R2010-R2016: lost, late, duplicated and reordered
copies, crashed agents, missed objects); a run with ``reliable`` or ``recover`` gets a
:class:`ReliableChannel`, the faulty channel with the reliable layer (R2020-R2025) and crash
detection by heartbeats (R2030) on top.  Any other run gets the perfect channel, so it is
byte-identical to a run that never heard of faults (R2001).  The protocols' own rules under faults
are the logics these channels bind (``ostlab.refimpl.fault_logics``, R2070-R2074).
"""

from __future__ import annotations

from bisect import bisect_left
from typing import TYPE_CHECKING, Any

import numpy as np

from ..spec.errors import InputError
from ..spec.events import TOPIC_FAULT
from ..spec.faults import (
    CHANNEL_FAULTS,
    DEFAULT_HEARTBEAT,
    FaultSchedule,
    check_fault_schedule,
    compute_rto,
    get_recovery_protocol,
    is_check_step,
    is_selected,
)
from .channel import INF, PerfectChannel, Receive
from .configuration import Message
from .fault_logics import CCPRecoveryLogic, get_faulty_logic, get_reliable_logic

if TYPE_CHECKING:
    from .configuration import Agent

__all__ = ["FaultyChannel", "ReliableChannel", "ReliableState", "make_channel", "is_fault_tolerant",
           "CCPRecoveryLogic"]


def is_fault_tolerant(options: Any) -> bool:
    """R2020, R2030: whether the run uses the reliable layer or crash recovery."""
    return bool(options.option("reliable", False)) or bool(options.option("recover", False))


def make_channel(options: Any) -> PerfectChannel:
    """R2001, R2070: the run's channel: perfect, unless it has faults or a fault-tolerance option.

    >>> from ostlab.refimpl.configuration import RunOptions
    >>> type(make_channel(RunOptions())).__name__, type(make_channel(RunOptions(extra=(("reliable", True),)))).__name__
    ('PerfectChannel', 'ReliableChannel')
    """
    if is_fault_tolerant(options):
        return ReliableChannel(options)
    schedule = getattr(options, "faults", None)
    if schedule is None or schedule.is_empty:
        return PerfectChannel(options)
    return FaultyChannel(options)


class FaultyChannel(PerfectChannel):
    """R2010-R2016: the channel that loses, delays, duplicates and reorders copies; crashes; misses."""

    #: R2071: the reliable layer and crash recovery are off on the faulty channel itself.
    reliable = False
    recover = False
    rel: "ReliableState | None" = None

    def __init__(self, options: Any):
        super().__init__(options)
        schedule = getattr(options, "faults", None)
        self.s = schedule if schedule is not None else FaultSchedule()

    def get_logic(self, logic: type) -> type:
        """R2070: the protocol's logic under faults (its rules of R2051, R2058, R2059)."""
        return get_faulty_logic(logic)

    def attach(self, engine: Any) -> None:
        """R2002-R2009: check the schedule against the run, then set up the fault state."""
        schedule = self.s
        check_fault_schedule(schedule, engine.scenario.agents, [o.owner for o in sorted(engine.objects, key=lambda o: o.id)],
                             engine.options.protocol)
        super().attach(engine)
        self.e = engine
        rnd = schedule.random
        self.rnd = rnd if rnd is not None and not rnd.is_empty else None
        self.rng = np.random.Generator(np.random.PCG64(rnd.seed)) if self.rnd is not None else None
        self.crash_at = {c.agent: c.step for c in schedule.crash}
        self.crash_steps = sorted(set(self.crash_at.values()))
        self.crashed: list[int] = []  # in crash order (then id order)
        self.is_down = [False] * engine.scenario.agents
        ids = {o.id: o.key for o in engine.objects}
        self.missed = {(m.agent, ids[m.object]) for m in schedule.miss if m.object in ids}
        self.miss_reported: set[tuple[int, Any]] = set()
        self.reorder_at: dict[int, set[int] | None] = {}
        for r in schedule.reorder:
            cur = self.reorder_at.get(r.step, set())
            self.reorder_at[r.step] = None if (r.recipient is None or cur is None) else cur | {r.recipient}
        # R2004: per selector with nth, how many messages have matched it so far.
        self.nth_count: dict[tuple[str, int], int] = {}
        self.injected = {k: 0 for k in ("drop", "delay", "duplicate", "reorder", "crash", "miss")}
        self.dropped_objects: list[int] = []  # ids of objects put down by a crashed carrier (R2014)

    # -- events ------------------------------------------------------------------------------
    def emit_fault(self, fault: str, **fields: Any) -> None:
        """R2015: one ``fault`` event per injected fault."""
        self.injected[fault] += 1
        self.e.emit(TOPIC_FAULT, {"step": self.e.step_no, "fault": fault, **fields})

    # -- agents (R2007) ----------------------------------------------------------------------
    def is_crashed(self, a: "Agent") -> bool:
        return self.is_down[a.id]

    def live_agents(self) -> list["Agent"]:
        """R2007, R524: the agents that have not crashed."""
        return [a for a in self.e.agents if not self.is_down[a.id]]

    def is_live(self, j: int) -> bool:
        """R2007, R524: whether agent ``j`` has not crashed."""
        return not self.is_down[j]

    def process_crashes(self) -> None:
        """R2007, R2014: agents whose crash step has come stop; what they held is let go."""
        e = self.e
        for j in sorted(j for j, t in self.crash_at.items() if t == e.step_no):
            a = e.agents[j]
            self.is_down[j] = True
            self.crashed.append(j)
            motion = a.modules["motion"]
            if a.target is not None and motion in ("WAITING", "MOVING"):
                e.committed[a.target] = e.committed.get(a.target, 0) - 1
                obj = e.object_by_key[a.target]
                if motion == "MOVING" and not obj.delivered and obj.id not in self.dropped_objects:
                    self.dropped_objects.append(obj.id)
            self.emit_fault("crash", agent=j, state=a.state(e.protocol))

    def may_move(self, a: "Agent") -> bool:
        """R2014: crashed agents do not move; carriers of a dropped object stand still."""
        if self.is_down[a.id]:
            return False
        return not self.is_holding_dropped(a)

    def is_holding_dropped(self, a: "Agent") -> bool:
        return (a.modules["motion"] == "MOVING" and a.target is not None
                and self.e.object_by_key[a.target].id in self.dropped_objects)

    # -- sensor (R2008) ----------------------------------------------------------------------
    def filter_sensed(self, a: "Agent", sensed: list) -> list:
        """R2008: a missed object is never sensed; the first time it would be, a ``miss`` event."""
        if not self.missed or not sensed:
            return sensed
        out = []
        for key in sensed:
            if (a.id, key) in self.missed:
                if (a.id, key) not in self.miss_reported:
                    self.miss_reported.add((a.id, key))
                    self.emit_fault("miss", agent=a.id, object=self.e.object_by_key[key].id)
            else:
                out.append(key)
        return out

    def get_next_event_step(self, step: int) -> float:
        """R2073, R525: the next crash step, not before ``step``."""
        i = bisect_left(self.crash_steps, step)
        return max(self.crash_steps[i], step) if i < len(self.crash_steps) else INF

    # -- channel: sending (R2010-R2011) ------------------------------------------------------
    def _ranks(self, msg: "Message") -> dict[tuple[str, int], int]:
        ranks = {}
        for name in CHANNEL_FAULTS:
            for k, f in enumerate(getattr(self.s, name)):
                sel = f.selector
                if sel.nth is None:
                    continue
                if (sel.kind is not None and sel.kind != msg.kind) or (sel.sender is not None and sel.sender != msg.sender) \
                        or (sel.recipient is not None and sel.recipient not in msg.recipients):
                    continue
                n = self.nth_count.get((name, k), 0)
                ranks[(name, k)] = n
                self.nth_count[(name, k)] = n + 1
        return ranks

    def send(self, msg: "Message", extra: dict | None = None) -> None:
        """R2010: report the send, then apply drop, delay and duplicate to each recipient's copy."""
        e = self.e
        e.report_sent(msg, extra)
        ranks = self._ranks(msg)
        rnd = self.rnd
        subject = rnd is not None and (rnd.kinds is None or msg.kind in rnd.kinds)
        plain = not subject and not (self.s.drop or self.s.delay or self.s.duplicate)
        for r in sorted(msg.recipients):
            if plain:  # no entry and no rate can apply: the copy is due as sent (R2010)
                self._queue_copies(msg, r, [msg.deliver_at])
                continue
            u_loss = u_dup = 0.0
            d = 0
            if subject:
                u_loss = float(self.rng.random())
                u_dup = float(self.rng.random())
                if rnd.delay_max > 0:
                    d = int(self.rng.integers(0, rnd.delay_max, endpoint=True))

            def hits(name: str) -> list:
                return [f for k, f in enumerate(getattr(self.s, name))
                        if is_selected(f.selector, msg.id, msg.kind, msg.sender, r, ranks.get((name, k)))]

            base = {"id": msg.id, "kind": msg.kind, "from": msg.sender, "to": r}
            if hits("drop") or (subject and u_loss < rnd.loss):
                self.emit_fault("drop", **base)
                continue
            delay = sum(f.by for f in hits("delay")) + d
            if delay:
                self.emit_fault("delay", **base, by=delay)
            due = msg.deliver_at + delay
            more = [due + f.after for f in hits("duplicate") for _ in range(f.copies)]
            if subject and u_dup < rnd.duplicate:
                more.append(due)
            if more:
                self.emit_fault("duplicate", **base, copies=len(more))
            self._queue_copies(msg, r, [due] + more)

    def _queue_copies(self, msg: "Message", r: int, due: list[int]) -> None:
        """R2010: recipient ``r``'s copies of ``msg``, copy k due at ``due[k]`` (copy 0 the original)."""
        pending = self.e.pending
        seq = msg.seq[r] if isinstance(msg.seq, dict) else msg.seq
        for copy, at in enumerate(due):
            clone = Message(msg.id, msg.kind, msg.sender, (r,), msg.payload, msg.sent_at, at)
            clone.copy = copy
            clone.seq = seq
            pending.setdefault(at, []).append(clone)

    # -- channel: delivering (R2006, R2013) --------------------------------------------------
    def deliver(self, due: list["Message"], receive: Receive) -> None:
        """R2013: crashes, then the due copies (reordered where scheduled), then the layers' sends."""
        e = self.e
        self.process_crashes()
        pairs = [(m, r) for m in sorted(due, key=lambda m: (m.id, m.recipients[0], m.copy)) for r in m.recipients]
        pairs = [(m, r) for m, r in pairs if not self.is_down[r]]
        recipients = sorted({r for _, r in pairs})
        scheduled = self.reorder_at.get(e.step_no, set())
        for r in recipients:
            slots = [i for i, (_, x) in enumerate(pairs) if x == r]
            flip = scheduled is None or r in scheduled
            if self.rnd is not None and self.rnd.reorder > 0 and len(slots) >= 2:
                flip = (float(self.rng.random()) < self.rnd.reorder) or flip
            if flip and len(slots) >= 2:
                mine = [pairs[i] for i in slots][::-1]
                for i, p in zip(slots, mine):
                    pairs[i] = p
                self.emit_fault("reorder", to=r, ids=[m.id for m, _ in mine])
        for msg, r in pairs:
            e.messages_delivered += 1
            e.report_delivered(msg, r)
            self.accept(msg, r, receive)
        self.after_delivery()

    def accept(self, msg: "Message", r: int, receive: Receive) -> None:
        """R2013: a delivered copy reaches its recipient (the reliable layer intervenes, R2021)."""
        receive(r, msg)

    def after_delivery(self) -> None:
        """R2013: what the layers send after the deliveries of a step (nothing here; R2021, R2030)."""

    # -- the end of a run (R2016) ------------------------------------------------------------
    def is_done(self) -> bool:
        """R2016: every agent that has not crashed is in a final motion state."""
        final = self.final
        return all(self.is_down[a.id] or a.modules["motion"] in final for a in self.e.agents)

    def is_layer_waiting(self) -> bool:
        """R2016: whether a layer of the channel may still change something (none here; R2024, R2038)."""
        return False

    def is_blocked(self, a: "Agent") -> bool:
        """R2016: whether an active agent waits for the channel rather than for a timer (never here; R2022)."""
        return False

    def detect_deadlock(self) -> dict | None:
        """R2016: nothing can change: no copy due to a live agent, no retransmission, nobody active."""
        e = self.e
        if e.step_no == 0:
            return None
        for msgs in e.pending.values():
            if any(not self.is_down[r] and m.kind != "alive" for m in msgs for r in m.recipients):
                return None
        if self.is_layer_waiting():
            return None
        live = [a for a in e.agents if not self.is_down[a.id] and a.modules["motion"] not in self.final]
        if not live:
            return None
        if any(e.logic.is_active(a) and not self.is_holding_dropped(a) and not self.is_blocked(a) for a in live):
            return None
        own = e.logic.detect_deadlock()  # R2016: the protocol's own account (a wait-for cycle), if it has one
        if own is not None:
            return own
        return {"waiting": [{"agent": a.id, "state": a.state(e.protocol),
                             "target": e.object_by_key[a.target].id if a.target else None} for a in live]}

    def explain(self, verdict: str, detail: dict) -> dict:
        """R2016, R527: a verdict other than finished names the faults that caused it."""
        if verdict == "finished":
            return detail
        out = dict(detail)
        if self.crashed:
            out["crashed"] = list(self.crashed)
        if self.dropped_objects:
            out["dropped"] = list(self.dropped_objects)
        missed = sorted(self.e.object_by_key[k].id for _, k in self.missed)
        if missed:
            out["missed"] = missed
        return out

    def add_summary(self, summary: dict) -> None:
        """R2017: the summary's ``faults`` record."""
        summary["faults"] = self.summary()

    def summary(self) -> dict:
        """R2017: the ``faults`` record: the faults injected and the agents crashed."""
        return {"injected": dict(sorted(self.injected.items())), "crashed": list(self.crashed)}


class ReliableChannel(FaultyChannel):
    """R2020-R2025 the reliable layer and R2030-R2037 crash detection, on top of the faulty channel."""

    def __init__(self, options: Any):
        super().__init__(options)
        self.reliable = bool(options.option("reliable", False))
        self.recover = bool(options.option("recover", False))
        self.heartbeat = int(options.option("heartbeat", DEFAULT_HEARTBEAT))

    def get_protocol(self, protocol: Any) -> Any:
        """R2072: defined for ccp only; R2031: the recovery tables when the run recovers from crashes."""
        if protocol.name != "ccp":
            raise InputError(f"the reliable layer and crash recovery are defined for ccp only, not "
                             f"{protocol.name}", field="options")
        return get_recovery_protocol(protocol) if self.recover else protocol

    def get_logic(self, logic: type) -> type:
        """R2031, R2071: the recovery logic when the run recovers; the reliable round end of R2022."""
        logic = CCPRecoveryLogic if self.recover else get_faulty_logic(logic)
        return get_reliable_logic(logic) if self.reliable else logic

    def attach(self, engine: Any) -> None:
        """R2071: the faulty channel's state, then the reliable layer's and the heartbeats'."""
        super().attach(engine)
        self.rel = ReliableState(self) if self.reliable else None
        n = engine.scenario.agents
        self.heard = [[-1] * n for _ in range(n)]  # R2030: receiver -> sender -> step of the last heartbeat

    def get_next_event_step(self, step: int) -> float:
        """R2073: the next crash step, heartbeat or check step, or retransmission deadline."""
        t = super().get_next_event_step(step)
        if self.recover:
            h, lat = self.heartbeat, self.e.scenario.latency
            t = min(t, -(-step // h) * h, lat + max(0, -(-(step - lat) // h)) * h)
        if self.rel is not None and self.rel.unacked:
            t = min(t, min(v[1] for v in self.rel.unacked.values()))
        return max(t, step)

    def send(self, msg: "Message", extra: dict | None = None) -> None:
        """R2020: a data message gets its sequence numbers before it is reported and copied."""
        if extra is None and self.rel is not None:
            extra = self.rel.on_send(msg)
        super().send(msg, extra)

    def accept(self, msg: "Message", r: int, receive: Receive) -> None:
        """R2030 heartbeats are heard; R2021-R2023 the reliable layer acks, deduplicates, orders."""
        if msg.kind == "alive":
            self.heard[r][msg.sender] = max(self.heard[r][msg.sender], msg.sent_at)
        elif self.rel is not None:
            self.rel.on_deliver(msg, r, receive)
        else:
            receive(r, msg)

    def after_delivery(self) -> None:
        """R2021 retransmissions, then R2030 heartbeats."""
        if self.rel is not None:
            self.rel.retransmit()
        if self.recover:
            self.process_heartbeats()

    def is_done(self) -> bool:
        """R2016, R2038: as the faulty channel; under recovery, every crash known and accounted for."""
        if not super().is_done():
            return False
        if self.recover:  # R2038: a crash not yet detected, or a re-coordination, may still give work
            live = self.live_agents()
            if any(j not in a.mem["suspected"] for a in live for j in self.crashed):
                return False
            if any(a.modules["comm"] == "RECOVERING" or set(a.mem["suspected"]) != set(a.mem["accounted"])
                   for a in live):
                return False
        return True

    def is_layer_waiting(self) -> bool:
        """R2030: a crash not yet detected will be at the next check step; R2024: a copy is unacked."""
        if self.recover and any(j not in a.mem["suspected"] for a in self.live_agents() for j in self.crashed):
            return True
        return self.rel is not None and self.rel.has_unacked()

    def is_blocked(self, a: "Agent") -> bool:
        """R2022: under the reliable layer a round waits for messages, not for a timer."""
        return self.rel is not None and a.modules["comm"] == "SELECTING" and not self.rel.round_can_close(a)

    def is_round_complete(self, a: "Agent") -> bool:
        """R2022: under the reliable layer a round closes once due and every live agent's selection is in."""
        m = a.mem
        if m["deadline"] is None or self.e.step_no < m["deadline"]:
            return False
        senders = {j for j, _ in m["ballots"].get(m["round"], [])} | {a.id}
        return all(j in senders or j in self.suspected(a) for j in range(self.e.scenario.agents))

    def suspected(self, a: "Agent") -> set:
        """R2030: the agents ``a`` knows to have crashed (crash recovery; empty otherwise)."""
        return set(a.mem.get("suspected", ())) if self.recover else set()  # R2030 (recovery only)

    def process_heartbeats(self) -> None:
        """R2030: detect missing heartbeats, then (in steps k * H) every live agent sends one."""
        e = self.e
        lat = e.scenario.latency
        if is_check_step(e.step_no, lat, self.heartbeat):
            sent = e.step_no - lat
            for a in self.live_agents():
                for j in range(len(e.agents)):
                    if j != a.id and j not in a.mem["suspected"] and self.heard[a.id][j] < sent:
                        a.mem["suspected"].append(j)
                        a.mem["missed_beat"][j] = sent
                        self.e.emit(TOPIC_FAULT, {"step": e.step_no, "fault": "suspect", "agent": a.id,
                                                  "suspected": j})
        if e.step_no % self.heartbeat == 0:
            for a in self.live_agents():
                e.send(a, "alive", {})

    def summary(self) -> dict:
        """R2017: the ``faults`` record with the reliable layer's and the recovery's counts."""
        out = super().summary()
        if self.rel is not None:
            out["reliable"] = self.rel.summary()
        if self.recover:
            ids = self.e.object_by_key
            live = self.live_agents()
            out["recovery"] = {
                "epochs": max((a.mem["epoch"] for a in live), default=0),
                "unrecoverable": sorted({ids[k].id for a in live for k in a.mem["unrecoverable"]}),
                "unassignable": sorted({ids[k].id for a in live for k in a.mem["unassignable"]}),
            }
        return out


class ReliableState:
    """R2020-R2025: sequence numbers, acknowledgements, retransmission, hold-back, deduplication."""

    def __init__(self, layer: "ReliableChannel"):
        self.layer = layer
        self.e = layer.e
        n = self.e.scenario.agents
        self.rto = compute_rto(self.e.scenario.latency)
        self.next_seq = [[0] * n for _ in range(n)]  # sender -> recipient -> next sequence number
        self.expected = [[0] * n for _ in range(n)]  # recipient -> sender -> next in-order number
        self.held: list[list[dict[int, "Message"]]] = [[{} for _ in range(n)] for _ in range(n)]
        # (sender, recipient, seq) -> [message, step of the next retransmission]
        self.unacked: dict[tuple[int, int, int], list] = {}
        self.retransmissions = 0
        self.discarded = 0

    def on_send(self, msg: "Message") -> dict | None:
        """R2020: each data message gets, per recipient, the next sequence number of that link."""
        if msg.kind in ("ack", "alive") or msg.seq is not None:
            return None
        seqs = {}
        for r in sorted(msg.recipients):
            s = self.next_seq[msg.sender][r]
            self.next_seq[msg.sender][r] = s + 1
            seqs[r] = s
            self.unacked[(msg.sender, r, s)] = [msg, self.e.step_no + self.rto]
        msg.seq = seqs
        return {"seq": [seqs[r] for r in sorted(seqs)]}

    def on_deliver(self, msg: "Message", r: int, receive: Receive) -> None:
        """R2021-R2023: acks clear the sender's copy; data is acked, deduplicated and put in order."""
        e = self.e
        if msg.kind == "ack":
            self.unacked.pop((r, msg.sender, msg.payload["seq"]), None)
            return
        seq = msg.seq
        e.send(e.agents[r], "ack", {"seq": seq}, (msg.sender,))
        j = msg.sender
        if seq < self.expected[r][j] or seq in self.held[r][j]:
            self.discarded += 1
            return
        self.held[r][j][seq] = msg
        while self.expected[r][j] in self.held[r][j]:
            receive(r, self.held[r][j].pop(self.expected[r][j]))
            self.expected[r][j] += 1

    def retransmit(self) -> None:
        """R2021: every copy unacked for RTO steps is sent again to its recipient alone."""
        e = self.e
        for key in sorted(k for k, v in self.unacked.items() if v[1] <= e.step_no):
            sender, r, seq = key
            orig, _ = self.unacked[key]
            if self.layer.is_down[sender] or self.layer.is_down[r]:
                del self.unacked[key]
                continue
            msg = e.make_message(orig.kind, sender, (r,), orig.payload)
            msg.seq = seq
            self.retransmissions += 1
            self.unacked[key] = [orig, e.step_no + self.rto]
            self.layer.send(msg, {"seq": [seq], "retransmit": True})

    def has_unacked(self) -> bool:
        return any(not self.layer.is_down[s] and not self.layer.is_down[r] for s, r, _ in self.unacked)

    def round_can_close(self, a: "Agent") -> bool:
        """R2016: a round not yet due will close by the clock's rule, or wait for selections."""
        m = a.mem
        if m["deadline"] is None:
            return True
        return self.e.step_no < m["deadline"] or self.layer.is_round_complete(a)

    def summary(self) -> dict:
        return {"retransmissions": self.retransmissions, "discarded": self.discarded,
                "unacked": len(self.unacked)}
