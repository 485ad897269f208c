"""The reference step simulator (SPEC.md chapters 5-10).

Written for clarity, not speed: one time step at a time, exactly as the rules say.  The
simulator executes the protocol's transition tables (``ostlab.spec.machines``); the names in the
tables are bound to the methods of a protocol logic class (``ostlab.refimpl.ccp``).  Messages go
through the channel object the engine is built with (R520-R528: ``ostlab.refimpl.channel``, or a
faulty one from ``ostlab.refimpl.faults``); the engine never asks which one it has.  It reports
every event to an :class:`~ostlab.spec.events.EventSink` and never writes files itself.

A step (R606):

(a) the channel delivers the messages due now;
(b) each agent in id order runs its search, motion and comm modules;
(c) settle: the motion modules run again, in id order, until a pass fires nothing;
(d) move: every agent performs its motion state's activity; carried objects move with them.
"""

from __future__ import annotations

from typing import Any, Callable

from ..spec.errors import InterpreterBug
from ..spec.events import (
    TOPIC_DELIVERED,
    TOPIC_FSA,
    TOPIC_KEYFRAME,
    TOPIC_OBJECT,
    TOPIC_SENT,
    TOPIC_SUMMARY,
    EventSink,
    NullSink,
)
from ..spec.machines import Protocol, Transition, compute_global_state, get_protocol
from ..spec.scenario import ObjectKey, Scenario
from ..spec.termination import compute_step_budget
from ..spec.world import Cell, compute_step_toward
from .channel import PerfectChannel
from .configuration import Agent, Broadcast, Message, RunOptions, RunResult, WorldObject
from .faults import make_channel
from .protocols import get_logic

__all__ = ["RunOptions", "Message", "Agent", "WorldObject", "Engine", "RunResult", "run_scenario"]  # data: .configuration

#: R603: the most transitions one module may fire in one step before it is a bug.
MAX_FIRINGS = 64


