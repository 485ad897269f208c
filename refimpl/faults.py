"""Fault injection and the fault-tolerance layers of the reference simulator (SPEC.md chapter 20).

The engine calls this module from a few clearly named hooks (``send``, ``_deliver``, the agent
loops of ``step``, ``is_done``, ``run``) and only when the run has a non-empty fault schedule or
a fault-tolerance option; a run without them never creates a :class:`FaultLayer`, so it stays
byte-identical to the fault-free engine (R2001).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..spec.coordination import CoordinationState, Problem, ProblemAgent, ProblemObject, compute_schedule
from ..spec.errors import InputError
from ..spec.events import TOPIC_DELIVERED, TOPIC_FAULT, TOPIC_SCHEDULE, TOPIC_SENT
from ..spec.world import get_distance
from ..spec.faults import (
    CHANNEL_FAULTS,
    FaultSchedule,
    DEFAULT_HEARTBEAT,
    check_fault_schedule,
    compute_rto,
    is_check_step,
    is_selected,
)

if TYPE_CHECKING:
    from .engine import Agent, Engine, Message

__all__ = ["FaultLayer", "is_fault_tolerant", "make_fault_layer", "get_fault_protocol", "get_fault_logic",
           "CCPRecoveryLogic"]


def is_fault_tolerant(options: Any) -> bool:
    """R2020, R2030: whether the run uses the reliable layer or crash recovery."""
    return bool(options.option("reliable", False)) or bool(options.option("recover", False))


def make_fault_layer(engine: "Engine") -> "FaultLayer | None":
    """R2001: a fault layer only when the run has faults or a fault-tolerance option."""
    schedule = getattr(engine.options, "faults", None)
    if (schedule is None or schedule.is_empty) and not is_fault_tolerant(engine.options):
        return None
    if is_fault_tolerant(engine.options) and engine.options.protocol != "ccp":
        raise InputError(f"the reliable layer and crash recovery are defined for ccp only, not "
                         f"{engine.options.protocol}", field="options")
    if schedule is not None:
        check_fault_schedule(schedule, engine.scenario.agents, [o.owner for o in sorted(engine.objects, key=lambda o: o.id)],
                             engine.options.protocol)
    return FaultLayer(engine, schedule if schedule is not None else FaultSchedule())


class FaultLayer:
    """R2010-R2014 injection; R2020-R2025 the reliable layer; R2030-R2037 crash recovery."""

    def __init__(self, engine: "Engine", schedule: FaultSchedule):
        self.e = engine
        self.s = schedule
        rnd = schedule.random
        self.rnd = rnd if rnd is not None and not rnd.is_empty else None
        self.rng = np.random.Generator(np.random.PCG64(rnd.seed)) if self.rnd is not None else None
        self.crash_at = {c.agent: c.step for c in schedule.crash}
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
        self.reliable = bool(engine.options.option("reliable", False))
        self.rel: "ReliableState | None" = ReliableState(self) if self.reliable else None
        self.recover = bool(engine.options.option("recover", False))
        self.heartbeat = int(engine.options.option("heartbeat", DEFAULT_HEARTBEAT))
        n = engine.scenario.agents
        self.heard = [[-1] * n for _ in range(n)]  # R2030: receiver -> sender -> step of the last heartbeat

    # -- events ------------------------------------------------------------------------------
    def emit_fault(self, fault: str, **fields: Any) -> None:
        """R2015: one ``fault`` event per injected fault."""
        self.injected[fault] += 1
        self.e.emit(TOPIC_FAULT, {"step": self.e.step_no, "fault": fault, **fields})

    # -- agents (R2007) ----------------------------------------------------------------------
    def is_crashed(self, a: "Agent") -> bool:
        return self.is_down[a.id]

    def live_agents(self) -> list["Agent"]:
        return [a for a in self.e.agents if not self.is_down[a.id]]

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

    def send(self, msg: "Message", record: dict) -> None:
        """R2010: report the send, then apply drop, delay and duplicate to each recipient's copy."""
        e = self.e
        if self.rel is not None:
            self.rel.on_send(msg, record)
        e.emit(TOPIC_SENT, record)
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
            extra = [due + f.after for f in hits("duplicate") for _ in range(f.copies)]
            if subject and u_dup < rnd.duplicate:
                extra.append(due)
            if extra:
                self.emit_fault("duplicate", **base, copies=len(extra))
            self._queue_copies(msg, r, [due] + extra)

    def _queue_copies(self, msg: "Message", r: int, due: list[int]) -> None:
        """R2010: recipient ``r``'s copies of ``msg``, copy k due at ``due[k]`` (copy 0 the original)."""
        from .engine import Message

        pending = self.e.pending
        seq = msg.seq[r] if isinstance(msg.seq, dict) else msg.seq
        for copy, at in enumerate(due):
            clone = Message(msg.id, msg.kind, msg.sender, (r,), msg.payload, msg.sent_at, at)
            clone.copy = copy
            clone.seq = seq
            pending.setdefault(at, []).append(clone)

    # -- channel: delivering (R2006, R2013) --------------------------------------------------
    def deliver(self, due: list["Message"]) -> None:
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
            rec = {"step": e.step_no, "id": msg.id, "kind": msg.kind, "from": msg.sender, "to": r}
            if msg.copy:
                rec["copy"] = msg.copy
            e.messages_delivered += 1
            e.emit(TOPIC_DELIVERED, rec)
            if msg.kind == "alive":
                self.heard[r][msg.sender] = max(self.heard[r][msg.sender], msg.sent_at)
            elif self.rel is not None:
                self.rel.on_deliver(msg, r)
            else:
                e.agents[r].inbox.append(msg)
        if self.rel is not None:
            self.rel.retransmit()
        if self.recover:
            self.process_heartbeats()

    # -- the end of a run (R2016) ------------------------------------------------------------
    def is_done(self) -> bool:
        """R2016: every agent that has not crashed is in a final motion state."""
        final = self.e.protocol.module("motion").final
        if not all(self.is_down[a.id] or a.modules["motion"] in final for a in self.e.agents):
            return False
        if self.recover:  # R2038: a crash not yet detected, or a re-coordination, may still give work
            live = self.live_agents()
            if any(j not in a.mem["suspected"] for a in live for j in self.crashed):
                return False
            if any(a.modules["comm"] == "RECOVERING" or set(a.mem["suspected"]) != set(a.mem["accounted"])
                   for a in live):
                return False
        return True

    def detect_deadlock(self) -> dict | None:
        """R2016: nothing can change: no copy due to a live agent, no retransmission, nobody active."""
        e = self.e
        if e.step_no == 0:
            return None
        for msgs in e.pending.values():
            if any(not self.is_down[r] and m.kind != "alive" for m in msgs for r in m.recipients):
                return None
        if self.recover and any(j not in a.mem["suspected"] for a in self.live_agents() for j in self.crashed):
            return None  # R2030: a crash not yet detected will be at the next check step
        if self.rel is not None and self.rel.has_unacked():
            return None
        final = e.protocol.module("motion").final
        live = [a for a in e.agents if not self.is_down[a.id] and a.modules["motion"] not in final]
        if not live:
            return None
        if any(self.e.logic.is_active(a) and not self.is_holding_dropped(a) and not self._is_blocked(a) for a in live):
            return None
        own = self.e.logic.detect_deadlock()  # R2016: the protocol's own account (a wait-for cycle), if it has one
        if own is not None:
            return own
        return {"waiting": [{"agent": a.id, "state": a.state(e.protocol),
                             "target": e.object_by_key[a.target].id if a.target else None} for a in live]}

    def is_round_complete(self, a: "Agent") -> bool:
        """R2022: under the reliable layer a round closes once due and every live agent's selection is in."""
        m = a.mem
        if m["deadline"] is None or self.e.step_no < m["deadline"]:
            return False
        senders = {j for j, _ in m["ballots"].get(m["round"], [])} | {a.id}
        return all(j in senders or j in self.suspected(a) for j in range(self.e.scenario.agents))

    def suspected(self, a: "Agent") -> set:
        """R2030: the agents ``a`` knows to have crashed (crash recovery; empty otherwise)."""
        return set(a.mem.get("suspected", ())) if self.recover else set()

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

    def _is_blocked(self, a: "Agent") -> bool:
        """R2022: under the reliable layer a round waits for messages, not for a timer."""
        return self.rel is not None and a.modules["comm"] == "SELECTING" and not self.rel.round_can_close(a)

    def explain(self, detail: dict) -> dict:
        """R2016: a verdict other than finished names the faults that caused it."""
        out = dict(detail)
        if self.crashed:
            out["crashed"] = list(self.crashed)
        if self.dropped_objects:
            out["dropped"] = list(self.dropped_objects)
        missed = sorted(self.e.object_by_key[k].id for _, k in self.missed)
        if missed:
            out["missed"] = missed
        return out

    def summary(self) -> dict:
        """R2017: the summary's ``faults`` record."""
        out = {"injected": dict(sorted(self.injected.items())), "crashed": list(self.crashed)}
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

    def __init__(self, layer: FaultLayer):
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

    def on_send(self, msg: "Message", record: dict) -> None:
        """R2020: each data message gets, per recipient, the next sequence number of that link."""
        if msg.kind in ("ack", "alive") or msg.seq is not None:
            return
        seqs = {}
        for r in sorted(msg.recipients):
            s = self.next_seq[msg.sender][r]
            self.next_seq[msg.sender][r] = s + 1
            seqs[r] = s
            self.unacked[(msg.sender, r, s)] = [msg, self.e.step_no + self.rto]
        msg.seq = seqs
        record["seq"] = [seqs[r] for r in sorted(seqs)]

    def on_deliver(self, msg: "Message", r: int) -> None:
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
            e.agents[r].inbox.append(self.held[r][j].pop(self.expected[r][j]))
            self.expected[r][j] += 1

    def retransmit(self) -> None:
        """R2021: every copy unacked for RTO steps is sent again to its recipient alone."""
        from .engine import Message

        e = self.e
        for key in sorted(k for k, v in self.unacked.items() if v[1] <= e.step_no):
            sender, r, seq = key
            orig, _ = self.unacked[key]
            if self.layer.is_down[sender] or self.layer.is_down[r]:
                del self.unacked[key]
                continue
            msg = Message(e.next_message_id, orig.kind, sender, (r,), orig.payload, e.step_no,
                          e.step_no + e.scenario.latency)
            msg.seq = seq
            e.next_message_id += 1
            e.messages_sent += 1
            self.retransmissions += 1
            self.unacked[key] = [orig, e.step_no + self.rto]
            record = {"step": e.step_no, "id": msg.id, "kind": msg.kind, "from": sender, "to": [r],
                      "deliver_at": msg.deliver_at, "payload": e.logic.payload_to_json(msg.payload),
                      "seq": [seq], "retransmit": True}
            self.layer.send(msg, record)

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


