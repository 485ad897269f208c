"""The fast engine's logics for the CCP variants (SPEC.md R1909-R1912, chapter 14).

``ccp-coordinator`` and ``ccp-batch`` keep CCP's search, announcements and execution (R1401), so
their fast logics are :class:`~ostlab.refimpl.fast.engine.FastCCPLogic` (analytic sensing, shared
rounds, carrier-count triggers, arrival wake-ups) combined with the variant's reference logic
(:mod:`ostlab.refimpl.ccp_variants`), which supplies every row binding the variant changes.  What
each adds is only what makes one of its agents *due* (R1901) beyond CCP's:

* ccp-coordinator (R1909-R1910): the coordinator's decision timer ``S + (2k+1) x latency`` and every
  agent's result timer ``S + (2k+2) x latency`` (the step its ``result`` message arrives).
* ccp-batch (R1911-R1912): a ``found`` message makes a LISTENING recipient run when a batch is
  then due (the object is announced to it in that step, R1421), and its sender is due one latency
  after sending it (without a sink: run from that delivery as a recipient, R1927); a LISTENING agent
  that knows every search end is due at ``S``; each batch's rounds are computed once for all agents
  (R1905) from the replica every agent holds at the batch's start (a small batch's in plain Python,
  R1953), and without a sink its non-final rounds are jumped over at its start (R1926).

Both are in the fast engine's ``FAST_LOGICS`` (``ostlab.refimpl.fast.engine``, R1906).
"""

from __future__ import annotations

import heapq
from bisect import insort
from collections import deque

from ...spec.coordination import Assignment, CoordinationState, ProblemObject
from ...spec.errors import InterpreterBug
from ...spec.variants import COORDINATOR, compute_batch_trigger
from ...spec.world import get_distance
from ..ccp_variants import BatchLogic, CoordinatorLogic
from ..channel import INF, PerfectChannel
from ..configuration import Agent, Message
from .coord import SmallRounds
from .logics import FastCCPLogic, _SharedRounds

__all__ = ["FastCoordinatorLogic", "FastBatchLogic"]


