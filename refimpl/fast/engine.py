"""The fast engine: event-driven, producing exactly the step engine's event stream (SPEC.md ch. 19).

The reference :class:`~ostlab.refimpl.engine.Engine` executes every time step.  Most steps are
*quiet*: no message is due, no module row fires, agents only walk along straight lines.  This
engine jumps from one *interesting* step to the next (R1901):

* an agent is *due* at a step where something of its own may happen: a timer (coordination
  round deadline, the all-searched time), a sensing (precomputed analytically along its sweep),
  the end of its sweep, or its arrival at the end of a straight-line move;
* a message delivery makes its recipients due;
* a change of the carrier count of an object makes every agent targeting it due (R1902).

At an interesting step only the due agents run their modules, in the reference's order (R1903):
the main pass in id order (agents becoming due during it join it if their id is larger), then the
settle phase, which always runs the lowest-id candidate first -- exactly the reference's
``any(...)`` restart.  Agents that are not due cannot fire a row, so skipping them changes
nothing.  Positions are kept as straight-line segments (R1904): a position after ``k`` steps toward
a target is computed in O(1) (each coordinate moves by its sign, R102), so keyframes at quiet
steps are exact.

CCP's coordination rounds are computed once per round for all agents (every replica is fed the
same inputs, R702-R705) with numpy, and each agent checks that its own ballot is the shared one
(R1905): a different ballot is a bug, never a silent difference.

Without a sink (only the summary and the final configuration are observable) the logics may take
whole phases at once: the execution after coordination in closed form (R1964) and the
coordinator's lockstep rounds jumped over (R1965); ccp-batch's quiet round steps take one pass
with or without a sink (R1966), and agents are run only when a row may fire (R1967-R1968).

Protocols without a fast logic run on the step engine (:func:`is_fast_supported` says which).
Faulty runs (chapter 20) run on :class:`FaultyFastEngine` over the same channel object as the step
engine (R1913-R1918, R1935-R1937).  The logics are ``ostlab.refimpl.fast.logics`` (CCP, HCP),
``ostlab.refimpl.fast.variants`` (the CCP variants) and ``ostlab.refimpl.fast.faults`` (under faults).
"""

from __future__ import annotations

import heapq
from bisect import bisect_right
from collections.abc import Sequence
from typing import Any

from ...spec.errors import InterpreterBug
from ...spec.events import (
    TOPIC_DELIVERED,
    TOPIC_FSA,
    TOPIC_KEYFRAME,
    TOPIC_OBJECT,
    EventSink,
    NullSink,
    get_delivered_emitter,
    get_fsa_emitter,
)
from ...spec.machines import compute_global_state
from ...spec.scenario import ObjectKey, Scenario
from ...spec.faults import is_check_step
from ...spec.world import Cell, get_distance
from ..carry import CarryLogic
from ..ccp import CCPLogic
from ..channel import PerfectChannel
from ..hcp import HCPLogic
from ..engine import MAX_FIRINGS, Agent, Engine, Message, RunOptions, RunResult, run_scenario
from ..faults import make_channel
from .faults import FAULTY_FAST_PROTOCOLS, FAULTY_MIXINS, get_faulty_fast_logic
from .logics import (  # noqa: F401  (re-exported: the fast engine's logics and helpers)
    _SharedRounds,
    INF,
    FastCCPLogic,
    FastHCPLogic,
    compute_sense_steps,
    compute_sweep_arrivals,
    get_position_after,
)
from .shared import SharedTables
from .variants import FastBatchLogic, FastCoordinatorLogic

#: R1968: the search events whose truth is ``sensed`` non-empty or the sweep's last waypoint reached.
_SEARCH_EVENTS = frozenset({CCPLogic.event_search_object_found, HCPLogic.event_search_object_found,
                            CarryLogic.event_search_search_complete})

__all__ = ["FastEngine", "FaultyFastEngine", "FastCCPLogic", "FAST_LOGICS", "is_fast_supported", "run_scenario_fast",
           "is_faulty_fast_supported", "run_faulty_fast", "get_position_after", "compute_sense_steps"]