# -- crash recovery (R2030-R2037) -------------------------------------------------------------------
def get_fault_protocol(protocol: Any, options: Any) -> Any:
    """R2031: the recovery tables when the run recovers from crashes, else ``protocol`` itself."""
    if not options.option("recover", False):
        return protocol
    from ..spec.faults import get_recovery_protocol

    return get_recovery_protocol(protocol)


def get_fault_logic(logic: type, options: Any) -> type:
    """R2031: the logic bound to the recovery tables when the run recovers from crashes."""
    if not options.option("recover", False):
        return logic
    from .ccp import CCPLogic

    if not issubclass(logic, CCPLogic):
        raise ValueError("crash recovery is defined for ccp only")
    return CCPRecoveryLogic


from .ccp import CCPLogic  # noqa: E402  (ccp imports nothing from here)


class CCPRecoveryLogic(CCPLogic):
    """R2032-R2036: CCP whose survivors detect crashes by heartbeats and re-coordinate."""

    def init_agent(self, a: "Agent") -> None:
        super().init_agent(a)
        a.mem.update(suspected=[], missed_beat={}, accounted=[], epoch=0, statuses={}, lifted=[], unrecoverable=[],
                     unassignable=[])

    def begin_step(self, a: "Agent") -> None:
        """R2033: status messages are filed by epoch and sender."""
        super().begin_step(a)
        for msg in a.inbox:
            self.file_status(a, msg)

    def file_status(self, a: "Agent", msg: "Message") -> bool:
        """R2033: a status message is filed by epoch and sender; False for any other message."""
        if msg.kind != "status":
            return False
        a.mem["statuses"].setdefault(msg.payload["epoch"], {})[msg.sender] = msg.payload
        return True

    def _pending(self, a: "Agent") -> bool:
        """R2032: the agent knows of a crash its current schedule does not account for."""
        m = a.mem
        return any(j not in m["accounted"] for j in m["suspected"])

    # -- search end and coordination without the crashed (R2034) ----------------------------------
    def event_all_searched(self, a: "Agent") -> bool:
        """R2034: every agent has reported its search end or is suspected; S from the reported ends."""
        m = a.mem
        roster = m["roster"]
        if any(j not in roster and j not in m["suspected"] for j in range(self.n)):
            return False
        alive = [t for j, (t, _) in roster.items() if j not in m["suspected"]]
        return self.engine.step_no >= max(alive) + self.latency

    def action_start_coordination(self, a: "Agent") -> None:
        """R2034: the replica leaves out suspected agents and objects that need more agents than remain."""
        m = a.mem
        suspects = set(m["suspected"])
        if not suspects:
            return super().action_start_coordination(a)
        agents = [j for j in range(self.n) if j not in suspects]
        keys = sorted(m["known"])
        m["unassignable"] = [k for k in keys if k[4] > len(agents)]
        keys = [k for k in keys if k[4] <= len(agents)]
        start = self.engine.step_no  # R2034: the step it starts in, the same for every survivor
        base_cost = start + len(keys) * self.latency
        m["coord_start"] = start
        m["key_of"] = keys
        m["id_of"] = {k: i for i, k in enumerate(keys)}
        m["accounted"] = sorted(suspects)
        m["replica"] = CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost={j: base_cost for j in agents},
            location={j: tuple(m["roster"][j][1]) for j in agents},
            unscheduled=list(range(len(keys))),
            moves=e.scenario.moves if (e := self.engine) else 8,
        )
        m["round"] = 0
        if keys:
            self._select_and_broadcast(a)

    def action_lift(self, a: "Agent") -> None:
        super().action_lift(a)
        a.mem["lifted"].append(a.target)

    # -- detection and abandoning (R2032) -------------------------------------------------------
    def event_crash_detected(self, a: "Agent") -> bool:
        """R2032: a crash not yet accounted for is known, or a re-coordination is under way."""
        return self._pending(a) or a.modules["comm"] == "RECOVERING"

    def event_comm_crash_detected(self, a: "Agent") -> bool:
        return self._pending(a)

    def guard_holds_dropped(self, a: "Agent") -> bool:
        """R2032: a carrier abandons its object only if a crashed fellow carrier dropped it."""
        return self.engine.faults.is_holding_dropped(a)

    def event_motion_schedule_complete(self, a: "Agent") -> bool:
        return super().event_motion_schedule_complete(a) and not self._pending(a)

    def action_abandon(self, a: "Agent") -> None:
        """R2032: the agent lets go of its current object and stands still until re-coordinated."""
        e = self.engine
        if a.target is not None and a.modules["motion"] in ("WAITING", "MOVING"):
            e.committed[a.target] = e.committed.get(a.target, 0) - 1
            if a.modules["motion"] == "MOVING":
                e.object_by_key[a.target].lifted = False
        a.target = None

    # -- status and re-coordination (R2033, R2035) ----------------------------------------------
    def _status(self, a: "Agent") -> dict:
        e = self.engine
        m = a.mem
        pos, free = a.position, e.step_no
        if a.modules["motion"] == "MOVING" and a.target is not None:
            dest = (a.target[2], a.target[3])
            free = e.step_no + get_distance(pos, dest, e.scenario.moves)
            pos = dest
        return {"epoch": m["epoch"], "position": pos, "free_at": free, "done": sorted(m["lifted"])}

    def action_broadcast_status(self, a: "Agent") -> None:
        """R2033: the agent tells the others where and when it is free and what it has lifted."""
        st = self._status(a)
        a.mem["statuses"].setdefault(st["epoch"], {})[a.id] = st
        self.engine.send(a, "status", st)

    def event_statuses_complete(self, a: "Agent") -> bool:
        """R2035: every agent not suspected has sent its status of this epoch."""
        m = a.mem
        got = m["statuses"].get(m["epoch"], {})
        return all(j in got or j in m["suspected"] for j in range(self.n))

    def action_recoordinate(self, a: "Agent") -> None:
        """R2035: the coordination algorithm over the remaining objects and the free survivors."""
        e = self.engine
        m = a.mem
        suspects = set(m["suspected"])
        got = {j: st for j, st in m["statuses"].pop(m["epoch"]).items() if j not in suspects}
        done = {tuple(k) for st in got.values() for k in st["done"]}
        free = sorted(got)
        now = e.step_no
        remaining, unrecoverable, unassignable = [], [], []
        entries = {k: (agents, start) for k, agents, start, _ in m["schedule"]}
        excluded = set(m["unrecoverable"]) | set(m["unassignable"])
        for k in m["key_of"]:
            if k in done or k in excluded:
                continue
            agents, start = entries.get(k, ((), 0))
            if agents and all(j in suspects for j in agents) and all(start < m["missed_beat"][j] for j in agents):
                unrecoverable.append(k)  # R2035: only crashed agents could know whether it was moved
            elif k[4] > len(free):
                unassignable.append(k)
            else:
                remaining.append(k)
        m["unrecoverable"] = sorted(set(m["unrecoverable"]) | set(unrecoverable))
        m["unassignable"] = sorted(set(m["unassignable"]) | set(unassignable))
        idx = {k: i for i, k in enumerate(m["key_of"])}
        problem = Problem.build(
            objects=[ProblemObject(idx[k], (k[0], k[1]), (k[2], k[3]), k[4]) for k in remaining],
            agents=[ProblemAgent(j, tuple(got[j]["position"]), max(got[j]["free_at"], now)) for j in free],
        )
        sched = compute_schedule(problem) if remaining and free else None
        new = [(m["key_of"][x.object], x.agents, x.start, x.finish) for x in (sched.assignments if sched else ())]
        keep = m["task_index"] + (1 if a.modules["motion"] == "MOVING" and a.target is not None else 0)
        m["tasks"] = m["tasks"][:keep] + [k for k, agents, _, _ in new if a.id in agents]
        m["schedule"] = [x for x in m["schedule"] if x[0] in done] + new
        m["accounted"] = sorted(suspects)
        m["epoch"] += 1
        world = e.object_by_key
        e.emit(TOPIC_SCHEDULE, {
            "step": now, "agent": a.id, "epoch": m["epoch"],
            "schedule": [{"object": world[k].id, "agents": list(ag), "start": s, "finish": f} for k, ag, s, f in new],
            "makespan": sched.makespan if sched else now,
            "excluded": sorted(world[k].id for k in unrecoverable + unassignable),
        })

    # -- reporting -----------------------------------------------------------------------------
    def payload_to_json(self, payload: dict) -> dict:
        out = super().payload_to_json(payload)
        if "done" in out:
            out["done"] = [self.engine.object_by_key[tuple(k)].id for k in payload["done"]]
        return out

    def is_active(self, a: "Agent") -> bool:
        """R2037: an agent re-coordinating waits for statuses, not for a timer; R2034: awaiting S is active."""
        if a.modules["comm"] == "RECOVERING" and a.modules["motion"] not in ("HELPING", "MOVING"):
            return False
        m = a.mem
        if a.modules["comm"] in ("ANNOUNCING", "AWAITING") and all(j in m["roster"] or j in m["suspected"]
                                                                   for j in range(self.n)):
            return True  # R2034: awaiting S, which is known
        return super().is_active(a)

    def agent_summary(self, a: "Agent") -> dict:
        out = super().agent_summary(a)
        out["suspected"] = list(a.mem["suspected"])
        return out
