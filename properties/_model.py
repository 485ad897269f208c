"""An abstract, nondeterministic model of a protocol for the model checker (SPEC.md chapter 17).

The model interprets the protocol's module tables (``ostlab.spec.machines``) with its own
bindings of the event, guard and action names (R602), written from the rules of chapters 4-8,
never from the reference simulator.  Where the step simulator fixes a choice, the model leaves it
open (R1702): each message's delay (1..max_delay steps), the order of deliveries within a step,
the order in which agents take their turns, and the order of the settle phase.

A configuration is frozen into a hashable tuple (R1703) so the checker can tell states apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from ..spec.coordination import (
    Assignment,
    CoordinationState,
    ProblemObject,
    compute_opt,
    compute_selection,
    process_assignment,
)
from ..spec.errors import InputError
from ..spec.machines import PROTOCOLS, Protocol, compute_global_state
from ..spec.scenario import Scenario
from ..spec.search import is_sensed
from ..spec.termination import compute_step_budget, get_search_end
from ..spec.variants import DEFAULT_BATCH_SIZE, compute_batch_trigger
from ..spec.world import compute_step_toward

__all__ = ["ModelViolation", "CCPModel", "CCPCoordinatorModel", "CCPBatchModel", "Recorder", "compute_consistency_violation",
           "VIOLATION_KINDS"]

Recorder = Callable[[str, int, dict], None]

PHASE_DELIVER, PHASE_TURNS, PHASE_SETTLE = 0, 1, 2

#: R1707: the violation kinds that are verdicts of their own (any other kind is reported as safety).
VIOLATION_KINDS = ("deadlock", "safety", "consistency", "termination", "timing")


@dataclass(frozen=True)
class ModelViolation:
    """R1705: what a state breaks: its kind (deadlock, safety, consistency, termination, timing)."""

    kind: str
    message: str
    agents: tuple[int, ...] = ()


class _Agent:
    """One agent's body and knowledge in a thawed configuration (R502: nothing shared)."""

    __slots__ = ("id", "modules", "pos", "waypoint", "unfound", "to_announce", "known", "roster", "ballots",
                 "selection", "deadline", "round", "replica", "tasks", "task_index", "target", "finish_step",
                 "search_end", "sensed", "extra")

    def freeze(self) -> tuple:
        r = self.replica
        rep = None if r is None else (tuple(r.cost[j] for j in sorted(r.cost)),
                                      tuple(r.location[j] for j in sorted(r.location)),
                                      tuple(r.unscheduled), tuple(r.assignments))
        return (self.modules, self.pos, self.waypoint, self.unfound, self.to_announce, self.known, self.roster,
                self.ballots, self.selection, self.deadline, self.round, rep, self.tasks, self.task_index,
                self.target, self.finish_step, self.search_end, tuple(sorted(self.extra.items())))


