"""The fast engine's protocol logics (SPEC.md chapter 19): analytic sensing, shared rounds, wake-ups.

:class:`FastCCPLogic` and :class:`FastHCPLogic` subclass the step logics (``ostlab.refimpl.ccp``,
``ostlab.refimpl.hcp``): every row binding is the step logic's unless a method here says how the
fast engine computes the same thing sooner (R1901-R1908).  The engine that runs them is
``ostlab.refimpl.fast.engine``; the CCP variants' fast logics are ``ostlab.refimpl.fast.variants``.
"""

from __future__ import annotations

import heapq

import numpy as np

from ...spec.errors import InterpreterBug
from ...spec.events import (
    TOPIC_DECISION,
    TOPIC_FSA,
    TOPIC_OBJECT,
    TOPIC_SCHEDULE,
)
from ...spec.scenario import ObjectKey
from ...spec.hcp import is_task_done_by_counts
from ...spec.world import Cell, get_distance
from ...spec.world import get_position_after as _get_position_after
from ..ccp import CCPLogic, compute_coordination_start
from .coord import SharedRounds
from ..hcp import FREE_MOTION, HCPLogic
from ..channel import INF, PerfectChannel
from ..configuration import Agent, Broadcast, Message
from .shared import CountsView, HeldView, KnownView, RosterView

__all__ = ["FastCCPLogic", "FastHCPLogic", "INF", "get_position_after", "compute_sense_steps",
           "compute_sweep_arrivals", "compute_execution", "CCP_MESSAGE_KINDS", "HCP_MESSAGE_KINDS"]



def _sign(v: int) -> int:
    return (v > 0) - (v < 0)


def get_position_after(position: Cell, target: Cell, k: int, moves: int = 8) -> Cell:
    """R1904: the cell after ``k`` steps from ``position`` toward ``target`` (R102, in O(1)).

    >>> get_position_after((0, 0), (5, 2), 3)
    (3, 2)
    >>> get_position_after((0, 0), (5, 2), 99)
    (5, 2)
    """
    if moves != 8:
        return _get_position_after(position, target, k, moves)  # R107
    # each coordinate moves by its sign, at most k steps: the difference clamped to [-k, k]
    dx, dy = target[0] - position[0], target[1] - position[1]
    return (position[0] + (k if dx > k else -k if dx < -k else dx),
            position[1] + (k if dy > k else -k if dy < -k else dy))


def compute_sweep_arrivals(base: Cell, path: list[Cell], moves: int = 8) -> list[int]:
    """R1904: the step at whose start an agent sweeping from ``base`` at step 0 stands on waypoint k."""
    out, t, pos = [], 0, base
    for w in path:
        t += get_distance(pos, w, moves)
        out.append(t)
        pos = w
    return out


def _sweep_pieces(base: Cell, path: list[Cell], moves: int = 8) -> list[tuple[int, int, int, int, int, int]]:
    """The sweep as straight pieces (t0, x0, y0, dx, dy, length): a move is diagonal, then straight.

    With 4 moves (R107) a move is along x, then along y (no diagonal piece).
    """
    pieces = [(0, base[0], base[1], 0, 0, 0)]
    t, (x, y) = 0, base
    for w in path:
        ax, ay = abs(w[0] - x), abs(w[1] - y)
        sx, sy = _sign(w[0] - x), _sign(w[1] - y)
        diag = min(ax, ay) if moves == 8 else 0
        if moves == 4 and ax:
            pieces.append((t, x, y, sx, 0, ax))
            t, x = t + ax, x + sx * ax
            ax = 0
        if diag:
            pieces.append((t, x, y, sx, sy, diag))
            t, x, y = t + diag, x + sx * diag, y + sy * diag
        rest = max(ax, ay) - diag
        if rest:
            dx, dy = (sx, 0) if ax > ay else (0, sy)
            pieces.append((t, x, y, dx, dy, rest))
            t, x, y = t + rest, x + dx * rest, y + dy * rest
    return pieces