#: Protocols with a fast logic; the others run on the step engine (R1906).
FAST_LOGICS: dict[str, type] = {"ccp": FastCCPLogic, "hcp": FastHCPLogic, "ccp-coordinator": FastCoordinatorLogic,
                                "ccp-batch": FastBatchLogic}


def is_fast_supported(protocol: str) -> bool:
    """R1906: whether the fast engine runs ``protocol`` itself (else it runs the step engine)."""
    return protocol in FAST_LOGICS


class FastEngine(Engine):
    """R1901-R1904: the event-driven engine; same configuration objects, sparse steps."""

    def __init__(self, scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None,
                 channel: PerfectChannel | None = None):
        super().__init__(scenario, options, sink, channel)
        self.recording = not isinstance(self.sink, NullSink)
        self.emit_delivered = get_delivered_emitter(self.sink) if self.recording else None  # TRACE.md R1280
        self.emit_fsa = get_fsa_emitter(self.sink) if self.recording else None  # TRACE.md R1281
        self.coord_groups: dict[Any, _SharedRounds] = {}
        self.known_lists: list[tuple[frozenset, list[ObjectKey]]] = []  # R1954: distinct CCP object tables
        self.on_progress: Any = None  # R1955: called with the engine now and then while it runs
        self.by_target: dict[ObjectKey, set[int]] = {}
        self.fast_tables = {name: {s: [(t, ev, gd, ac, self._realize(t)) for t, ev, gd, ac in rows]
                                   for s, rows in table.items()} for name, table in self.tables.items()}
        self.module_names = [m.name for m in self.protocol.modules]
        self.after_motion = frozenset(self.module_names[self.module_names.index("motion") + 1:])
        self.motion_final = frozenset(self.protocol.module("motion").final)
        self.final_absorbing = (type(self.channel) is PerfectChannel
                                and not any(self.fast_tables["motion"][f] for f in self.motion_final))
        self.done_upto = 0  # R901: agents 0 .. done_upto - 1 are in a final motion state
        self.deliver_always = type(self.channel) is not PerfectChannel  # R1914: a faulty channel acts at its own steps
        # R1968: the search module's SEARCHING rows, when their events are the step logics' sensing and sweep end
        searching = self.fast_tables.get("search", {}).get("SEARCHING", [])
        self.search_gate = bool(searching) and all(
            getattr(row[1], "__func__", None) in _SEARCH_EVENTS for row in searching)
        self.round_row = next((t for t in self.protocol.module("comm").outgoing("SELECTING")
                               if t.event == "round_closed"), None) if options.protocol == "ccp" else None
        get_round_step = getattr(self.logic, "get_round_step", None)  # R1907, R1965: a whole-round step, tried first
        self.round_step = get_round_step() if get_round_step is not None else None
        # R1964: without a sink over the perfect channel, the logic may finish a run in closed form
        self.closing = (getattr(self.logic, "process_execution", None)
                        if not self.recording and type(self.channel) is PerfectChannel else None)
        self.state_cache: dict[tuple[str, str, str], str] = {}
        self.keyframe_entries: list = [None] * len(self.objects)  # R1272: each object's last keyframe entry
        self.keyframe_dirty: set[int] = set()  # R1272: objects with an object event since the last keyframe
        self.keyframe_carried: set[int] | None = None  # R1272: objects carried at the last keyframe
        self.allowed = {(t.source, t.event, t.target) for t in self.protocol.global_machine.transitions}
        self.realized: set[tuple] = set()  # R605: (module states before, global event, after) checked allowed
        self.activity_of = {s: a for s, a in self.protocol.module("motion").activities}
        self.arrivals = scenario.get_derived("sweep_arrivals", lambda: [
            compute_sweep_arrivals(scenario.get_start(j), p, scenario.moves)
            for j, p in enumerate(scenario.sweep_paths)])
        self.search_end = [arr[-1] if arr else 0 for arr in self.arrivals]
        # R1904: each agent's motion as ("sweep", t0, progress at t0) | ("line", t0, p0, target) | ("still", p)
        self.segment: list[tuple] = [("sweep", 0, 0)] * len(self.agents)
        self.progress: list[int] = [0] * len(self.agents)  # sweep progress at the last materialisation
        self.settle_fired: set[int] = set()  # agents whose motion fired in the settle phase (R1908)
        self.carrier_of: dict[int, int] = {}  # object id -> lowest carrier id, while carried
        self.wake_heap: list[tuple[int, int]] = []
        self.wake_at: list[float] = [INF] * len(self.agents)
        self.hot_main: list[int] | None = None
        self.hot_settle: list[int] = []
        self.in_settle: set[int] = set()
        self.in_main: set[int] = set()
        self.cursor = -1

    #: R1988: the broadcasts filed once for the fleet (over the perfect channel; None under faults)
    shared_tables: SharedTables | None = None

    def _make_logic(self, logic_class: type) -> Any:
        if type(self.channel) is PerfectChannel:
            self.shared_tables = SharedTables(len(self.agents))
        return FAST_LOGICS[self.options.protocol](self)

    def _realize(self, t) -> str | None:
        return t.realizes

    def state_of(self, mods: dict[str, str]) -> str:
        """R605, memoised: the global state of these module states."""
        return self.state_of_key((mods["search"], mods["comm"], mods["motion"]))

    def state_of_key(self, key: tuple[str, str, str]) -> str:
        """R605, memoised: the global state of the module states (search, comm, motion)."""
        st = self.state_cache.get(key)
        if st is None:
            st = self.state_cache[key] = compute_global_state(self.protocol, *key)
        return st

    # -- events ----------------------------------------------------------------------------
    def keyframe(self) -> dict:
        """R1106, R1272: the step engine's keyframe record.  An object's entry is the dict of the last
        keyframe unless the object had an object event since then or was carried then (nothing else
        moves an object or changes its status); records are read-only to sinks."""
        entries = self.keyframe_entries
        look = range(len(entries)) if self.keyframe_carried is None else self.keyframe_dirty | self.keyframe_carried
        objects = self.objects
        carried = set()
        for i in look:
            o = objects[i]
            status = "delivered" if o.delivered else ("carried" if o.lifted else "waiting")
            e = entries[i]
            if e is None or e["status"] != status or e["position"] != list(o.position):
                entries[i] = {"id": o.id, "position": list(o.position), "status": status}
            if status == "carried":
                carried.add(i)
        self.keyframe_carried = carried  # (every object carried now was carried then or had a pickup since)
        self.keyframe_dirty = set()
        return {"step": self.step_no, "agents": [self.logic.agent_view(a) for a in self.agents],
                "objects": list(entries)}

    def emit(self, topic: str, record: dict) -> None:
        if self.recording:
            if topic == TOPIC_OBJECT:
                self.keyframe_dirty.add(record["object"])  # R1272
            self.sink.emit(topic, self.step_no, record)

    def report_sent(self, msg: Message, extra: dict | None = None) -> None:
        """R1102: the ``sent`` record, built only when a sink records it."""
        if self.recording:
            super().report_sent(msg, extra)

    def report_delivered(self, msg: Message, r: int) -> None:
        """R1102: the ``delivered`` record, built only when a sink records it (the step engine's record,
        keys in its order), handed to the sink at once."""
        if self.recording:
            record = {"step": self.step_no, "id": msg.id, "kind": msg.kind, "from": msg.sender, "to": r}
            if msg.copy:
                record["copy"] = msg.copy
            self.sink.emit(TOPIC_DELIVERED, self.step_no, record)

    def report_delivered_all(self, msg: Message, recipients: Sequence[int]) -> None:
        """R1102, TRACE.md R1280: the copies' ``delivered`` records, in one call to a sink that takes them so."""
        if self.recording:
            if self.emit_delivered is not None and not msg.copy:
                self.emit_delivered(self.step_no, msg.id, msg.kind, msg.sender, recipients)
            else:
                for r in recipients:
                    self.report_delivered(msg, r)

    def is_done(self) -> bool:
        """R901, R526: over the perfect channel, every agent in a final motion state; the final states
        have no rows (absorbing), so the agents known final are not looked at again."""
        if not self.final_absorbing:
            return super().is_done()
        agents, k, final = self.agents, self.done_upto, self.motion_final
        while k < len(agents) and agents[k].modules["motion"] in final:
            k += 1
        self.done_upto = k
        return k == len(agents)

    # -- positions (R1904) -------------------------------------------------------------------
    def position_at(self, j: int, step: int) -> tuple[Cell, int | None, int | None]:
        """Agent j's cell at the start of ``step`` and, while it sweeps, its waypoint and progress.

        A sweep is parametrised by its progress, the steps swept since step 0 (R1904): an interrupted
        sweep resumes at the progress where it stopped (the resume point lies on the sweep).
        """
        seg = self.segment[j]
        if seg[0] == "sweep":
            prog = seg[2] + step - seg[1]
            arr = self.arrivals[j]
            path = self.agents[j].path
            k = bisect_right(arr, prog)
            if k >= len(path):
                return path[-1], k, prog
            prev, t0 = (self.scenario.get_start(j), 0) if k == 0 else (path[k - 1], arr[k - 1])
            return get_position_after(prev, path[k], prog - t0, self.scenario.moves), k, prog
        if seg[0] == "line":
            if self.scenario.moves != 8:
                return get_position_after(seg[2], seg[3], step - seg[1], self.scenario.moves), None, None
            (x, y), (tx, ty), k = seg[2], seg[3], step - seg[1]  # R1904 inline: each coordinate by its sign
            dx, dy = tx - x, ty - y  # clamped to [-k, k]
            return ((x + (k if dx > k else -k if dx < -k else dx), y + (k if dy > k else -k if dy < -k else dy)),
                    None, None)
        return seg[1], None, None

    def materialize(self, a: Agent, step: int) -> None:
        pos, wp, prog = self.position_at(a.id, step)
        a.position = pos
        if wp is not None:
            a.waypoint = wp
            self.progress[a.id] = prog

    def _materialize_all(self, step: int) -> None:
        for a in self.agents:
            self.materialize(a, step)
        for oid, j in self.carrier_of.items():
            self.objects[oid].position = self.agents[j].position

    # -- who runs (R1902-R1903) -----------------------------------------------------------------
    def touch_target(self, key: ObjectKey) -> None:
        """R1902: the carrier count of ``key`` changed: every agent targeting it looks again."""
        for j in self.by_target.get(key, ()):
            self.touch(j)

    def is_search_quiet(self, a: Agent) -> bool:
        """R1968: a SEARCHING search module fires nothing when nothing is sensed and the sweep goes on."""
        return not a.mem["sensed"] and a.waypoint < len(a.path)

    def touch(self, j: int) -> None:
        if self.hot_main is not None and j > self.cursor:
            if j not in self.in_main:
                self.in_main.add(j)
                heapq.heappush(self.hot_main, j)
        elif j not in self.in_settle:
            self.in_settle.add(j)
            heapq.heappush(self.hot_settle, j)

    def run_module(self, agent: Agent, module: str) -> int:
        """R603 exactly as the step engine, with the step engine's records."""
        rows = self.fast_tables[module]
        fired = 0
        mods = agent.modules
        while True:
            for t, event, guard, action, realizes in rows[mods[module]]:
                if event(agent) and (guard is None or guard(agent)):
                    if realizes:
                        before = (mods["search"], mods["comm"], mods["motion"])
                    if action is not None:
                        action(agent)
                    mods[module] = t.target
                    if self.recording:
                        # R1215: a motion record's target, after the row
                        target = ((self.object_by_key[agent.target].id if agent.target is not None else None)
                                  if module == "motion" else None)
                        if self.emit_fsa is not None:  # TRACE.md R1281: the record's fields, in one call
                            self.emit_fsa(self.step_no, agent.id, module, t.source, t.event, t.target, target)
                        else:
                            record = {"step": self.step_no, "agent": agent.id, "module": module, "from": t.source,
                                      "event": t.event, "to": t.target}
                            if module == "motion":
                                record["target"] = target
                            self.sink.emit(TOPIC_FSA, self.step_no, record)
                    if realizes:
                        after = (mods["search"], mods["comm"], mods["motion"])
                        if (before, realizes, after) not in self.realized:
                            self.check_realization(module, t, before, after)
                        if self.recording:
                            self.report_agent_fsa(agent.id, self.state_of_key(before), realizes,
                                                  self.state_of_key(after))
                    fired += 1
                    break
            else:
                return fired
            if fired > MAX_FIRINGS:
                raise InterpreterBug(f"agent {agent.id} {module} fired {fired} transitions in one step")

    def report_agent_fsa(self, agent: int, before: str, event: str, after: str) -> None:
        """R1102, R605: the ``fsa`` record of an agent's global transition (module ``agent``)."""
        if self.emit_fsa is not None:  # TRACE.md R1281
            self.emit_fsa(self.step_no, agent, "agent", before, event, after, None)
        else:
            self.sink.emit(TOPIC_FSA, self.step_no, {"step": self.step_no, "agent": agent, "module": "agent",
                                                     "from": before, "event": event, "to": after})

    def check_realization(self, module: str, t, before: tuple, after: tuple) -> None:
        """R605: a row's global event must be allowed between the global states it changes (checked once
        per module states before and after: the global state is a function of them)."""
        b, a = self.state_of_key(before), self.state_of_key(after)
        if (b, t.realizes, a) not in self.allowed:
            raise InterpreterBug(f"{module} row {t} does not realize {b} --{t.realizes}--> {a}")
        self.realized.add((before, t.realizes, after))

    # -- the sparse step ----------------------------------------------------------------------
    def _emit_keyframes(self, start: int, stop: int) -> None:
        """R1904: the keyframes of the quiet steps ``start .. stop - 1``."""
        interval = self.options.keyframe_interval
        if not (self.recording and interval):
            return
        k = -(-start // interval) * interval
        saved = self.step_no
        while k < stop:
            self.step_no = k
            self._materialize_all(k)
            self.sink.emit(TOPIC_KEYFRAME, k, self.keyframe())
            k += interval
        self.step_no = saved

    def deliver_due(self, s: int, hot: set[int]) -> None:
        """R1902, R1936, R1988: the channel delivers step ``s``'s messages; a broadcast is filed once for
        the fleet, any other copy on receipt, and a recipient it may wake joins ``hot`` (the perfect
        channel: nothing happens without a message)."""
        msgs = self.pending.pop(s, None)
        if msgs:
            agents = self.agents
            file_message = self.logic.file_message

            if self.shared_tables is not None:
                # R1988: the perfect channel's delivery (R523); it reports each copy when a sink records them
                recording = self.recording
                if recording:
                    self.channel.deliver(msgs, None)
                file_batch = getattr(self.logic, "file_broadcast", None)
                for msg in msgs:
                    if file_batch is None or not file_batch(msg, hot):
                        for r in msg.recipients:
                            if file_message(agents[r], msg):
                                hot.add(r)
                    if not recording:
                        self.messages_delivered += len(msg.recipients)
                return

            def receive(r: int, msg: Message) -> None:
                if file_message(agents[r], msg):
                    hot.add(r)

            self.channel.deliver(msgs, receive)

    def get_arrival(self, a: Agent, target: Cell, now: int) -> float:
        """R1904: the step at whose start agent ``a``, moving from its cell at ``now``, stands on ``target``."""
        return now + get_distance(a.position, target, self.scenario.moves)

    def get_next_layer_step(self) -> float:
        """R1914, R1937: the next step at which the channel itself acts (a crash, a heartbeat, a retransmission)."""
        return self.channel.get_next_event_step(self.step_no)

    def sparse_step(self, due: list[int]) -> None:
        """R1903: one interesting step: only agents that may fire run, in the reference's order."""
        s = self.step_no
        agents = self.agents
        # (a) deliver (the keyframe of this step, if due, has been emitted by run)
        hot = set(due)
        if self.deliver_always or s in self.pending:  # R1936: the perfect channel delivers only what is due
            self.deliver_due(s, hot)
        if not hot:
            self.step_no = s + 1
            return
        # (b) main pass in id order; agents touched with a larger id join it
        main = self.hot_main = sorted(hot)
        self.in_main = set(hot)
        settle = self.hot_settle = []
        in_settle = self.in_settle = set()
        begin_step = self.logic.begin_step
        run_module = self.run_module
        names = self.module_names
        after_motion = self.after_motion
        tables = self.fast_tables
        segment = self.segment
        search_gate = self.search_gate
        recheck = []
        moved = set()  # agents whose motion fired in the main pass
        self.settle_fired = set()  # ... and in the settle phase (R1908)
        while main:
            j = heapq.heappop(main)
            self.cursor = j
            hot.add(j)  # an agent touched with a larger id joins the pass (and the move phase)
            a = agents[j]
            seg = segment[j]
            if seg[0] == "still":
                a.position = seg[1]
            else:
                self.materialize(a, s)
            begin_step(a)
            mods = a.modules
            for name in names:  # a state without rows fires nothing (search DONE, comm SCHEDULED, ...)
                if not tables[name][mods[name]] or (name == "search" and search_gate and self.is_search_quiet(a)):
                    continue
                if run_module(a, name):
                    if name in after_motion:
                        recheck.append(j)
                    elif name == "motion":
                        moved.add(j)
        self.hot_main = None
        self.cursor = -1
        # (c) settle: the lowest-id candidate first, as the reference's any(...) restart.  A motion
        # module at its fixpoint after the main pass can fire again only if a later module of the
        # same agent fired, or if another agent's action touched it (then it is in ``settle``)
        for j in recheck:
            if j not in in_settle:
                in_settle.add(j)
                heapq.heappush(settle, j)
        passes = 0
        while settle:
            j = heapq.heappop(settle)
            in_settle.discard(j)
            a = agents[j]
            if j not in hot:
                self.materialize(a, s)
                hot.add(j)
            if run_module(a, "motion"):
                self.settle_fired.add(j)
                passes += 1
                if passes > MAX_FIRINGS * len(agents):
                    raise InterpreterBug("the settle phase did not reach a fixpoint")
        # (d) move: new segments for every agent that ran; pickups of objects lifted now
        ran = sorted(hot)
        new_carried: dict[int, list[int]] | None = None
        segment = self.segment
        activity_of = self.activity_of
        motion_target = self.logic.get_motion_target
        settle_fired = self.settle_fired
        for j in ran:
            if j not in moved and j not in settle_fired:
                continue  # its motion state, target and so its segment are as before (R1904)
            a = agents[j]
            act = activity_of.get(a.modules["motion"])
            if act == "sweep":
                if segment[j][0] != "sweep":  # resumed: continue from the progress where it stopped
                    segment[j] = ("sweep", s, self.progress[j])
                continue
            if segment[j][0] == "sweep":  # the sweep stops here (progress kept for its resumption)
                self.progress[j] = segment[j][2] + s - segment[j][1]
            if act is None:
                segment[j] = ("still", a.position)
                continue
            segment[j] = ("line", s, a.position, motion_target(a, act))
            if act == "carry":
                obj = self.object_by_key[a.target]
                if not obj.moved:
                    if new_carried is None:
                        new_carried = {}
                    new_carried.setdefault(obj.id, []).append(j)
        if new_carried:
            for oid, carriers in sorted(new_carried.items(), key=lambda kv: kv[1][0]):
                obj = self.objects[oid]
                positions = {agents[c].position for c in carriers}
                if len(positions) != 1 or len(carriers) < obj.agents_needed or obj.delivered:
                    raise InterpreterBug(f"object {obj.id} moved with carriers {carriers} at {sorted(positions)}")
                obj.moved = True
                if self.recording:
                    self.keyframe_dirty.add(obj.id)  # R1272
                    self.sink.emit(TOPIC_OBJECT, s, {"step": s, "object": obj.id, "event": "pickup",
                                                     "agents": carriers, "position": list(obj.position)})
                self.carrier_of[oid] = carriers[0]
                obj.position = get_position_after(positions.pop(), (obj.key[2], obj.key[3]), 1, self.scenario.moves)
        self.step_no = s + 1
        wake_at = self.wake_at
        compute_wake = self.logic.compute_wake
        for j in ran:
            w = compute_wake(agents[j], s)
            if w != wake_at[j]:
                wake_at[j] = w
                if w != INF:
                    heapq.heappush(self.wake_heap, (w, j))

    def _next_interesting(self) -> tuple[float, list[int]]:
        """The next step at which an agent is due or a message arrives, and the due agents."""
        heap = self.wake_heap
        while heap and self.wake_at[heap[0][1]] != heap[0][0]:
            heapq.heappop(heap)
        t = heap[0][0] if heap else INF
        if self.pending:
            t = min(t, min(self.pending))
        t = min(t, self.get_next_layer_step())
        due = []
        while heap and heap[0][0] == t:
            w, j = heapq.heappop(heap)
            if self.wake_at[j] == w:
                due.append(j)
                self.wake_at[j] = INF
        return t, due

    def run(self) -> RunResult:
        """R1901: the step engine's loop, jumping over quiet steps (same checks, same verdicts)."""
        first = True
        progress, ticks = self.on_progress, 0
        keyframes = self.recording and self.options.keyframe_interval  # R1106: only a sink sees them
        while not self.is_over():
            if progress is not None:  # R1955: every 256 interesting steps, the caller hears how far
                ticks += 1
                if ticks & 255 == 0:
                    progress(self)
            if first:
                t, due = 0, list(range(len(self.agents)))
                first = False
            else:
                t, due = self._next_interesting()
            if t > self.budget:
                # nothing happens before the budget runs out: the step engine would walk to it
                self._emit_keyframes(self.step_no, self.budget + 1)
                self.step_no = self.budget + 1
                continue
            t = int(t)
            if keyframes:
                self._emit_keyframes(self.step_no, t + 1)
            self.step_no = t
            if self.round_step is None or not self.round_step(due):
                self.sparse_step(due)
                if self.closing is not None and self.closing():
                    self.closing = None
        self._materialize_all(self.step_no)
        return self.finish_run()


class FaultyFastEngine(FastEngine):
    """R1913-R1916, R1935: the fast engine over a faulty channel, calling it where the step engine does."""

    def __init__(self, scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None,
                 channel: PerfectChannel | None = None):
        super().__init__(scenario, options, sink, channel)
        ch = self.channel
        self.round_row = self.round_step = None  # R1913: no one-pass round steps (R1907): replicas may differ
        self.closing = None  # R1964 holds over the perfect channel only
        self.is_tolerant = ch.reliable or ch.recover
        self.crash_set = frozenset(ch.crash_at.values())
        self.holders: set[int] = set()  # live carriers of dropped objects (they stand still, R2014)

    def _make_logic(self, logic_class: type) -> Any:
        name = self.options.protocol
        return get_faulty_fast_logic(FAST_LOGICS[name], logic_class, FAULTY_MIXINS.get(name, ()))(self)

    # -- the channel's answers ---------------------------------------------------------------------
    def touch(self, j: int) -> None:
        """R1915: a crashed agent never runs."""
        if self.channel.is_live(j):
            super().touch(j)

    def get_arrival(self, a: Agent, target: Cell, now: int) -> float:
        """R1916: an agent that may not move (holding a dropped object) never arrives."""
        return super().get_arrival(a, target, now) if self.channel.may_move(a) else INF

    # -- step (a) with faults (R1915) ---------------------------------------------------------------
    def deliver_due(self, s: int, hot: set[int]) -> None:
        """R2013 by the channel; then the handed-over messages are filed and wake (R1915)."""
        ch = self.channel
        agents = self.agents
        crashing = s in self.crash_set
        checking = ch.recover and is_check_step(s, self.scenario.latency, ch.heartbeat)
        suspected = [len(a.mem["suspected"]) for a in agents] if checking else None
        dropped = len(ch.dropped_objects)
        ch.deliver(self.pending.pop(s, []), self.receive)  # R1936: into the inboxes, as the step engine
        down = ch.is_down
        if crashing:
            self._freeze_crashed(s, dropped)
            hot.update(j for j in range(len(agents)) if not down[j])
        if suspected is not None:
            self._wake_suspecting(hot, suspected)
        file_message = self.logic.file_message
        for a in agents:
            if a.inbox:
                for msg in a.inbox:
                    if file_message(a, msg):
                        hot.add(a.id)
                a.inbox = []
        hot.difference_update([j for j in hot if down[j]])

    def _wake_suspecting(self, hot: set[int], before: list[int]) -> None:
        """R1915: in a check step, the agents that suspect an agent more than before run."""
        hot.update(j for j, a in enumerate(self.agents) if len(a.mem["suspected"]) != before[j])

    def _freeze(self, a: Agent, s: int) -> None:
        self.materialize(a, s)
        self.segment[a.id] = ("still", a.position)

    def _freeze_crashed(self, s: int, dropped: int) -> None:
        """R1916: the agents crashing now and the carriers of objects dropped now stand still."""
        ch = self.channel
        for j, t in sorted(ch.crash_at.items()):
            if t == s:
                self._freeze(self.agents[j], s)
        for oid in ch.dropped_objects[dropped:]:
            key = self.objects[oid].key
            for x in self.agents:
                if x.target == key and x.modules["motion"] == "MOVING":
                    self._freeze(x, s)
                    if not ch.is_down[x.id]:
                        self.holders.add(x.id)
            carrier = self.carrier_of.pop(oid, None)
            if carrier is not None:  # the object stays where it was put down
                self.objects[oid].position = self.agents[carrier].position

    def sparse_step(self, due: list[int]) -> None:
        """R1903 with R1916: a carrier of a dropped object that ran stays where it stands."""
        super().sparse_step(due)
        for j in sorted(self.holders):
            a = self.agents[j]
            if not self.channel.is_holding_dropped(a):
                self.holders.discard(j)  # it abandoned the object (R2032)
            elif self.segment[j][0] != "still":
                self.segment[j] = ("still", a.position)


def is_faulty_fast_supported(protocol: str) -> bool:
    """R1918: whether the fast engine runs faulty runs of ``protocol`` itself."""
    return protocol in FAULTY_FAST_PROTOCOLS and protocol in FAST_LOGICS


def get_fast_engine_class(channel: PerfectChannel) -> type:
    """R1935: the perfect channel runs on :class:`FastEngine`; a faulty one (or the reliable layer) on
    :class:`FaultyFastEngine`, which calls the same channel object where the step engine does."""
    return FastEngine if type(channel) is PerfectChannel else FaultyFastEngine


def run_faulty_fast(scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None,
                    channel: PerfectChannel | None = None) -> RunResult:
    """R1906, R1918: a faulty run on the fast engine where supported, else on the step engine."""
    if not is_faulty_fast_supported(options.protocol):
        return run_scenario(scenario, options, sink)
    return FaultyFastEngine(scenario, options, sink, channel).run()


def run_scenario_fast(scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None,
                      progress: Any = None) -> RunResult:
    """R1906, R1935: run ``scenario`` with the fast engine over the run's channel (the step engine for
    protocols it lacks).

    ``progress``, if given, is called with the engine every so often (R1955; fault-free runs only).
    """
    if not is_fast_supported(options.protocol):
        return run_scenario(scenario, options, sink)
    channel = make_channel(options)
    if get_fast_engine_class(channel) is FaultyFastEngine:
        return run_faulty_fast(scenario, options, sink, channel)
    engine = FastEngine(scenario, options, sink, channel)
    engine.on_progress = progress
    return engine.run()