class CCPModel:
    """R1701-R1706: CCP (R610-R613, R701-R706, R801-R806) as a nondeterministic transition system."""

    protocol_name = "ccp"
    #: R1718 (b): filing is order-free (sets and sorted tuples), and the move phase reads no knowledge
    filing_commutes = True

    def __init__(self, scenario: Scenario, max_delay: int, latency: int | None = None):
        if max_delay < 1:
            raise InputError("must be at least 1", field="--max-delay")
        self.scenario = scenario
        self.n = scenario.agents
        self.latency = scenario.latency if latency is None else latency  # the protocol's timing parameter
        self.max_delay = max_delay
        self.protocol: Protocol = PROTOCOLS[self.protocol_name]
        self.objects = {o.id: o for o in scenario.objects}
        self.paths = scenario.sweep_paths
        subareas = scenario.subareas
        self.owner = {o.id: next(j for j, r in enumerate(subareas) if r.contains(o.location))
                      for o in scenario.objects}
        self.budget = compute_step_budget(scenario)
        self.tables = {m.name: m for m in self.protocol.modules}
        self.final_motion = set(self.tables["motion"].final)
        self.rec: Recorder | None = None
        self._ids: dict[tuple, int] = {}
        self._problems: dict[int, ProblemObject] = {}

    # -- configurations -----------------------------------------------------------------------
    def initial(self) -> tuple:
        """R1703: time 0, every agent at the base with its modules in their initial states."""
        agents = []
        for j in range(self.n):
            a = _Agent()
            a.id = j
            a.modules = tuple(self.tables[m].initial for m in ("search", "comm", "motion"))
            a.pos = self.scenario.get_start(j)  # R221
            a.waypoint = self._advance(j, a.pos, 0)
            a.unfound = tuple(sorted(i for i, o in self.owner.items() if o == j))
            a.to_announce = ()
            a.known = ()
            a.roster = (None,) * self.n
            a.ballots = ()
            a.selection = a.deadline = a.replica = a.target = a.finish_step = a.search_end = None
            a.round = 0
            a.tasks = ()
            a.task_index = 0
            a.extra = self.initial_extra()
            agents.append(a.freeze())
        objects = tuple((o.location, False, False, False) for o in self.scenario.objects)
        committed = (0,) * len(self.objects)
        return (0, PHASE_DELIVER, (), (), tuple(agents), objects, committed, 0)

    def thaw(self, state: tuple) -> dict:
        t, phase, turned, inflight, agents, objects, committed, faults = state
        return {"t": t, "phase": phase, "turned": turned, "inflight": list(inflight),
                "agents": [self.thaw_agent(j, fr) for j, fr in enumerate(agents)],
                "objects": [list(o) for o in objects], "committed": list(committed), "faults": faults}

    def thaw_agent(self, j: int, fr: tuple) -> _Agent:
        """R1703: one agent's frozen part as a mutable agent (R502: an agent's state is its own)."""
        a = _Agent()
        a.id = j
        (a.modules, a.pos, a.waypoint, a.unfound, a.to_announce, a.known, a.roster, a.ballots, a.selection,
         a.deadline, a.round, rep, a.tasks, a.task_index, a.target, a.finish_step, a.search_end, extra) = fr
        a.extra = dict(extra)
        if rep is None:
            a.replica = None
        else:
            cost, loc, unscheduled, assignments = rep
            a.replica = CoordinationState(
                objects={i: self._problem_object(i) for i in a.known},
                cost=dict(enumerate(cost)), location=dict(enumerate(loc)),
                unscheduled=list(unscheduled), assignments=list(assignments), moves=self.scenario.moves)
        return a

    def freeze(self, c: dict) -> tuple:
        return (c["t"], c["phase"], tuple(c["turned"]), tuple(sorted(c["inflight"])),
                tuple(a.freeze() for a in c["agents"]), tuple(tuple(o) for o in c["objects"]),
                tuple(c["committed"]), c["faults"])

    def initial_extra(self) -> dict:
        """Variant-specific knowledge of an agent (hashable values only)."""
        return {}

    def _problem_object(self, i: int) -> ProblemObject:
        p = self._problems.get(i)
        if p is None:
            o = self.objects[i]
            p = self._problems[i] = ProblemObject(i, o.location, o.destination, o.agents_needed)
        return p

    def _advance(self, j: int, pos, waypoint: int) -> int:
        """R405: a waypoint is visited when the agent stands on it."""
        path = self.paths[j]
        while waypoint < len(path) and pos == path[waypoint]:
            waypoint += 1
        return waypoint

    # -- the transition relation (R1702) --------------------------------------------------------
    def actions(self, state: tuple) -> list[tuple]:
        """R1702: the actions enabled in ``state``, in a fixed order."""
        t, phase, turned, inflight, agents, _, _, _ = state
        if phase == PHASE_DELIVER:
            out = [("deliver", m) for m in sorted(set(inflight)) if m[0] + 1 <= t]
            if not any(m[0] + self.max_delay <= t for m in inflight):
                out.append(("turns",))
            return out
        if phase == PHASE_TURNS:
            return [("turn", j) for j in range(self.n) if j not in turned]
        c = self.thaw(state)
        out = [("settle", a.id) for a in c["agents"] if self.is_settle_enabled(c, a)]
        return out or [("move",)]

    def apply(self, state: tuple, action: tuple) -> tuple[tuple, ModelViolation | None]:
        """R1702: the successor of ``state`` under ``action`` and the violation it shows, if any."""
        c = self.thaw(state)
        self._violation = None
        kind = action[0]
        if kind == "deliver":
            c["inflight"].remove(action[1])
            self.process_delivery(c, action[1])
            c["turned"] = (-1,)  # R1704: the step has begun (no longer a step-start state)
        elif kind == "turns":
            c["phase"], c["turned"] = PHASE_TURNS, ()
        elif kind == "turn":
            a = c["agents"][action[1]]
            self.process_turn(c, a)
            c["turned"] = tuple(sorted(c["turned"] + (a.id,)))
            if len(c["turned"]) == self.n:
                c["phase"], c["turned"] = PHASE_SETTLE, ()
        elif kind == "settle":
            self.process_settle(c, c["agents"][action[1]])
        elif kind == "move":
            self._move(c)
            c["t"] += 1
            c["phase"] = PHASE_DELIVER
        else:
            self._violation = self._violation or ModelViolation("bug", f"unknown action {action!r}")
        self._check_consistency(c)
        return self.freeze(c), self._violation

    def process_delivery(self, c: dict, m: tuple) -> None:
        """R1702 (1): a message taken off the channel enters its recipient's knowledge (R606 a)."""
        self._file(c, m)

    def process_turn(self, c: dict, a: _Agent) -> None:
        """R1702 (2), R606 (b): an agent's turn: it senses, then runs search, motion and comm to a fixpoint."""
        self._sense(c, a)
        for module in ("search", "motion", "comm"):
            self._run_module(c, a, module)

    def process_settle(self, c: dict, a: _Agent) -> None:
        """R1702 (3), R606 (c): an agent's motion module runs again to a fixpoint."""
        self._run_module(c, a, "motion")

    def is_settle_enabled(self, c: dict, a: _Agent) -> bool:
        """R1702 (3): whether a motion row of the agent is enabled in the settle phase."""
        return self._enabled_row(c, a, "motion") is not None

    def is_terminal(self, state: tuple) -> ModelViolation | None | bool:
        """R1704: True when every agent is final and all is delivered; a violation when stuck or late."""
        t, phase, turned, inflight, agents, objects, _, _ = state
        if phase != PHASE_DELIVER or turned:
            return False  # R1704: judged only at the start of a step, before any delivery
        c = self.thaw(state)
        if all(a.modules[2] in self.final_motion for a in c["agents"]):
            stranded = [i for i, o in enumerate(objects) if not o[3]]
            if stranded:
                return ModelViolation("termination", f"every agent finished but objects {stranded} were "
                                                     f"never delivered")
            return True
        if t > self.budget:
            return ModelViolation("termination", f"still running after the step budget {self.budget}")
        if not inflight and not any(self._is_live(c, a) for a in c["agents"]
                                    if a.modules[2] not in self.final_motion):
            waiting = [a for a in c["agents"] if a.modules[2] == "WAITING"]
            desc = ", ".join(f"agent {a.id} waits at object {a.target}" for a in waiting) or \
                "no agent can act and no message is in flight"
            return ModelViolation("deadlock", desc, tuple(a.id for a in c["agents"]
                                                          if a.modules[2] not in self.final_motion))
        return False

    def _is_live(self, c: dict, a: _Agent) -> bool:
        """R1704 (R905): an agent that moves or awaits a timer can still change the configuration."""
        search, comm, motion = a.modules
        if motion in ("SWEEPING", "HELPING", "MOVING", "DECISION"):
            return True
        if comm == "SELECTING" or (comm == "AWAITING" and all(r is not None for r in a.roster)):
            return True
        return False

    # -- module interpretation (R603 with the model's own bindings, R602) -----------------------
    def _bind(self, kind: str, name: str | None, module: str) -> Callable | None:
        if name is None:
            return None
        fn = getattr(self, f"{kind}_{module}_{name}", None) or getattr(self, f"{kind}_{name}", None)
        if fn is None:
            raise InputError(f"the {self.protocol_name} model has no binding for {kind} {name!r}")
        return fn

    def _enabled_row(self, c: dict, a: _Agent, module: str):
        index = ("search", "comm", "motion").index(module)
        for row in self.tables[module].outgoing(a.modules[index]):
            guard = self._bind("guard", row.guard, module)
            if self._bind("event", row.event, module)(c, a) and (guard is None or guard(c, a)):
                return row
        return None

    def _run_module(self, c: dict, a: _Agent, module: str) -> None:
        index = ("search", "comm", "motion").index(module)
        for _ in range(64):
            row = self._enabled_row(c, a, module)
            if row is None:
                return
            before = self._global_state(a) if row.realizes else None
            action = self._bind("action", row.action, module)
            if action is not None:
                action(c, a)
            mods = list(a.modules)
            mods[index] = row.target
            a.modules = tuple(mods)
            record = {"agent": a.id, "module": module, "from": row.source, "event": row.event, "to": row.target}
            if module == "motion":
                record["target"] = a.target  # the motion target after the row (as the reference reports it)
            self._emit(c, "fsa", record)
            if row.realizes:
                after = self._global_state(a)
                if not self.protocol.global_machine.allows(before, row.realizes, after):
                    self._flag("safety", f"agent {a.id} {module} row realizes {before} --{row.realizes}--> "
                                         f"{after}, not a global transition", (a.id,))
                self._emit(c, "fsa", {"agent": a.id, "module": "agent", "from": before, "event": row.realizes,
                                      "to": after})
        self._flag("bug", f"agent {a.id} {module} fired 64 rows in one step", (a.id,))

    def _global_state(self, a: _Agent) -> str:
        search, comm, motion = a.modules
        return compute_global_state(self.protocol, search, comm, motion)

    # -- channel (R501-R504 with delays 1..max_delay) --------------------------------------------
    def _send(self, c: dict, a: _Agent, kind: str, payload: tuple, recipients: list[int] | None = None) -> None:
        t = c["t"]
        if recipients is None:
            recipients = [j for j in range(self.n) if j != a.id]
        group = tuple(recipients)
        for r in recipients:
            c["inflight"].append((t, kind, a.id, r, payload, group))
        if self.rec is not None:
            mid = self._ids.setdefault((t, kind, a.id, payload, group), len(self._ids))
            self._emit(c, "message_sent", {"id": mid, "kind": kind, "from": a.id, "to": recipients,
                                           "deliver_at": None, "payload": self._payload_json(kind, payload)})

    def _payload_json(self, kind: str, payload: tuple) -> dict:
        if kind == "found":
            return {"object": payload[0]}
        if kind == "search_done":
            return {"step": payload[0], "position": list(payload[1]), "found": payload[2]}
        if kind == "result":
            return {"round": payload[0], "object": payload[1], "agents": list(payload[2]), "start": payload[3],
                    "finish": payload[4]}
        return {"round": payload[0], "object": payload[1]}

    def _file(self, c: dict, m: tuple) -> None:
        """R606 (b): a delivered message enters its recipient's knowledge."""
        sent, kind, sender, r, payload, group = m
        a = c["agents"][r]
        if kind == "found":
            a.known = tuple(sorted(set(a.known) | {payload[0]}))
        elif kind == "search_done":
            roster = list(a.roster)
            roster[sender] = (payload[0], payload[1])
            a.roster = tuple(roster)
        elif kind == "select":
            a.ballots = tuple(sorted(a.ballots + ((payload[0], sender, payload[1]),)))
        else:
            self.file_other(a, kind, sender, payload)
        if self.rec is not None:
            self._emit(c, "message_delivered", {"id": self._ids[(sent, kind, sender, payload, group)], "kind": kind,
                                                "from": sender, "to": r})

    def file_other(self, a: _Agent, kind: str, sender: int, payload: tuple) -> None:
        """A variant's own message kinds."""
        self._flag("bug", f"agent {a.id} received a message of unknown kind {kind!r}", (a.id,))

    # -- search bindings (R611, R404-R405) ------------------------------------------------------
    def _sense(self, c: dict, a: _Agent) -> None:
        r = self.scenario.sensor_range
        a.sensed = tuple(i for i in a.unfound if is_sensed(a.pos, self.objects[i].location, r))

    def event_search_object_found(self, c, a) -> bool:
        return bool(getattr(a, "sensed", ()))

    def action_record_found(self, c, a) -> None:
        a.unfound = tuple(i for i in a.unfound if i not in a.sensed)
        a.known = tuple(sorted(set(a.known) | set(a.sensed)))
        a.to_announce = tuple(sorted(set(a.to_announce) | set(a.sensed)))
        for i in a.sensed:
            self._emit(c, "object", {"object": i, "event": "found", "agents": [a.id],
                                     "position": list(self.objects[i].location)})
        a.sensed = ()

    def event_search_search_complete(self, c, a) -> bool:
        return a.waypoint >= len(self.paths[a.id])

    def event_search_complete(self, c, a) -> bool:
        return a.modules[0] == "DONE"

    # -- comm bindings (R612, R701-R706) --------------------------------------------------------
    def event_comm_object_found(self, c, a) -> bool:
        return bool(a.to_announce)

    def action_broadcast_found(self, c, a) -> None:
        for i in a.to_announce:
            self._send(c, a, "found", (i,))
        a.to_announce = ()

    def action_broadcast_search_done(self, c, a) -> None:
        t = c["t"]
        a.search_end = t
        roster = list(a.roster)
        roster[a.id] = (t, a.pos)
        a.roster = tuple(roster)
        found = sum(1 for i in a.known if self.owner[i] == a.id)
        self._send(c, a, "search_done", (t, a.pos, found))

    def event_all_searched(self, c, a) -> bool:
        if any(r is None for r in a.roster):
            return False
        return c["t"] >= max(r[0] for r in a.roster) + self.latency

    def action_start_coordination(self, c, a) -> None:
        t = c["t"]
        base = t + self.get_coordination_length(len(a.known))
        a.replica = CoordinationState(
            objects={i: self._problem_object(i) for i in a.known},
            cost={j: base for j in range(self.n)},
            location={j: a.roster[j][1] for j in range(self.n)},
            unscheduled=list(a.known), moves=self.scenario.moves)
        a.round = 0
        if a.known:
            self._select(c, a)

    def get_coordination_length(self, m: int) -> int:
        """R702: m rounds of one latency each."""
        return m * self.latency

    def _select(self, c, a) -> None:
        a.selection = compute_selection(a.replica, a.id)
        a.deadline = c["t"] + self.latency
        self._send(c, a, "select", (a.round, a.selection))

    def guard_objects_remain(self, c, a) -> bool:
        return bool(a.replica.unscheduled)

    def guard_no_objects_remain(self, c, a) -> bool:
        return not a.replica.unscheduled

    def event_comm_schedule_complete(self, c, a) -> bool:
        return True

    def event_motion_schedule_complete(self, c, a) -> bool:
        return a.modules[1] == "SCHEDULED"

    def event_round_closed(self, c, a) -> bool:
        return a.deadline is not None and c["t"] >= a.deadline

    def compute_assignment(self, state: CoordinationState, opt: int, a: _Agent) -> Assignment:
        """R705 (the hook test-only mutants override)."""
        return process_assignment(state, opt)

    def action_close_round(self, c, a) -> None:
        state = a.replica
        ballot = sorted([(a.id, a.selection)] + [(s, o) for k, s, o in a.ballots if k == a.round])
        a.ballots = tuple(b for b in a.ballots if b[0] != a.round)
        candidates = [o for _, o in ballot if o in state.objects and o in state.unscheduled]
        opt = compute_opt(state, candidates)
        assignment = self.compute_assignment(state, opt, a)
        self._emit(c, "decision", {"agent": a.id, "round": a.round, "selections": [list(b) for b in ballot],
                                   "opt": opt, "threshold": assignment.start, "assigned": list(assignment.agents),
                                   "start": assignment.start, "finish": assignment.finish})
        a.round += 1
        a.deadline = None
        if state.unscheduled:
            self._select(c, a)

    def action_adopt_schedule(self, c, a) -> None:
        state = a.replica
        a.tasks = tuple(x.object for x in state.assignments if a.id in x.agents)
        self._emit(c, "schedule", {"agent": a.id, "schedule": [{"object": x.object, "agents": list(x.agents),
                                                                "start": x.start, "finish": x.finish}
                                                               for x in state.assignments],
                                   "makespan": max(state.cost.values())})

    # -- motion bindings (R613, R801-R806) ------------------------------------------------------
    def event_next_object(self, c, a) -> bool:
        return True

    def event_all_finished(self, c, a) -> bool:
        return True

    def guard_has_next_object(self, c, a) -> bool:
        return a.task_index < len(a.tasks)

    def guard_no_next_object(self, c, a) -> bool:
        return a.task_index >= len(a.tasks)

    def action_finish(self, c, a) -> None:
        a.finish_step = c["t"]

    def action_take_next_object(self, c, a) -> None:
        a.target = a.tasks[a.task_index]

    def event_reach(self, c, a) -> bool:
        return a.pos == self.objects[a.target].location

    def action_join(self, c, a) -> None:
        c["committed"][a.target] += 1

    def event_enough_agents(self, c, a) -> bool:
        pos, lifted, moved, delivered = c["objects"][a.target]
        o = self.objects[a.target]
        return not delivered and pos == o.location and c["committed"][a.target] >= o.agents_needed

    def action_lift(self, c, a) -> None:
        c["objects"][a.target][1] = True

    def event_arrive(self, c, a) -> bool:
        return a.pos == self.objects[a.target].destination

    def action_release(self, c, a) -> None:
        obj = c["objects"][a.target]
        if not obj[3]:
            obj[3] = True
            self._emit_delivered(c, a, obj)
        self._check_time(c, a.target, [a.id], "finish")  # R1705: each carrier checks its own replica
        c["committed"][a.target] -= 1
        a.task_index += 1
        a.target = None

    def _emit_delivered(self, c: dict, a: _Agent, obj: list) -> None:
        """R1714: only a recording replay reads the other carriers (a search's turn reads its own agent only)."""
        if self.rec is not None:
            carriers = sorted(b.id for b in c["agents"] if b.target == a.target and b.modules[2] == "MOVING")
            self._emit(c, "object", {"object": a.target, "event": "delivered", "agents": carriers,
                                     "position": list(obj[0])})

    # -- the move phase (R606 d, R804-R805) -----------------------------------------------------
    def _move(self, c: dict) -> None:
        carried: dict[int, list[_Agent]] = {}
        for a in c["agents"]:
            motion = a.modules[2]
            if motion == "SWEEPING":
                path = self.paths[a.id]
                if a.waypoint < len(path):
                    a.pos = compute_step_toward(a.pos, path[a.waypoint], self.scenario.moves)
                    a.waypoint = self._advance(a.id, a.pos, a.waypoint)
            elif motion == "HELPING":
                a.pos = compute_step_toward(a.pos, self.objects[a.target].location, self.scenario.moves)
            elif motion == "MOVING":
                a.pos = compute_step_toward(a.pos, self.objects[a.target].destination, self.scenario.moves)
                carried.setdefault(a.target, []).append(a)
        for i in sorted(carried):
            group = carried[i]
            obj = c["objects"][i]
            ids = sorted(a.id for a in group)
            if len({a.pos for a in group}) != 1 or len(group) < self.objects[i].agents_needed or obj[3]:
                self._flag("safety", f"object {i} moved with carriers {ids}; it needs "
                                     f"{self.objects[i].agents_needed} on one cell", tuple(ids))
            if not obj[2]:
                obj[2] = True
                self._emit(c, "object", {"object": i, "event": "pickup", "agents": ids, "position": list(obj[0])})
                self._check_time(c, i, ids, "start")
            obj[0] = group[0].pos

    # -- invariants (R1705) ---------------------------------------------------------------------
    def _check_time(self, c: dict, i: int, carriers: list[int], which: str) -> None:
        for j in carriers:
            entry = next((x for x in c["agents"][j].replica.assignments if x.object == i), None)
            want = None if entry is None else (entry.start if which == "start" else entry.finish)
            if want != c["t"]:
                self._flag("timing", f"object {i} {'picked up' if which == 'start' else 'delivered'} in step "
                                     f"{c['t']}; agent {j}'s replica predicts {which} {want}", (j,))

    def _check_consistency(self, c: dict) -> None:
        bad = compute_consistency_violation(tuple(None if a.replica is None else tuple(a.replica.assignments)
                                                  for a in c["agents"]))
        if bad is not None and self._violation is None:
            self._violation = bad

    def _flag(self, kind: str, message: str, agents: tuple[int, ...] = ()) -> None:
        if self._violation is None:
            self._violation = ModelViolation(kind, message, agents)

    def keyframe(self, state: tuple) -> dict:
        """R1106: the configuration at the start of a step, for counterexample traces."""
        c = self.thaw(state)
        return {"step": c["t"],
                "agents": [{"id": a.id, "position": list(a.pos), "state": self._global_state(a),
                            "modules": dict(zip(("search", "comm", "motion"), a.modules)), "target": a.target,
                            "task_index": a.task_index, "waypoint": a.waypoint} for a in c["agents"]],
                "objects": [{"id": i, "position": list(o[0]),
                             "status": "delivered" if o[3] else ("carried" if o[1] else "waiting")}
                            for i, o in enumerate(c["objects"])]}

    def _emit(self, c: dict, topic: str, record: dict) -> None:
        if self.rec is not None:
            self.rec(topic, c["t"], {"step": c["t"], **record})