class Engine:
    """R606: the step engine.  ``step()`` advances the configuration by one time step."""

    def __init__(self, scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None,
                 channel: PerfectChannel | None = None):
        self.scenario = scenario
        self.options = options
        self.sink = sink if sink is not None else NullSink()
        self.recording = True  # R1936: whether records are built (the step engine always builds them)
        self.channel = channel if channel is not None else make_channel(options)  # R520: chosen once, here
        self.protocol: Protocol = self.channel.get_protocol(get_protocol(options.protocol))  # R521
        self.budget = options.budget if options.budget is not None else compute_step_budget(scenario)
        self.step_no = 0
        self.next_message_id = 0
        self.pending: dict[int, list[Message]] = {}
        self.messages_sent = 0
        self.messages_delivered = 0
        self.objects = [
            WorldObject(o.id, o.key, o.location, o.destination, o.agents_needed, o.location)
            for o in scenario.objects
        ]
        self.object_by_key = {o.key: o for o in self.objects}
        cols, rows = scenario.partition_shape
        for o, owner in zip(self.objects, scenario.object_owners):  # R402 (by bisection, R1954)
            o.owner = owner
        self.agents = []
        for j in range(scenario.agents):
            a = Agent(j, scenario.get_start(j), list(scenario.sweep_paths[j]))
            a.modules = {m.name: m.initial for m in self.protocol.modules}
            self.agents.append(a)
            self._advance_waypoints(a)
        # R606: carrier counts, so the enough_agents check does not scan every agent.
        self.committed: dict[ObjectKey, int] = {}
        self.logic = self._make_logic(self.channel.get_logic(get_logic(options.protocol)))  # R521
        if options.budget is None and hasattr(self.logic, "compute_budget"):
            self.budget = self.logic.compute_budget()  # R903: a protocol may need a larger budget
        self.tables = self._bind_tables()
        self.verdict: str | None = None
        self.verdict_detail: dict = {}
        for a in self.agents:
            self.logic.init_agent(a)
        self.channel.attach(self)  # R521

    def _make_logic(self, logic_class: type) -> Any:
        """The protocol logic bound to this engine (the fast engine substitutes its own class)."""
        return logic_class(self)

    # -- binding the tables (R602) ----------------------------------------------------------
    def _bind(self, kind: str, name: str | None, module: str = "") -> Callable[[Agent], Any] | None:
        """R602: a name binds to ``<kind>_<module>_<name>`` if the logic has it, else ``<kind>_<name>``."""
        if name is None:
            return None
        fn = getattr(self.logic, f"{kind}_{module}_{name}", None) or getattr(self.logic, f"{kind}_{name}", None)
        if fn is None:
            raise InterpreterBug(f"{self.protocol.name}: no implementation for {kind} {name!r}")
        return fn

    def _bind_tables(self) -> dict[str, dict[str, list[tuple[Transition, Callable, Callable | None,
                                                             Callable | None]]]]:
        tables = {}
        for machine in self.protocol.modules:
            rows: dict[str, list] = {s: [] for s in machine.states}
            for t in machine.transitions:
                rows[t.source].append((t, self._bind("event", t.event, machine.name),
                                       self._bind("guard", t.guard, machine.name),
                                       self._bind("action", t.action, machine.name)))
            tables[machine.name] = rows
            for state, activity in machine.activities:
                self._bind("activity", activity)
        return tables

    # -- events ------------------------------------------------------------------------------
    def emit(self, topic: str, record: dict) -> None:
        self.sink.emit(topic, self.step_no, record)

    def report_sent(self, msg: Message, extra: dict | None = None) -> None:
        """R1102, R522: the ``sent`` record of ``msg`` (with the channel's ``extra`` fields, R2020)."""
        record = {"step": self.step_no, "id": msg.id, "kind": msg.kind, "from": msg.sender,
                  "to": list(msg.recipients), "deliver_at": msg.deliver_at,
                  "payload": self.logic.payload_to_json(msg.payload)}
        if extra:
            record.update(extra)
        self.emit(TOPIC_SENT, record)

    def report_delivered(self, msg: Message, r: int) -> None:
        """R1102, R523: the ``delivered`` record of recipient ``r``'s copy of ``msg`` (its copy number, R2010)."""
        record = {"step": self.step_no, "id": msg.id, "kind": msg.kind, "from": msg.sender, "to": r}
        if msg.copy:
            record["copy"] = msg.copy
        self.emit(TOPIC_DELIVERED, record)

    def report_delivered_all(self, msg: Message, recipients: tuple[int, ...] | Broadcast) -> None:
        """R1102, R523: the ``delivered`` records of the copies of ``msg`` to ``recipients``, in order."""
        for r in recipients:
            self.report_delivered(msg, r)

    # -- messages (chapter 5): through the channel ------------------------------------------
    def send(self, sender: Agent, kind: str, payload: dict, recipients: tuple[int, ...] | None = None) -> Message:
        """R501, R522: a message to the channel; broadcast (``recipients=None``) goes to every other agent."""
        recipients = self.get_broadcast_recipients(sender.id) if recipients is None else tuple(recipients)
        msg = self.make_message(kind, sender.id, recipients, payload)
        self.channel.send(msg)
        return msg

    def get_broadcast_recipients(self, sender: int) -> Broadcast:
        """R501: a broadcast goes to every other agent, in id order (R1988: held as two numbers)."""
        return Broadcast(len(self.agents), sender)

    def make_message(self, kind: str, sender: int, recipients: tuple[int, ...] | Broadcast, payload: dict) -> Message:
        """R503-R504: the next message number, sent now, due ``latency`` steps later."""
        msg = Message(self.next_message_id, kind, sender, recipients, payload, self.step_no,
                      self.step_no + self.scenario.latency)
        self.next_message_id += 1
        self.messages_sent += 1
        return msg

    def receive(self, r: int, msg: Message) -> None:
        """R504: a delivered copy joins its recipient's inbox."""
        self.agents[r].inbox.append(msg)

    def _deliver(self) -> None:
        """R504, R606 (a): the inboxes are emptied, then the channel delivers what is due now."""
        for a in self.agents:
            a.inbox = []
        self.channel.deliver(self.pending.pop(self.step_no, []), self.receive)

    # -- modules (chapter 6) -----------------------------------------------------------------
    def run_module(self, agent: Agent, module: str) -> int:
        """R603: fire the first enabled row of the current state, repeatedly; return how many fired."""
        rows = self.tables[module]
        fired = 0
        while True:
            for t, event, guard, action in rows[agent.modules[module]]:
                if event(agent) and (guard is None or guard(agent)):
                    before = agent.state(self.protocol) if t.realizes else None
                    if action is not None:
                        action(agent)
                    agent.modules[module] = t.target
                    record = {"step": self.step_no, "agent": agent.id, "module": module,
                              "from": t.source, "event": t.event, "to": t.target}
                    if module == "motion":  # R1215: the motion target after the row, for replay --at
                        record["target"] = (self.object_by_key[agent.target].id
                                            if agent.target is not None else None)
                    self.emit(TOPIC_FSA, record)
                    if t.realizes:
                        after = agent.state(self.protocol)
                        if not self.protocol.global_machine.allows(before, t.realizes, after):
                            raise InterpreterBug(f"{module} row {t} does not realize {before} "
                                                 f"--{t.realizes}--> {after}")
                        self.emit(TOPIC_FSA, {"step": self.step_no, "agent": agent.id, "module": "agent",
                                              "from": before, "event": t.realizes, "to": after})
                    fired += 1
                    break
            else:
                return fired
            if fired > MAX_FIRINGS:
                raise InterpreterBug(f"agent {agent.id} {module} fired {fired} transitions in one step")

    # -- motion (chapter 8) ------------------------------------------------------------------
    def _advance_waypoints(self, agent: Agent) -> None:
        """R405: a waypoint is visited when the agent stands on it."""
        while agent.waypoint < len(agent.path) and agent.position == agent.path[agent.waypoint]:
            agent.waypoint += 1

    def _move_phase(self) -> None:
        """R606 (d), R803: every agent performs its motion state's activity, simultaneously."""
        moved_objects: dict[ObjectKey, list[int]] = {}
        for a in self.agents:
            if not self.channel.may_move(a):  # R524
                continue
            activity = self.protocol.module("motion").activity(a.modules["motion"])
            if activity is None:
                continue
            getattr(self.logic, f"activity_{activity}")(a)
            if activity == "carry":
                moved_objects.setdefault(a.target, []).append(a.id)
        for key, carriers in moved_objects.items():
            obj = self.object_by_key[key]
            positions = {self.agents[c].position for c in carriers}
            if len(positions) != 1 or len(carriers) < obj.agents_needed or obj.delivered:
                raise InterpreterBug(f"object {obj.id} moved with carriers {carriers} at {sorted(positions)}")
            if not obj.moved:
                obj.moved = True
                self.emit(TOPIC_OBJECT, {"step": self.step_no, "object": obj.id, "event": "pickup",
                                         "agents": carriers, "position": list(obj.position)})
            obj.position = positions.pop()

    def move_agent(self, agent: Agent, target: Cell) -> None:
        """R102: one step toward ``target``."""
        agent.position = compute_step_toward(agent.position, target, self.scenario.moves)

    # -- the step ----------------------------------------------------------------------------
    def state_of(self, mods: dict[str, str]) -> str:
        """R605: the global state of an agent whose modules are in the states ``mods``."""
        return compute_global_state(self.protocol, mods["search"], mods["comm"], mods["motion"])

    def keyframe(self) -> dict:
        """R1106: the configuration at the start of the current step."""
        return {
            "step": self.step_no,
            "agents": [self.logic.agent_view(a) for a in self.agents],
            "objects": [{"id": o.id, "position": list(o.position),
                         "status": "delivered" if o.delivered else ("carried" if o.lifted else "waiting")}
                        for o in self.objects],
        }

    def step(self) -> "Engine":
        """R606: one time step (a)-(d); returns the engine (the configuration), now one step later."""
        interval = self.options.keyframe_interval
        if interval and self.step_no % interval == 0:
            self.emit(TOPIC_KEYFRAME, self.keyframe())
        self._deliver()
        live = self.channel.live_agents()  # R524
        for a in live:
            self.logic.begin_step(a)
            for m in self.protocol.modules:
                self.run_module(a, m.name)
        passes = 0
        while any(self.run_module(a, "motion") for a in live):
            passes += 1
            if passes > MAX_FIRINGS * len(self.agents):
                raise InterpreterBug("the settle phase did not reach a fixpoint")
        self._move_phase()
        self.step_no += 1
        return self

    def is_done(self) -> bool:
        """R901, R526: the run ends when every agent is in a final motion state (the channel says)."""
        return self.channel.is_done()

    def run(self) -> RunResult:
        """R901-R904: step until every agent finishes, a deadlock is certain, or the budget is spent."""
        while not self.is_over():
            self.step()
        return self.finish_run()

    def is_over(self) -> bool:
        """R901-R905: whether the run ends before the current step; if so, its verdict is set."""
        if self.is_done():
            undelivered = [o.id for o in self.objects if not o.delivered]
            self.verdict = "stranded" if undelivered else "finished"
            self.verdict_detail = {"undelivered": undelivered} if undelivered else {}
            return True
        if self.step_no > self.budget:
            self.verdict = "did_not_terminate"
            self.verdict_detail = {"stuck": self._stuck_agents()}
            return True
        stalled = self.channel.detect_deadlock()  # R526
        if stalled is not None:
            self.verdict = "deadlock"
            self.verdict_detail = stalled
            return True
        return False

    def finish_run(self) -> RunResult:
        """R1107: report the ended run's summary (with the channel's explanation, R527)."""
        self.verdict_detail = self.channel.explain(self.verdict, self.verdict_detail)
        summary = self.summary()
        self.emit(TOPIC_SUMMARY, summary)
        return RunResult(summary, self)

    def _stuck_agents(self) -> list[dict]:
        return [{"agent": a.id, "state": a.state(self.protocol), "modules": dict(a.modules)}
                for a in self.agents if a.modules["motion"] not in self.protocol.module("motion").final]

    def summary(self) -> dict:
        """R1107: the run's summary record."""
        agents = []
        for a in self.agents:
            rec = {"id": a.id, "cost": a.finish_step, "state": a.state(self.protocol)}
            rec.update(self.logic.agent_summary(a))
            agents.append(rec)
        costs = [a.finish_step for a in self.agents if a.finish_step is not None]
        out = {
            "verdict": self.verdict,
            "terminated": self.verdict == "finished",
            "makespan": max(costs) if self.verdict == "finished" else None,
            "steps": self.step_no,
            "budget": self.budget,
            "protocol": self.options.protocol,
            "objects": len(self.objects),
            "delivered": sum(o.delivered for o in self.objects),
            "messages": {"sent": self.messages_sent, "delivered": self.messages_delivered},
            "agents": agents,
        }
        out.update(self.logic.run_summary())
        self.channel.add_summary(out)  # R527
        if self.verdict_detail:
            out["detail"] = self.verdict_detail
        return out


def run_scenario(scenario: Scenario, options: RunOptions = RunOptions(), sink: EventSink | None = None) -> RunResult:
    """Run ``scenario`` to its verdict with the reference step engine."""
    return Engine(scenario, options, sink).run()