def compute_sense_steps(base: Cell, path: list[Cell], cells: list[Cell], sensor_range: int,
                        moves: int = 8) -> list[float]:
    """R1904, R404: for each cell, the first step at whose start a sweeping agent senses it (inf: never).

    Along a piece ``p + d k`` (``0 <= k <= length``) each coordinate is within ``r`` of the cell for
    an interval of ``k``; the first sensing is the smallest ``k`` in the intersection.

    >>> compute_sense_steps((0, 0), [(1, 1), (8, 1)], [(5, 3), (9, 0), (5, 9)], 1)
    [inf, 8, inf]
    """
    if not cells:
        return []
    r = sensor_range
    p = np.array(_sweep_pieces(base, path, moves), dtype=np.int64)
    t0, x0, y0, dx, dy, ln = (p[:, i][:, None] for i in range(6))
    big = np.int64(1 << 40)
    out: list[float] = []
    step = max(1, SENSE_BLOCK // len(p))  # R1994: the pieces x cells matrices in blocks of bounded size
    for first in range(0, len(cells), step):
        c = np.array(cells[first:first + step], dtype=np.int64)
        out.extend(_first_sensings(t0, x0, y0, dx, dy, ln, c[:, 0][None, :], c[:, 1][None, :], r, big))
    return out


#: R1994: the most pieces x cells one block of the first-sensing computation holds (int64 entries)
SENSE_BLOCK = 1 << 18


def _first_sensings(t0, x0, y0, dx, dy, ln, ox, oy, r, big) -> list[float]:
    """R1904: the first sensing step of each cell of one block (columns ``ox, oy``) over the pieces (rows)."""

    def interval(q0, d, o):
        # k with |q0 + d k - o| <= r
        lo = np.where(d == 0, np.where(np.abs(q0 - o) <= r, 0, big), np.where(d > 0, o - r - q0, q0 - o - r))
        hi = np.where(d == 0, np.where(np.abs(q0 - o) <= r, big, -1), np.where(d > 0, o + r - q0, q0 - o + r))
        return lo, hi

    lox, hix = interval(x0, dx, ox)
    loy, hiy = interval(y0, dy, oy)
    lo = np.maximum(np.maximum(lox, loy), 0)
    hi = np.minimum(np.minimum(hix, hiy), ln)
    first = np.where(lo <= hi, t0 + lo, big).min(axis=0)
    return [float("inf") if v >= big else int(v) for v in first.tolist()]


#: R1905, R1953: CCP's coordination computed once for every replica fed the same inputs
_SharedRounds = SharedRounds


def init_sense_plan(engine, a: Agent) -> None:
    """R1904: the steps at which the agent's sweep first senses each of its own objects, in order."""
    own = a.mem["unfound"]
    sc = engine.scenario
    steps = sc.get_derived(("sense_steps", a.id, tuple(own)), lambda: compute_sense_steps(
        sc.get_start(a.id), sc.sweep_paths[a.id], [(k[0], k[1]) for k in own], sc.sensor_range, sc.moves))
    a.mem["sense_plan"] = sorted((s, k) for s, k in zip(steps, own) if s != INF)
    a.mem["sense_next"] = 0


def process_sense_plan(a: Agent, progress: int) -> None:
    """R1904: the own objects first sensed at sweep ``progress`` and still unfound, in key order.

    Every plan entry before ``progress`` must have been taken already: an unfound object left
    behind means the agent was not run when it should have been (an ``InterpreterBug``).
    """
    m = a.mem
    plan, i = m["sense_plan"], m["sense_next"]
    sensed = []
    while i < len(plan) and plan[i][0] <= progress:
        if plan[i][0] < progress and plan[i][1] in m["unfound"]:
            raise InterpreterBug(f"fast engine: agent {a.id} missed sensing {plan[i][1]}")
        sensed.append(plan[i][1])
        i += 1
    m["sense_next"] = i
    m["sensed"] = sorted(k for k in sensed if k in m["unfound"]) if sensed else []


def compute_execution(schedule: list, free: list[int], loc: list, moves: int = 8,
                      arrival: dict | None = None) -> None:
    """R1964: carry out ``schedule`` from each agent's free step and cell, updating both in place.

    In schedule order each object is lifted in the step its last carrier arrives (R803: an agent
    departs in the step it is free and arrives ``d`` steps later, R102) and delivered one carry
    later (R804); its carriers are then free there.  ``arrival`` maps an agent already on its way
    to (or waiting at) its next object to that object's key and its arrival step.

    >>> free, loc = [0, 0], [(0, 0), (3, 0)]
    >>> compute_execution([((1, 0, 1, 5, 2), (0, 1), 0, 0)], free, loc)
    >>> free, loc
    ([7, 7], [(1, 5), (1, 5)])
    """
    arrival = dict(arrival or {})
    for key, who, _, _ in schedule:
        cell = (key[0], key[1])
        lift = 0
        for j in who:
            at = arrival.pop(j, None)
            if at is not None and at[0] != key:
                raise InterpreterBug(f"fast engine: agent {j} is on its way to another object than {key}")
            t = at[1] if at is not None else free[j] + get_distance(loc[j], cell, moves)
            lift = max(lift, t)
        dest = (key[2], key[3])
        finish = lift + get_distance(cell, dest, moves)
        for j in who:
            free[j], loc[j] = finish, dest


#: The message kinds CCP sends (R501, R701-R705).
CCP_MESSAGE_KINDS = ("found", "search_done", "select")


class FastCCPLogic(CCPLogic):
    """R1901-R1905: CCP's logic with analytic sensing, shared rounds and wake-up times."""

    #: R1913: the shared-round methods (R1905) that assume identical replicas; a faulty run takes
    #: the step logic's own (fault-hooked) methods of these names instead.
    FAULT_FREE_ONLY = ("action_start_coordination", "_select_and_broadcast", "guard_objects_remain",
                       "guard_no_objects_remain", "action_close_round", "action_adopt_schedule")

    #: R1991: whether the agents' known objects are views of the fleet's table (ccp-batch files its own)
    SHARED_KNOWN = True

    def init_agent(self, a: Agent) -> None:
        super().init_agent(a)
        init_sense_plan(self.engine, a)
        m = a.mem
        m["group"] = None
        tables = self.engine.shared_tables
        if tables is not None:  # R1988: over the perfect channel, the broadcasts are filed once
            m["roster"] = RosterView(tables, a.id)
            if self.SHARED_KNOWN:
                m["known"] = KnownView(tables)

    def begin_step(self, a: Agent) -> None:
        """R404 (analytic): the objects first sensed now, in key order (the inbox is filed on delivery).

        A CCP agent sweeps from step 0 without a pause, so its sweep progress is the step number.
        """
        process_sense_plan(a, self.engine.step_no)

    def file_message(self, a: Agent, msg: Message) -> bool:
        """R1902: file a delivered message as begin_step would; True if it may enable a row.

        Only ``search_done`` can (it may complete the roster, R702); ``found`` and ``select`` feed
        tables read at coordination start and at round deadlines, which are timers.
        """
        if msg.kind not in CCP_MESSAGE_KINDS:
            raise InterpreterBug(f"fast engine: unknown message kind {msg.kind!r}")
        super().file_message(a, msg)
        return msg.kind == "search_done"

    def file_broadcast(self, msg: Message, hot: set[int]) -> bool:
        """R1988: file a broadcast ``found``, ``search_done`` or ``select`` once, into the fleet's tables
        (R1989-R1991); a ``search_done`` recipient whose roster it completes joins ``hot`` (R1990).
        False (file it per recipient) for a message to chosen recipients, another kind, or under faults."""
        tables = self.engine.shared_tables
        if tables is None or type(msg.recipients) is not Broadcast:
            return False
        p = msg.payload
        kind = msg.kind
        if kind == "found" and self.SHARED_KNOWN:
            tables.file_found(p["object"])
        elif kind == "select":  # R705: into the fleet's ballot of its round
            tables.file_selection(p["round"], msg.sender, p["object"])
        elif kind == "search_done":
            tables.file_search_end(msg.sender, (p["step"], p["position"]))
            self.touch_complete_rosters(msg, hot)
        else:
            return False
        return True

    def touch_complete_rosters(self, msg: Message, hot: set[int]) -> None:
        """R1990: the recipients whose roster the delivered search end completes join ``hot``: all of
        them when every end is delivered; when all but one agent's are, that agent, if it has filed
        its own (its roster then holds all N); nobody before."""
        tables = self.engine.shared_tables
        delivered, n = len(tables.roster), self.n
        if delivered == n:
            hot.update(msg.recipients)
        elif delivered == n - 1:
            last = next(j for j in range(n) if j not in tables.roster)
            if self.engine.agents[last].mem["roster"].own is not None:
                hot.add(last)

    def get_roster_start(self, roster) -> int | None:
        """R702: S = max_j T_j + latency once the roster holds all N search ends (else None); on a
        roster view (R1990) the largest end is read in O(1)."""
        if type(roster) is RosterView:
            if len(roster.shared.roster) < self.n - 1 or len(roster) < self.n:  # (at most one entry more)
                return None
            return compute_coordination_start((roster.get_latest_end(),), self.latency)
        if len(roster) < self.n:
            return None
        return compute_coordination_start((t for t, _ in roster.values()), self.latency)

    def event_all_searched(self, a: Agent) -> bool:
        """R702 as the step logic's, on a roster view in O(1) (R1990)."""
        roster = a.mem["roster"]
        if type(roster) is not RosterView:
            return super().event_all_searched(a)
        start = self.get_roster_start(roster)
        return start is not None and self.engine.step_no >= start

    # -- coordination on shared rounds (R1905) ---------------------------------------------
    def get_object_table(self, a: Agent) -> tuple:
        """R703, R1954, R1991: the agent's known objects in key order and a token of them; replicas that
        know the same objects share one list (one that knows exactly the fleet's, in O(1))."""
        known = a.mem["known"]
        if isinstance(known, KnownView) and known.is_shared():
            tables = self.engine.shared_tables
            return ("shared", tables.known_version), tables.get_known_sorted()
        known_lists = self.engine.known_lists
        for token, (seen, keys) in enumerate(known_lists):
            if seen == known:
                return token, keys
        keys = sorted(known)
        known_lists.append((frozenset(known), keys))
        return len(known_lists) - 1, keys

    def get_roster_locations(self, a: Agent) -> tuple:
        """R703, R1954, R1990: every loc_j from the agent's roster and a token of them; replicas with the
        same roster share one list (one whose roster is the fleet's, in O(1))."""
        roster = a.mem["roster"]
        rosters = self.engine.__dict__.setdefault("roster_lists", [])
        if isinstance(roster, RosterView) and roster.is_shared():
            entries = roster.shared.roster
            for place, (seen, locations) in enumerate(rosters):
                if seen is entries:
                    return place, locations
        else:
            entries = dict(roster)
            for place, (seen, locations) in enumerate(rosters):
                if seen == entries:
                    return place, locations
        locations = [tuple(entries[j][1]) for j in range(self.n)]
        rosters.append((entries, locations))
        return len(rosters) - 1, locations

    def action_start_coordination(self, a: Agent) -> None:
        m = a.mem
        token, keys = self.get_object_table(a)
        start = self.get_coordination_start(a)
        place, locations = self.get_roster_locations(a)
        sig = (start, token, place)
        groups = self.engine.coord_groups
        if sig not in groups:
            groups[sig] = _SharedRounds(keys, start + self.get_coordination_length(len(keys)), locations, self.n,
                                        self.engine.scenario.moves)
        g = groups[sig]
        m["group"] = g
        m["coord_start"] = start
        m["key_of"] = keys
        m["id_of"] = g.id_of
        m["replica"] = None
        m["round"] = 0
        if keys:
            self._select_and_broadcast(a)

    def get_group_round(self, a: Agent) -> int:
        """R1905: the index of the agent's current round among its group's rounds (CCP: the round)."""
        return a.mem["round"]

    def get_own_selection(self, a: Agent) -> ObjectKey:
        """R1905, R704 (1): the agent's selection, read from its group's shared round."""
        g = a.mem["group"]
        return g.keys[g.get_selection(self.get_group_round(a), a.id)]

    def guard_objects_remain(self, a: Agent) -> bool:
        return self.get_group_round(a) < len(a.mem["key_of"])

    def guard_no_objects_remain(self, a: Agent) -> bool:
        return self.get_group_round(a) >= len(a.mem["key_of"])

    def process_shared_decision(self, a: Agent) -> tuple:
        """R1905, R704-R705: the agent's ballot of its current round is the group's; emit its decision."""
        m = a.mem
        g: _SharedRounds = m["group"]
        k = m["round"]
        closing = g.get_round(self.get_group_round(a))
        ballot = self.get_checked_ballot(a, k, closing[0], g)
        shared, opt, threshold, agents, start, finish = closing
        e = self.engine
        if e.recording:
            world = e.object_by_key
            e.emit(TOPIC_DECISION, {
                "step": e.step_no, "agent": a.id, "round": k,
                "selections": [[s, world[key].id] for s, key in ballot],
                "opt": world[g.keys[opt]].id, "threshold": threshold,
                "assigned": list(agents), "start": start, "finish": finish,
                **self.get_decision_extra(a),
            })
        return closing

    def get_checked_ballot(self, a: Agent, k: int, shared: list, group) -> list:
        """R1905, R1989: agent ``a``'s ballot of round ``k`` (its own selection, the selections filed for
        it and those of the fleet's ballot from the others), which must equal the group's ``shared``.

        When the fleet's ballot holds exactly the group's selections (checked once per round) and
        nothing else was filed for the agent, its ballot is the group's iff its own selection is its
        entry there: O(1) per agent.  Otherwise the ballot is built and compared entry by entry.
        """
        m = a.mem
        own = (a.id, m["selection"])
        filed = m["ballots"].pop(k, [])
        tables = self.engine.shared_tables
        fleet = tables.take_ballot(k) if tables is not None and k in tables.ballots else {}
        if (fleet and not filed and len(shared) == self.n and shared[a.id] == own
                and tables.is_ballot_shared(k, fleet, group, shared)):
            return shared
        ballot = [own] + filed + [(j, key) for j, key in fleet.items() if j != a.id]
        ballot.sort()
        if ballot != shared:
            raise InterpreterBug(f"fast engine: agent {a.id}'s ballot of round {k} differs from the shared one")
        return ballot

    def action_close_round(self, a: Agent) -> None:
        self.process_shared_decision(a)
        m = a.mem
        m["round"] += 1
        m["deadline"] = None
        if self.guard_objects_remain(a):
            self._select_and_broadcast(a)

    def action_adopt_schedule(self, a: Agent) -> None:
        m = a.mem
        g: _SharedRounds | None = m["group"]
        e = self.engine
        if g is None or not g.keys:
            m["schedule"], m["tasks"] = [], []
            if e.recording:
                e.emit(TOPIC_SCHEDULE, {"step": e.step_no, "agent": a.id, "schedule": [],
                                        "makespan": m["coord_start"]})
            return
        if "schedule" not in g.__dict__:
            g.schedule = [(g.keys[opt], agents, s, f) for _, opt, _, agents, s, f in g.rounds]
            g.tasks = {j: [] for j in range(self.n)}
            for key, agents, _, _ in g.schedule:
                for j in agents:
                    g.tasks[j].append(key)
            world = e.object_by_key
            g.schedule_json = [(world[k].id, ag, s, f) for k, ag, s, f in g.schedule]
        m["schedule"] = g.schedule
        m["tasks"] = g.tasks[a.id]
        if e.recording:
            e.emit(TOPIC_SCHEDULE, {
                "step": e.step_no, "agent": a.id,
                "schedule": [{"object": i, "agents": list(ag), "start": s, "finish": f}
                             for i, ag, s, f in g.schedule_json],
                "makespan": g.makespan,
            })

    def get_round_step(self):
        """R1907: the engine tries :meth:`process_round_step` first at every interesting step (CCP only)."""
        return self.process_round_step if self.engine.round_row is not None else None

    def get_round_messages(self, due: list[int]) -> list | None:
        """R1907, R1966: the messages due now if every agent is due and exactly N arrive (what a
        one-pass round step needs first), else None."""
        e = self.engine
        msgs = e.pending.get(e.step_no)
        n = self.n
        if e.shared_tables is not None and e.shared_tables.ballots:  # a fleet's ballot is filed (R1989)
            return None
        return msgs if msgs and len(msgs) == n and len(due) == n else None

    def process_round_step(self, due: list[int]) -> bool:
        """R1907: a step in which every agent closes the same non-final round; False if it is not one.

        Then the step is known in full: the round's N selections arrive, and each agent in id order
        emits its decision, broadcasts its next selection and fires its comm ``round_closed`` row;
        nothing else can fire (search DONE, motion IDLE until the schedule is complete).
        """
        e = self.engine
        s = e.step_no
        msgs = self.get_round_messages(due)
        if msgs is None:
            return False
        g = self.engine.agents[0].mem["group"]
        if g is None:
            return False
        k = e.agents[0].mem["round"]
        if k + 1 >= len(g.keys):
            return False
        sel = g.selections[k]
        for j, (a, msg) in enumerate(zip(e.agents, msgs)):
            m = a.mem
            mods = a.modules
            if (msg.sender != j or msg.kind != "select" or m["group"] is not g or m["round"] != k
                    or m["deadline"] != s or mods["comm"] != "SELECTING" or mods["motion"] != "IDLE"
                    or mods["search"] != "DONE" or m["ballots"] or msg.payload["round"] != k
                    or msg.payload["object"] != g.keys[sel[j]]):
                return False
        self.process_round_pass(s, msgs, g, k, k, e.round_row)
        lat = self.latency
        e.step_no = s + 1
        for a in e.agents:
            e.wake_at[a.id] = s + lat
            heapq.heappush(e.wake_heap, (s + lat, a.id))
        if not e.recording:
            self.skip_quiet_rounds(s, k + 1)
        return True

    def process_round_pass(self, s: int, msgs: list, g, k: int, kg: int, row) -> None:
        """R1907, R1966: the one-pass round step itself: the round's N selections delivered, then each
        agent in id order reports round ``k``'s decision (the group's round ``kg``), sends its next
        selection and fires its comm ``row`` (with its ``agent`` transition when the row realizes one)."""
        e = self.engine
        del e.pending[s]
        rec = e.recording
        if not rec and type(e.channel) is PerfectChannel:  # R1954: R523's delivery, nothing to record or file
            e.messages_delivered += sum(len(msg.recipients) for msg in msgs)
        else:
            e.channel.deliver(msgs, None)  # R1936: the round's ballots are the group's, known already
        sink = e.sink
        ballot, opt, threshold, agents, start, finish = g.get_round(kg)
        nxt = g.selections[kg + 1]
        lat = self.latency
        if rec:
            world = e.object_by_key
            sel_json = [[j, world[key].id] for j, key in ballot]
            opt_id = world[g.keys[opt]].id
        for a in e.agents:
            m = a.mem
            if rec:
                sink.emit(TOPIC_DECISION, s, {
                    "step": s, "agent": a.id, "round": k, "selections": [list(x) for x in sel_json],
                    "opt": opt_id, "threshold": threshold, "assigned": list(agents), "start": start,
                    "finish": finish, **self.get_decision_extra(a)})
            m["round"] = k + 1
            m["selection"] = g.keys[nxt[a.id]]
            m["deadline"] = s + lat
            e.send(a, "select", {"round": k + 1, "object": m["selection"]})
            if rec:
                if e.emit_fsa is not None:  # TRACE.md R1281
                    e.emit_fsa(s, a.id, "comm", row.source, row.event, row.target, None)
                else:
                    sink.emit(TOPIC_FSA, s, {"step": s, "agent": a.id, "module": "comm", "from": row.source,
                                             "event": row.event, "to": row.target})
                if row.realizes:
                    before = e.state_of(a.modules)
                    e.report_agent_fsa(a.id, before, row.realizes, before)

    def skip_quiet_rounds(self, s: int, r: int) -> None:
        """R1954: without a sink, jump over the rounds that would close in lockstep, as one step.

        Round ``r``'s selections were sent at step ``s`` and nothing else is in flight: every later
        non-final round closes ``latency`` steps after the previous one, exactly as
        :meth:`process_round_step` would close it, and emits nothing without a sink.  Only the
        counters move; the run resumes with round ``r2``'s selections in flight, sent at ``t - lat``.
        """
        e = self.engine
        lat = self.latency
        if lat < 1 or len(e.pending) != 1 or type(e.channel) is not PerfectChannel or e.get_next_layer_step() != INF:
            return
        g: _SharedRounds = e.agents[0].mem["group"]
        r2, t = r, s + lat  # round r2's selections are in flight, due at t
        while r2 + 1 < len(g.keys) and t <= e.budget:
            g.close_rounds(r2)  # round r2 closes at step t
            r2 += 1
            t += lat
        skipped = r2 - r
        if not skipped:
            return
        n = self.n
        del e.pending[s + lat]
        e.messages_delivered += skipped * sum(len(e.get_broadcast_recipients(j)) for j in range(n))
        e.messages_sent += (skipped - 1) * n  # rounds r+1 .. r2-1; round r2's are sent below
        e.next_message_id += (skipped - 1) * n
        e.step_no = t - lat
        sel, keys = g.selections[r2], g.keys
        for a in e.agents:
            m = a.mem
            m["round"] = r2
            m["selection"] = keys[sel[a.id]]
            m["deadline"] = t
            e.send(a, "select", {"round": r2, "object": m["selection"]})
            e.wake_at[a.id] = t
            heapq.heappush(e.wake_heap, (t, a.id))
        e.step_no = t - lat + 1

    def process_execution(self) -> bool:
        """R1964: without a sink, once coordination is over for every agent, the rest of the run in closed form.

        Called after each sparse step; True once it need not be asked again (done, or not applicable:
        then the engine steps on as before).  From each agent's motion at the end of the step (its
        current object and when it arrives there, or when it delivers the object it carries), the
        remaining objects are carried out in schedule order by :func:`compute_execution`.
        """
        e = self.engine
        agents = e.agents
        for a in agents:
            if a.modules["comm"] != "SCHEDULED":
                return False
        if e.pending:
            return True
        s, moves = e.step_no - 1, e.scenario.moves
        schedule = agents[0].mem["schedule"]
        remaining = [x for x in schedule if not e.object_by_key[x[0]].lifted]
        expected: dict[int, list] = {j: [] for j in range(self.n)}
        for key, who, _, _ in remaining:
            for j in who:
                expected[j].append(key)
        free, loc, arrival = [s] * self.n, [None] * self.n, {}
        for j, a in enumerate(agents):
            m, motion = a.mem, a.modules["motion"]
            if m["schedule"] != schedule:
                return True
            if motion in e.motion_final:
                if expected[j]:
                    return True
                continue
            tasks, i = m["tasks"], m["task_index"]
            if i >= len(tasks) or a.target != tasks[i]:
                return True
            seg = e.segment[j]
            key = a.target
            if motion == "MOVING" and seg[0] == "line":  # lifted: delivered on arrival (R804)
                free[j], loc[j] = seg[1] + get_distance(seg[2], seg[3], moves), (key[2], key[3])
                i += 1
            elif motion == "HELPING" and seg[0] == "line":  # arrives at its object (R802)
                arrival[j] = (key, seg[1] + get_distance(seg[2], seg[3], moves))
            elif motion == "WAITING":  # arrived by now (R803)
                arrival[j] = (key, s)
            else:
                return True
            if tasks[i:] != expected[j]:
                return True
        if any(all(arrival.get(j, (None,))[0] == key and arrival[j][1] <= s for j in who)
               for key, who, _, _ in remaining):
            return True  # an object all of whose carriers wait would have been lifted (R803)
        running = [j for j, a in enumerate(agents) if a.modules["motion"] not in e.motion_final]
        if not running:
            return True
        compute_execution(remaining, free, loc, moves, arrival)
        last = max(free[j] for j in running)
        if last > e.budget:  # the budget ends the run during the execution: it is stepped
            return True
        for j, a in enumerate(agents):
            m = a.mem
            if a.modules["motion"] not in e.motion_final:
                a.finish_step = free[j]
                a.modules["motion"] = "FINISH"
                a.target = None
                m["task_index"] = len(m["tasks"])
                a.position = loc[j]
                e.segment[j] = ("still", loc[j])
            e.wake_at[j] = INF
        for key, _, _, _ in schedule:
            obj = e.object_by_key[key]
            obj.lifted = obj.moved = obj.delivered = True
            obj.position = (key[2], key[3])
            e.committed[key] = 0
        e.wake_heap.clear()
        e.by_target.clear()
        e.carrier_of.clear()
        e.step_no = last + 1
        return True

    # -- carrier counts: who must look again (R1902) -------------------------------------------
    def action_take_next_object(self, a: Agent) -> None:
        super().action_take_next_object(a)
        self.engine.by_target.setdefault(a.target, set()).add(a.id)

    def action_join(self, a: Agent) -> None:
        super().action_join(a)
        self._touch_waiting(a.target)

    def _touch_waiting(self, key: ObjectKey) -> None:
        """R1902: only an agent WAITING for ``key`` reads its carrier count (enough_agents), and only a
        count that reaches the object's need can enable it (R1967)."""
        e = self.engine
        if e.committed.get(key, 0) < e.object_by_key[key].agents_needed:
            return
        agents = e.agents
        for j in e.by_target.get(key, ()):
            if agents[j].modules["motion"] == "WAITING":
                self.engine.touch(j)

    def action_release(self, a: Agent) -> None:
        """R804 as the reference, with the carriers read from the target index."""
        e = self.engine
        key = a.target
        obj = e.object_by_key[key]
        targeting = e.by_target[key]
        if not obj.delivered:
            obj.delivered = True
            obj.position = a.position
            e.carrier_of.pop(obj.id, None)
            if e.recording:
                agents = e.agents
                carriers = sorted(j for j in targeting if agents[j].modules["motion"] == "MOVING")
                e.emit(TOPIC_OBJECT, {"step": e.step_no, "object": obj.id, "event": "delivered",
                                      "agents": carriers, "position": list(obj.position)})
        e.committed[key] -= 1
        a.mem["task_index"] += 1
        a.target = None
        targeting.discard(a.id)
        self._touch_waiting(key)

    def detect_deadlock(self) -> dict | None:
        """R905 exactly as the reference (the final states looked up once)."""
        e = self.engine
        if e.pending or e.step_no == 0:
            return None
        final = e.motion_final
        agents = e.agents
        hint = self.__dict__.get("active_hint", 0)  # R1954: the last active agent found is checked first
        a = agents[hint]
        if a.modules["motion"] not in final and self.is_active(a):
            return None
        live = False
        for a in agents:
            if a.modules["motion"] not in final:
                if self.is_active(a):
                    self.active_hint = a.id
                    return None
                live = True
        if not live:
            return None
        return super().detect_deadlock()

    # -- wake-up times (R1901) ---------------------------------------------------------------
    def get_motion_target(self, a: Agent, activity: str) -> Cell:
        """R1904: where a straight-line activity leads."""
        if activity == "go_to_object":
            return (a.target[0], a.target[1])
        if activity == "carry":
            return (a.target[2], a.target[3])
        raise InterpreterBug(f"fast engine: no motion model for activity {activity!r}")

    def compute_wake(self, a: Agent, now: int) -> float:
        """R1901: the next step after ``now`` at which agent ``a`` may fire a row on its own.

        CCP needs no follow-up step after a firing: its comm and search rows never depend on a
        module state that a later row of the same step can change (R1902).
        """
        mods = a.modules
        m = a.mem
        w = INF
        if mods["search"] == "SEARCHING":
            plan, i = m["sense_plan"], m["sense_next"]
            if i < len(plan):
                w = plan[i][0]
            w = min(w, self.engine.search_end[a.id])
        comm = mods["comm"]
        if comm == "AWAITING":
            start = self.get_roster_start(m["roster"])
            if start is not None:
                w = min(w, start)
        elif comm == "SELECTING" and m["deadline"] is not None:
            w = min(w, m["deadline"])
        motion = mods["motion"]
        if motion == "HELPING":
            w = min(w, self.engine.get_arrival(a, (a.target[0], a.target[1]), now))
        elif motion == "MOVING":
            w = min(w, self.engine.get_arrival(a, (a.target[2], a.target[3]), now))
        return max(w, now + 1)


#: The message kinds HCP sends (R1320-R1340).
HCP_MESSAGE_KINDS = ("help", "closed", "offer", "accept", "release", "delivered", "search_done")


class FastHCPLogic(HCPLogic):
    """R1901-R1904, R1908: HCP's logic with analytic sensing along an interruptible sweep and wake-ups."""

    def init_agent(self, a: Agent) -> None:
        super().init_agent(a)
        init_sense_plan(self.engine, a)
        tables = self.engine.shared_tables
        if tables is not None:  # R1988, R1993: over the perfect channel, the broadcasts are filed once
            a.mem["found_counts"] = CountsView(tables, a.id)
            a.mem["held"] = HeldView(tables, a.id)

    def begin_step(self, a: Agent) -> None:
        """R1304 (analytic): while sweeping, the objects first sensed at the current sweep progress."""
        if a.modules["motion"] != "SWEEPING":
            a.mem["sensed"] = []
            return
        process_sense_plan(a, self.engine.progress[a.id])

    def file_message(self, a: Agent, msg: Message) -> bool:
        """R1908: file a delivered message as begin_step does; True if it may enable one of a's rows."""
        kind = msg.kind
        if kind not in HCP_MESSAGE_KINDS:
            raise InterpreterBug(f"fast engine: unknown message kind {msg.kind!r}")
        super().file_message(a, msg)
        return kind in ("offer", "accept", "release") or self.is_woken_by(a, kind)

    def is_woken_by(self, a: Agent, kind: str) -> bool:
        """R1908: whether a filed message of ``kind`` may enable one of a's rows."""
        if kind in ("offer", "accept", "release"):  # offers_in / answers: stale_offer, late_offer, replies
            return True
        motion = a.modules["motion"]
        if kind == "help":  # held: offer_due (free listeners), outranked (requesters), backing off
            comm = a.modules["comm"]
            return (comm == "LISTENING" and motion in FREE_MOTION) or comm == "REQUESTING" or motion == "BACKOFF"
        if kind == "closed":  # a held request gone: only backoff_over can become true
            return motion == "BACKOFF"
        return motion == "IDLE" and self.event_task_done(a)  # delivered, search_done: only task_done reads them

    def file_broadcast(self, msg: Message, hot: set[int]) -> bool:
        """R1988, R1993: file a broadcast ``help``, ``closed``, ``search_done`` or ``delivered`` once, into
        the fleet's tables; each recipient it may wake (R1908) joins ``hot``.  False (file it per recipient)
        under faults.  A ``search_done`` or ``delivered`` can wake only an agent that knows all N found
        counts, so before the last but one search end is delivered no recipient is looked at."""
        tables = self.engine.shared_tables
        if tables is None or type(msg.recipients) is not Broadcast:
            return False
        kind, p = msg.kind, msg.payload
        if kind == "help":
            tables.file_help(msg.sender, tuple(p["stamp"]), p["attempt"])
        elif kind == "closed":
            tables.file_closed(msg.sender, p["attempt"])
        elif kind == "search_done":
            tables.file_count(msg.sender, p["found"])
        elif kind == "delivered":
            tables.file_event(msg.sender)
        else:
            return False
        if kind in ("search_done", "delivered") and len(tables.counts) < self.n - 1:
            return True
        agents, is_woken_by = self.engine.agents, self.is_woken_by
        hot.update(r for r in msg.recipients if is_woken_by(agents[r], kind))
        return True

    def get_delivered_count(self, a: Agent) -> int:
        """R1340, R1993: the deliveries agent ``a`` knows of: those it counted itself and, from the fleet's
        table, the delivered broadcasts of the others."""
        count = a.mem["delivered"]
        tables = self.engine.shared_tables
        if tables is not None:
            count += tables.events - tables.events_from[a.id]
        return count

    def event_task_done(self, a: Agent) -> bool:
        """R1340 as the step logic's; on the views in O(1) (R1993)."""
        counts = a.mem["found_counts"]
        if type(counts) is not CountsView:
            return super().event_task_done(a)
        if len(counts.shared.counts) < self.n - 1:  # the view holds at most one count more than the fleet's
            return False
        return is_task_done_by_counts(self.n, len(counts), counts.get_total(), self.get_delivered_count(a))

    def detect_deadlock(self) -> dict | None:
        """R1335 exactly as the reference; the last active agent found is looked at first (R1954)."""
        e = self.engine
        if e.pending or e.step_no == 0:
            return None
        a = e.agents[self.__dict__.get("active_hint", 0)]
        if a.modules["motion"] != "FINISH" and self.is_active(a):
            return None
        for a in e.agents:
            if a.modules["motion"] != "FINISH" and self.is_active(a):
                self.active_hint = a.id
                return None
        return super().detect_deadlock()

    def _touch_waiting(self, key: ObjectKey) -> None:
        """R1902, R1967: the agents WAITING for ``key``, when its carrier count reaches the object's need."""
        e = self.engine
        if e.committed.get(key, 0) < e.object_by_key[key].agents_needed:
            return
        for x in e.agents:
            if x.target == key and x.modules["motion"] == "WAITING":
                self.engine.touch(x.id)

    def action_join(self, a: Agent) -> None:
        super().action_join(a)
        self._touch_waiting(a.target)

    def process_unjoin(self, a: Agent) -> None:
        super().process_unjoin(a)
        self._touch_waiting(a.target)

    def process_delivery(self, a: Agent) -> None:
        e = self.engine
        obj = e.object_by_key[a.target]
        if not obj.delivered:
            obj.position = a.position
            e.carrier_of.pop(obj.id, None)
        super().process_delivery(a)
        self._touch_waiting(a.target)

    def get_motion_target(self, a: Agent, activity: str) -> Cell:
        """R1904: where a straight-line activity leads (returning: the resume point, R1305)."""
        if activity == "go_to_object":
            return (a.target[0], a.target[1])
        if activity == "carry":
            return (a.target[2], a.target[3])
        if activity == "return_to_sweep":
            return a.mem["resume"]
        raise InterpreterBug(f"fast engine: no motion model for activity {activity!r}")

    def is_comm_enabled(self, a: Agent) -> bool:
        """R1908: whether a row of the agent's comm module could fire now (events and guards are pure)."""
        for _, event, guard, _, _ in self.engine.fast_tables["comm"][a.modules["comm"]]:
            if event(a) and (guard is None or guard(a)):
                return True
        return False

    def compute_wake(self, a: Agent, now: int) -> float:
        """R1908: HCP's wake-ups: a follow-up step after a settle firing, timers, sensing, arrivals."""
        e = self.engine
        if a.id in e.settle_fired and self.is_comm_enabled(a):
            # a comm row may depend on a motion state the settle phase changed after the agent's
            # comm module ran (offer_due's is_free, request_due's job, task_done): the step
            # engine fires it next step
            return now + 1
        mods = a.modules
        m = a.mem
        w = INF
        motion = mods["motion"]
        if motion == "SWEEPING":
            seg = e.segment[a.id]
            prog = seg[2] + now - seg[1]  # progress at the start of ``now``
            plan, i = m["sense_plan"], m["sense_next"]
            if i < len(plan):
                w = now + plan[i][0] - prog
            if a.waypoint < len(a.path):
                w = min(w, now + e.arrivals[a.id][-1] - prog)
        elif motion in ("RETURNING", "HELPING", "MOVING"):
            seg = e.segment[a.id]  # a straight line toward its target (R1904), unless it stands (R1916)
            target = seg[3] if seg[0] == "line" else self.get_motion_target(a, e.activity_of[motion])
            w = e.get_arrival(a, target, now)
        elif motion == "BACKOFF" and self.scheme == "timeout" and m["backoff_until"] is not None:
            w = m["backoff_until"]
        if mods["comm"] == "REQUESTING":
            r = m["request"]
            if not r["window_done"]:
                w = min(w, r["window_end"])
            if self.scheme == "timeout":
                w = min(w, r["sent"] + self.timeout)
        return max(w, now + 1)