def compute_consistency_violation(seqs: tuple) -> ModelViolation | None:
    """R1705: the first pair of agents (j < k) whose replicas' assignment sequences are not prefixes of one another.

    ``seqs[j]`` is agent j's sequence, or None while it has no replica.
    """
    for j, x in enumerate(seqs):
        if x is None:
            continue
        for k in range(j + 1, len(seqs)):
            y = seqs[k]
            if y is None:
                continue
            n = min(len(x), len(y))
            if x[:n] != y[:n]:
                p = next(i for i in range(n) if x[i] != y[i])
                return ModelViolation("consistency", f"replicas of agents {j} and {k} differ at position {p}: "
                                                     f"{_fmt(x[p])} vs {_fmt(y[p])}", (j, k))
    return None


def _fmt(x: Assignment) -> str:
    return f"object {x.object} by {list(x.agents)} at {x.start}-{x.finish}"


class CCPCoordinatorModel(CCPModel):
    """R1701 for ccp-coordinator (R1410-R1415): selections go to agent 0, which returns each result."""

    protocol_name = "ccp-coordinator"
    coordinator = 0  # R1410

    def initial_extra(self) -> dict:
        return {"decide_at": None, "result_at": None, "decided": False, "results": ()}

    def get_coordination_length(self, m: int) -> int:
        """R1412: each round takes two latencies: selections in, result out."""
        return 2 * m * self.latency

    def _select(self, c, a) -> None:
        a.selection = compute_selection(a.replica, a.id)
        t = c["t"]
        a.extra.update(decide_at=t + self.latency, result_at=t + 2 * self.latency, decided=False)
        if a.id != self.coordinator:
            self._send(c, a, "select", (a.round, a.selection), [self.coordinator])

    def file_other(self, a, kind, sender, payload) -> None:
        if kind == "result":
            a.extra["results"] = tuple(sorted(a.extra["results"] + (payload,)))
        else:
            super().file_other(a, kind, sender, payload)

    def guard_is_coordinator(self, c, a) -> bool:
        return a.id == self.coordinator

    def event_selections_in(self, c, a) -> bool:
        x = a.extra
        return x["result_at"] is not None and not x["decided"] and c["t"] >= x["decide_at"]

    def action_decide_round(self, c, a) -> None:
        state = a.replica
        ballot = sorted([(a.id, a.selection)] + [(s, o) for k, s, o in a.ballots if k == a.round])
        a.ballots = tuple(b for b in a.ballots if b[0] != a.round)
        candidates = [o for _, o in ballot if o in state.objects and o in state.unscheduled]
        opt = compute_opt(state, candidates)
        x = self.compute_assignment(state, opt, a)
        self._emit(c, "decision", {"agent": a.id, "round": a.round, "selections": [list(b) for b in ballot],
                                   "opt": opt, "threshold": x.start, "assigned": list(x.agents),
                                   "start": x.start, "finish": x.finish})
        self._send(c, a, "result", (a.round, opt, x.agents, x.start, x.finish))
        a.extra["decided"] = True

    def guard_round_pending(self, c, a) -> bool:
        return a.extra["result_at"] is not None

    def event_result_in(self, c, a) -> bool:
        x = a.extra
        if x["result_at"] is None or c["t"] < x["result_at"]:
            return False
        return a.id == self.coordinator or any(r[0] == a.round for r in x["results"])

    def action_apply_result(self, c, a) -> None:
        """R1413: a result updates the replica; it must be what the replica itself would decide."""
        state = a.replica
        if a.id != self.coordinator:
            r = next(r for r in a.extra["results"] if r[0] == a.round)
            a.extra["results"] = tuple(x for x in a.extra["results"] if x[0] != a.round)
            _, opt, agents, start, finish = r
            if opt not in state.unscheduled:
                self._flag("consistency", f"agent {a.id} received a result for object {opt}, which its replica "
                                          f"has already scheduled or does not know", (a.id,))
            else:
                for j in agents:
                    state.cost[j], state.location[j] = finish, self.objects[opt].destination
                state.unscheduled.remove(opt)
                state.assignments.append(Assignment(opt, tuple(agents), start, finish))
        a.round += 1
        a.extra.update(result_at=None, decide_at=None)
        if state.unscheduled:
            self._select(c, a)

    def guard_no_objects_remain(self, c, a) -> bool:
        return not a.replica.unscheduled and a.extra["result_at"] is None