class FastCoordinatorLogic(FastCCPLogic, CoordinatorLogic):
    """R1909-R1910: ccp-coordinator on shared rounds, with its decision and result timers.

    The rounds are CCP's with every replica starting at ``CA_j = S + 2M x latency`` (R1412), so the
    shared rounds of R1905 are built with that base cost by ``FastCCPLogic.action_start_coordination``
    (it asks ``get_coordination_length``).  ``guard_no_objects_remain`` is ``FastCCPLogic``'s: the
    round counter reaches M exactly when the last result is applied, i.e. when no object remains
    and no round is pending (R1411).
    """

    #: R1918: under faults the coordinator's rounds are the step logic's (replicas may differ).
    FAULT_FREE_ONLY = FastCCPLogic.FAULT_FREE_ONLY + ("get_own_selection", "action_decide_round",
                                                      "action_apply_result")

    def file_message(self, a: Agent, msg: Message) -> bool:
        """R1910: a ``result`` is filed by round; it arrives in the step its result timer is due (R1909)."""
        if msg.kind == "result":
            a.mem["results"][msg.payload["round"]] = msg.payload
            return False
        return super().file_message(a, msg)

    def action_decide_round(self, a: Agent) -> None:
        """R1412, R1905: the coordinator's ballot is the group's; it reports and broadcasts the result."""
        m = a.mem
        _, opt, _, agents, start, finish = self.process_shared_decision(a)
        self.engine.send(a, "result", {"round": m["round"], "object": m["group"].keys[opt],
                                       "agents": list(agents), "start": start, "finish": finish})
        m["decided"] = True

    def action_apply_result(self, a: Agent) -> None:
        """R1413, R1905: a received result must be the group's round; then select for the next round."""
        m = a.mem
        g: _SharedRounds = m["group"]
        k = m["round"]
        if a.id != COORDINATOR:
            r = m["results"].pop(k)
            _, opt, _, agents, start, finish = g.get_round(k)
            if (r["object"], tuple(r["agents"]), r["start"], r["finish"]) != (g.keys[opt], agents, start, finish):
                raise InterpreterBug(f"fast engine: agent {a.id} received a result of round {k} "
                                     "that differs from the shared one")
        m["round"] = k + 1
        m["result_at"] = m["decide_at"] = None
        if self.guard_objects_remain(a):
            self._select_and_broadcast(a)

    def get_round_step(self):
        """R1965: without a sink over the perfect channel, lockstep rounds are jumped over."""
        e = self.engine
        return self.skip_quiet_rounds if not e.recording and type(e.channel) is PerfectChannel else None

    def skip_quiet_rounds(self, due: list[int]) -> bool:
        """R1965: at the decision step of a non-final round that every agent awaits in lockstep, jump to
        the decision step of the last round the budget reaches; False (nothing done) otherwise.

        Lockstep: every agent SELECTING round r with search DONE and motion IDLE, undecided, with no
        result or selection filed, and nothing in flight but round r's N - 1 selections, due now.
        Then round k's result step is ``s + (2 (k - r) + 1) x latency`` and round k + 1 is decided one
        latency later, each round by the group's shared rounds (R1905); only counters move.
        """
        e = self.engine
        s, lat, n = e.step_no, self.latency, self.n
        msgs = e.pending.get(s)
        if lat < 1 or n < 2 or msgs is None or len(msgs) != n - 1 or len(e.pending) != 1:
            return False
        g = e.agents[0].mem["group"]
        if g is None:
            return False
        r = e.agents[0].mem["round"]
        if r + 1 >= len(g.keys):
            return False
        for a in e.agents:
            m, mods = a.mem, a.modules
            if (m["group"] is not g or m["round"] != r or m["decided"] or m["decide_at"] != s
                    or m["result_at"] != s + lat or m["results"] or m["ballots"] or mods["comm"] != "SELECTING"
                    or mods["motion"] != "IDLE" or mods["search"] != "DONE"):
                return False
        for msg in msgs:
            if msg.kind != "select" or msg.payload["round"] != r or msg.recipients != (COORDINATOR,):
                return False
        r2, t2 = r, s  # round r2 is decided at t2; its result step t2 + lat must be within the budget
        while r2 + 1 < len(g.keys) and t2 + lat <= e.budget:
            r2, t2 = r2 + 1, t2 + 2 * lat
        skipped = r2 - r
        if not skipped:
            return False
        g.close_rounds(r2 - 1)
        del e.pending[s]
        # rounds r .. r2-1: N-1 selections delivered, one result sent and delivered to N-1 agents each;
        # the selections of rounds r+1 .. r2-1 sent (round r2's are sent below)
        e.messages_delivered += skipped * 2 * (n - 1)
        extra = skipped + (skipped - 1) * (n - 1)
        e.messages_sent += extra
        e.next_message_id += extra
        e.step_no = t2 - lat
        sel, keys = g.selections[r2], g.keys
        for a in e.agents:
            m = a.mem
            m.update(round=r2, selection=keys[sel[a.id]], decide_at=t2, result_at=t2 + lat, decided=False)
            w = t2
            if a.id != COORDINATOR:
                e.send(a, "select", {"round": r2, "object": m["selection"]}, recipients=(COORDINATOR,))
                w = t2 + lat
            e.wake_at[a.id] = w
            heapq.heappush(e.wake_heap, (w, a.id))
        e.step_no = t2 - lat + 1
        return True

    def compute_wake(self, a: Agent, now: int) -> float:
        """R1909: CCP's wake-ups, plus the coordinator's decision step and every agent's result step."""
        w = super().compute_wake(a, now)
        m = a.mem
        if a.modules["comm"] == "SELECTING" and m["result_at"] is not None:
            t = m["decide_at"] if a.id == COORDINATOR and not m["decided"] else m["result_at"]
            w = min(w, max(t, now + 1))
        return w