class CCPBatchModel(CCPModel):
    """R1701 for ccp-batch (R1420-R1426): coordination in batches of K announced objects during search."""

    protocol_name = "ccp-batch"

    def __init__(self, scenario: Scenario, max_delay: int, latency: int | None = None,
                 batch_size: int = DEFAULT_BATCH_SIZE):
        super().__init__(scenario, max_delay, latency)
        self.batch_size = batch_size

    def initial_extra(self) -> dict:
        return {"announced": (), "batched": (), "coordinated": False}

    def _announced(self, a: _Agent) -> dict[int, int]:
        return dict(a.extra["announced"])

    def _note(self, a: _Agent, obj: int, step: int) -> None:
        known = self._announced(a)
        known.setdefault(obj, step)
        a.extra["announced"] = tuple(sorted(known.items()))

    def file_other(self, a, kind, sender, payload) -> None:
        super().file_other(a, kind, sender, payload)

    def _file(self, c: dict, m: tuple) -> None:
        """R1421: a delivered found message also records the step it was sent."""
        super()._file(c, m)
        if m[1] == "found":
            self._note(c["agents"][m[3]], m[4][0], m[0])

    def action_broadcast_found(self, c, a) -> None:
        for i in a.to_announce:
            self._note(a, i, c["t"])
        super().action_broadcast_found(c, a)

    def guard_search_unannounced(self, c, a) -> bool:
        return a.search_end is None

    def _unbatched(self, c, a) -> list[int]:
        """R1421: objects whose found message was sent at or before t - latency and not yet batched."""
        limit = c["t"] - self.latency
        batched = set(a.extra["batched"])
        return sorted(i for i, s in self._announced(a).items() if s <= limit and i not in batched)

    def event_batch_due(self, c, a) -> bool:
        """R1421, R1423: K announced objects wait, or the search is over and any object waits."""
        unbatched = self._unbatched(c, a)
        if self.event_all_searched(c, a):
            return bool(unbatched)
        return compute_batch_trigger(len(unbatched) + len(a.extra["batched"]), len(a.extra["batched"]),
                                     self.batch_size)

    def _costs(self, a: _Agent) -> tuple[dict, dict]:
        if a.replica is not None:
            return a.replica.cost, a.replica.location
        return ({j: get_search_end(self.scenario, j) for j in range(self.n)},
                {j: (self.paths[j][-1] if self.paths[j] else self.scenario.base) for j in range(self.n)})

    def action_start_batch(self, c, a) -> None:
        """R1422: the batch's objects join the replica; CA_j = max(CA_j, B + m * latency)."""
        keys = self._unbatched(c, a)
        end = c["t"] + len(keys) * self.latency
        cost, loc = self._costs(a)
        cost = {j: max(v, end) for j, v in cost.items()}
        previous = list(a.replica.assignments) if a.replica is not None else []
        a.replica = CoordinationState(objects={i: self._problem_object(i) for i in a.known}, cost=cost,
                                      location=dict(loc), unscheduled=list(keys), assignments=previous,
                                      moves=self.scenario.moves)
        a.extra["batched"] = tuple(sorted(set(a.extra["batched"]) | set(keys)))
        a.extra["coordinated"] = True
        self._select(c, a)

    def action_adopt_batch(self, c, a) -> None:
        """R1424: the batch's assignments extend the agent's schedule and its own tasks."""
        self.action_adopt_schedule(c, a)

    def action_finish_coordination(self, c, a) -> None:
        """R1423: coordination is over; the complete schedule is reported once more."""
        if a.replica is None:
            cost, loc = self._costs(a)
            a.replica = CoordinationState(objects={}, cost={j: max(v, c["t"]) for j, v in cost.items()},
                                          location=dict(loc), unscheduled=[], moves=self.scenario.moves)
        self.action_adopt_schedule(c, a)

    def event_batch_complete(self, c, a) -> bool:
        return True

    def event_all_scheduled(self, c, a) -> bool:
        return self.event_all_searched(c, a) and not self._unbatched(c, a)

    def event_tasks_ready(self, c, a) -> bool:
        return a.task_index < len(a.tasks) or a.modules[1] == "SCHEDULED"

    def event_await_batch(self, c, a) -> bool:
        return True

    def guard_all_scheduled_and_done(self, c, a) -> bool:
        return a.task_index >= len(a.tasks) and a.modules[1] == "SCHEDULED"

    def guard_awaiting_batch(self, c, a) -> bool:
        return a.task_index >= len(a.tasks) and a.modules[1] != "SCHEDULED"

    def _is_live(self, c: dict, a: _Agent) -> bool:
        """R905: a listening agent with the roster complete or objects announced can still act."""
        if a.modules[1] == "LISTENING" and (all(r is not None for r in a.roster) or a.extra["announced"]):
            return True
        return super()._is_live(c, a)