class FastBatchLogic(FastCCPLogic, BatchLogic):
    """R1911-R1912: ccp-batch with each batch's rounds shared, and its announcement wake-ups.

    A batch's replica is built by ``BatchLogic.action_start_batch``; its first selection joins the
    agent to the batch's group (R1905), keyed by the batch's start step, objects, ``CA_j`` and
    ``loc_j``.  Rounds are numbered globally (R1422), so the group's round index is the round
    minus the round at which the batch started.
    """

    #: R1918: under faults each batch's rounds and its announced set are the step logic's.
    FAULT_FREE_ONLY = FastCCPLogic.FAULT_FREE_ONLY + ("get_own_selection", "_unbatched", "event_batch_due",
                                                      "action_start_batch", "action_adopt_batch")

    #: R1953: a batch of at most this many objects x agents computes its rounds in plain Python
    SMALL_GROUP = 400

    #: R1991: every agent files its own known and announced objects (R1912), not the fleet's table
    SHARED_KNOWN = False

    def init_agent(self, a: Agent) -> None:
        super().init_agent(a)
        # ripe: steps at which own announcements ripen; unripe: heap of (sent step, key) of the agent's
        # own objects not yet announced to it (R1421); ripe_keys: the announced objects in no batch,
        # sorted (a delivered found joins it at once: it was sent one latency before, R503)
        a.mem.update(round_base=0, group_replica=None, ripe=deque(), unripe=[], ripe_keys=[], shared_ballot=None)

    def _take_ripe(self, a: Agent) -> list:
        """R1421: the announced objects in no batch (sorted), kept incrementally (the reference scans them all)."""
        m = a.mem
        limit = self.engine.step_no - self.latency
        heap, ripe, batched = m["unripe"], m["ripe_keys"], m["batched"]
        while heap and heap[0][0] <= limit:
            key = heapq.heappop(heap)[1]
            if key not in batched:
                insort(ripe, key)
        return ripe

    def _unbatched(self, a: Agent) -> list:
        """R1421: the announced objects in no batch, as the reference's (a new list)."""
        return list(self._take_ripe(a))

    def event_batch_due(self, a: Agent) -> bool:
        """R1421, R1423 as the reference's, on the kept unbatched objects (nothing copied)."""
        waiting = len(self._take_ripe(a))
        if not waiting:  # batch_size is positive (R1420): no batch is due while no object waits
            return False
        if self.event_all_searched(a):
            return waiting > 0
        batched = len(a.mem["batched"])
        return compute_batch_trigger(waiting + batched, batched, self.batch_size)

    def action_start_batch(self, a: Agent) -> None:
        """R1421-R1422 as the reference's: a batch takes every announced object in no batch; CA_j =
        max(CA_j, B + m x latency); the agent joins the batch's group (R1905), whose object table its
        replica shares, and selects (or skips to the last round, R1926)."""
        m = a.mem
        e = self.engine
        keys = self._unbatched(a)
        m["ripe_keys"] = []
        start = e.step_no
        end = start + len(keys) * self.latency
        cost = m["cost"]
        for j in cost:
            if cost[j] < end:
                cost[j] = end
        m["batched"].update(keys)
        m["batches"].append((start, len(keys)))
        if m["coord_start"] is None:
            m["coord_start"] = start
        g = self._get_group(m, keys)
        m["key_of"] = g.keys
        m["id_of"] = g.id_of
        objects = g.__dict__.get("objects")
        if objects is None:  # one table per group: the replicas only read it
            objects = g.objects = {i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)}
        m["replica"] = m["group_replica"] = CoordinationState(
            objects=objects, cost=cost, location=m["location"], unscheduled=list(range(len(keys))),
            moves=e.scenario.moves)
        m["group"] = g
        m["round_base"] = m["round"]
        if not (self.skip_batch_rounds and self.process_batch_skip(a)):
            super()._select_and_broadcast(a)

    def _emit_schedule(self, a: Agent) -> None:
        if self.engine.recording:  # the record only: nothing else reads what it builds
            super()._emit_schedule(a)

    def get_group_round(self, a: Agent) -> int:
        """R1422, R1905: rounds continue from batch to batch; the group counts from its batch's first."""
        return a.mem["round"] - a.mem["round_base"]

    def _get_group(self, m: dict, keys: list):
        """R1905: the group of the batch starting now with ``keys`` and the agent's CA_j and loc_j (R1422).

        The first agent of a group creates its rounds: plain Python for a small batch, else
        :class:`SharedRounds` (R1953).  ``cost`` and ``location`` hold agents 0 .. N - 1 in order.
        """
        e = self.engine
        costs, locations = tuple(m["cost"].values()), tuple(m["location"].values())
        sig = ("batch", e.step_no, tuple(keys), costs, locations)
        groups = e.coord_groups
        g = groups.get(sig)
        if g is None:
            n = self.n
            rounds = SmallRounds if len(keys) * n <= self.SMALL_GROUP else _SharedRounds
            g = groups[sig] = rounds(keys, list(costs), list(locations), n, e.scenario.moves)
        return g

    def _join_group(self, a: Agent) -> None:
        """R1905: the group of agents whose new batch replica is this agent's (created by the first)."""
        m = a.mem
        m["group"] = self._get_group(m, m["key_of"])
        m["group_replica"] = m["replica"]
        m["round_base"] = m["round"]

    def _select_and_broadcast(self, a: Agent) -> None:
        if a.mem["group_replica"] is not a.mem["replica"]:  # the first round of a new batch
            self._join_group(a)
            if self.skip_batch_rounds and self.process_batch_skip(a):
                return
        super()._select_and_broadcast(a)

    @property
    def skip_batch_rounds(self) -> bool:
        """R1926: whether a batch's non-final rounds are jumped over (no sink, the perfect channel)."""
        e = self.engine
        return not e.recording and type(e.channel) is PerfectChannel

    def process_batch_skip(self, a: Agent) -> bool:
        """R1926: at the start of a batch of m objects at step B, jump agent ``a`` to the batch's last round.

        Rounds 0 .. m - 2 are closed on the group's shared rounds (R1905) without being stepped; the
        agent holds the group's selection of round m - 1 and that round's deadline ``B + m x latency``
        (the batch's end, R1422), at which the round closes on the group's ballot and the batch as
        before.  No selection of the batch is sent: all m count as sent and delivered (ids advance
        as if sent).  False (nothing done) for a batch that would end after the budget.
        """
        e = self.engine
        m = a.mem
        g = m["group"]
        size = len(g.keys)
        lat = self.latency
        end = e.step_no + size * lat
        if size < 1 or lat < 1 or end > e.budget:
            return False
        g.close_rounds(size - 2)
        e.messages_sent += size
        e.next_message_id += size
        e.messages_delivered += size * len(e.get_broadcast_recipients(a.id))
        m["round"] = m["shared_ballot"] = m["round_base"] + size - 1
        m["selection"] = g.keys[g.get_selection(size - 1, a.id)]
        m["deadline"] = end
        return True

    def process_shared_decision(self, a: Agent) -> tuple:
        """R1905; R1926: the last round of a jumped-over batch closes on the group's ballot (no selection
        was sent), any other round as CCP's (the agent's ballot must be the group's)."""
        m = a.mem
        if m["shared_ballot"] != m["round"]:
            return super().process_shared_decision(a)
        m["shared_ballot"] = None
        return m["group"].get_round(self.get_group_round(a))

    def action_adopt_batch(self, a: Agent) -> None:
        """R1422, R1424 as the reference's: the replica takes the group's final CA_j, loc_j and
        assignments; its schedule and own tasks grow by the batch's (computed once per group, R1905)."""
        m = a.mem
        g = m["group"]
        state = m["replica"]
        final = g.__dict__.get("final")
        if final is None:  # every replica of the group ends the same (R1905)
            costs, locations = g.get_final_state()
            keys = g.keys
            part = [(keys[opt], agents, start, finish) for _, opt, _, agents, start, finish in g.rounds]
            tasks = [[k for k, agents, _, _ in part if j in agents] for j in range(self.n)]
            final = g.final = (costs, locations, [Assignment(opt, agents, start, finish)
                                                  for _, opt, _, agents, start, finish in g.rounds], part, tasks)
        costs, locations, assignments, part, tasks = final
        for j in range(self.n):
            state.cost[j] = costs[j]
            state.location[j] = locations[j]
        state.assignments[:] = assignments
        state.unscheduled.clear()
        m["schedule"] = m["schedule"] + part
        m["tasks"] = m["tasks"] + tasks[a.id]
        self._emit_schedule(a)
        m["coord_end"] = self.engine.step_no

    def get_round_step(self):
        """R1966: the engine tries :meth:`process_round_step` first at every interesting step."""
        self.round_row = next(t for t in self.engine.protocol.module("comm").outgoing("SELECTING")
                              if t.event == "round_closed")
        return self.process_round_step if self.round_row.realizes is None else None

    def is_quiet_at(self, a: Agent, s: int) -> bool:
        """R1966: whether no row of agent ``a`` but its comm ``round_closed`` can fire in step ``s``.

        Its search neither senses nor ends at ``s`` (R1904), its motion does not arrive at ``s``
        and is not DECISION; a WAITING agent stays so unless another agent joins (it arrives).
        """
        e = self.engine
        mods = a.modules
        if mods["search"] == "SEARCHING":
            plan, i = a.mem["sense_plan"], a.mem["sense_next"]
            if (i < len(plan) and plan[i][0] <= s) or e.search_end[a.id] <= s:
                return False
        motion = mods["motion"]
        if motion in ("HELPING", "MOVING"):
            _, t0, p0, target = e.segment[a.id]
            return t0 + get_distance(p0, target, e.scenario.moves) > s
        return motion in ("SWEEPING", "IDLE", "WAITING")

    def process_round_step(self, due: list[int]) -> bool:
        """R1966: a step in which every agent closes the same non-final round of one batch and nothing
        else can happen (every agent quiet, only the round's N selections due); False if not one.

        Each agent in id order emits its decision, broadcasts its next selection and fires its comm
        ``round_closed`` row, as R1907's; then its next wake-up is computed as after any step (with a
        latency of 1 it is the new deadline ``s + 1``: a quiet agent's other wake-ups are after ``s``).
        """
        e = self.engine
        s = e.step_no
        msgs = self.get_round_messages(due)
        if msgs is None:
            return False
        a0 = e.agents[0].mem
        g = a0["group"]
        if g is None or a0["group_replica"] is not a0["replica"]:
            return False
        k = a0["round"]
        kg = k - a0["round_base"]
        if kg + 1 >= len(g.keys):
            return False
        sel = g.selections[kg]
        for j, (a, msg) in enumerate(zip(e.agents, msgs)):
            m = a.mem
            if (msg.sender != j or msg.kind != "select" or m["group"] is not g or m["round"] != k
                    or m["round_base"] != a0["round_base"] or m["group_replica"] is not m["replica"]
                    or m["deadline"] != s or a.modules["comm"] != "SELECTING" or m["ballots"]
                    or msg.payload["round"] != k or msg.payload["object"] != g.keys[sel[j]]
                    or not self.is_quiet_at(a, s)):
                return False
        self.process_round_pass(s, msgs, g, k, kg, self.round_row)  # R1966: as R1907's pass
        lat = self.latency
        wake_at = e.wake_at
        for a in e.agents:
            if lat == 1:  # every other wake-up of a quiet agent is after s: the deadline s + 1 comes first
                w = s + 1
            else:
                e.materialize(a, s)
                w = self.compute_wake(a, s)
            if w != wake_at[a.id]:
                wake_at[a.id] = w
                if w != INF:
                    heapq.heappush(e.wake_heap, (w, a.id))
        e.step_no = s + 1
        return True

    def file_message(self, a: Agent, msg: Message) -> bool:
        """R1912: a ``found`` is announced on delivery (R1421); it makes a LISTENING recipient run if a batch is due."""
        enables = super().file_message(a, msg)
        if msg.kind == "found":
            m = a.mem
            key = msg.payload["object"]
            m["announced"][key] = msg.sent_at
            if key not in m["batched"]:  # announced from its delivery on (sent one latency before, R503)
                insort(m["ripe_keys"], key)
            return a.modules["comm"] == "LISTENING" and self.event_batch_due(a)
        return enables

    def file_broadcast(self, msg: Message, hot: set[int]) -> bool:
        """R1912, R1954: a ``found`` filed for every recipient at once (each LISTENING recipient for
        which a batch is then due joins ``hot``); the other kinds as CCP's."""
        if msg.kind != "found":
            return super().file_broadcast(msg, hot)
        agents = self.engine.agents
        key, t = msg.payload["object"], msg.sent_at
        for r in msg.recipients:
            a = agents[r]
            m = a.mem
            m["known"].add(key)
            m["announced"][key] = t
            if key not in m["batched"]:  # announced from its delivery on (R1421, R503)
                insort(m["ripe_keys"], key)
            if a.modules["comm"] == "LISTENING" and self.event_batch_due(a):
                hot.add(r)
        if self.wake_sender_on_delivery:
            self.process_sender_announcement(msg, hot)
        return True

    @property
    def wake_sender_on_delivery(self) -> bool:
        """R1927: whether a sender runs for its own announcement from its found's delivery (no sink, the
        perfect channel: ``file_broadcast`` files every delivery), not from a timer."""
        e = self.engine
        return not e.recording and type(e.channel) is PerfectChannel

    def process_sender_announcement(self, msg: Message, hot: set[int]) -> None:
        """R1927: at its found's delivery the object is announced to its sender too (R1421); a LISTENING
        sender for which a batch is then due joins ``hot``, as a recipient does (R1912)."""
        a = self.engine.agents[msg.sender]
        if a.modules["comm"] == "LISTENING" and self.event_batch_due(a):
            hot.add(msg.sender)

    def action_broadcast_found(self, a: Agent) -> None:
        """R1911: the sender's own objects are announced to it one latency after the broadcast (it is
        due then; without a sink it is run from the delivery instead, R1927)."""
        m = a.mem
        now = self.engine.step_no
        for key in m["to_announce"]:
            heapq.heappush(m["unripe"], (now, key))
        super().action_broadcast_found(a)
        if not self.wake_sender_on_delivery:
            m["ripe"].append(now + self.latency)

    def compute_wake(self, a: Agent, now: int) -> float:
        """R1911: CCP's wake-ups, plus, while LISTENING, the own announcements and the all-searched step."""
        w = super().compute_wake(a, now)
        m = a.mem
        ripe = m["ripe"]
        while ripe and ripe[0] <= now:
            ripe.popleft()
        if a.modules["comm"] == "LISTENING":
            if ripe:
                w = min(w, ripe[0])
            start = self.get_roster_start(m["roster"])
            if start is not None and start > now:
                w = min(w, start)
        return w

