"""ostlab's own CCP agent behind the agent level of the wire protocol (CONFORMANCE.md R1820-R1829).

A :class:`CCPAgentPlayer` knows only what R1821 gives an agent (the area, N, the base, r, the
latency and the partition) and what each request tells it (its position, what it senses, the
messages delivered, the objects at its cell).  It executes the spec's module tables (R603) with
its own events, guards and actions, and reports every transition it fires, as an independent
implementation would.  ``ostlab serve`` plays agents with it.
"""

from __future__ import annotations

from typing import Any

from ..spec.coordination import (
    Assignment,
    CoordinationState,
    ProblemObject,
    compute_opt,
    compute_selection,
    compute_threshold,
    process_assignment,
)
from ..spec.machines import get_protocol
from ..spec.search import compute_subareas, compute_sweep_path, get_path_length, is_sensed
from ..spec.variants import DEFAULT_BATCH_SIZE, compute_batch_trigger
from ..spec.world import Area

__all__ = ["CCPAgentPlayer", "CoordinatorAgentPlayer", "BatchAgentPlayer", "PLAYERS", "get_start_cell",
           "get_world_options"]

Key = tuple[int, int, int, int, int]
_MODULE_ORDER = ("search", "motion", "comm")


def get_world_options(world: dict) -> tuple[int, str, str]:
    """R1834: the world's metric, start and sweep from ``agent_start`` (absent: 8, ``base``, ``long``)."""
    return world.get("moves", 8), world.get("start", "base"), world.get("sweep", "long")


def get_start_cell(world: dict, path: list) -> tuple[int, int]:
    """R221, R1834: an agent's cell at step 0: the base, or with ``start: subarea`` its sweep's first waypoint."""
    if world.get("start", "base") == "subarea" and path:
        return tuple(path[0])
    return tuple(world["base"])


class CCPAgentPlayer:
    """R1820: one CCP agent, driven step by step through ``agent_step`` and ``agent_settle``."""

    def __init__(self, agent_id: int, world: dict):
        self.id = agent_id
        self.protocol = get_protocol("ccp")
        area = Area(world["area"]["width"], world["area"]["height"])
        self.n = world["agents"]
        self.latency = world["latency"]
        self.r = world["sensor_range"]
        p = world["partition"]
        if not 0 <= agent_id < self.n or p["cols"] * p["rows"] != self.n:
            raise ValueError(f"agent {agent_id} does not exist in a world of {self.n} agents "
                             f"partitioned {p['cols']} x {p['rows']}")
        self.moves, self.start, self.sweep = get_world_options(world)
        self.rect = compute_subareas(area, p["cols"], p["rows"])[agent_id]
        self.path = compute_sweep_path(self.rect, self.r, self.sweep)
        self.waypoint = 0
        self.position = get_start_cell(world, self.path)
        self.modules = {m.name: m.initial for m in self.protocol.modules}
        self.step_no = 0
        self.sensed: list[Key] = []
        self.to_announce: list[Key] = []
        self.known: set[Key] = set()
        self.roster: dict[int, tuple[int, tuple[int, int]]] = {}
        self.ballots: dict[int, list[tuple[int, Key]]] = {}
        self.round = 0
        self.deadline: int | None = None
        self.selection: Key | None = None
        self.replica: CoordinationState | None = None
        self.key_of: list[Key] = []
        self.id_of: dict[Key, int] = {}
        self.tasks: list[Key] = []
        self.task_index = 0
        self.target: Key | None = None
        self.here: dict[Key, dict] = {}
        self.joined_now = False
        self.fired: list[dict] = []
        self.current: dict = {}
        self._advance()

    # -- the driver --------------------------------------------------------------------------
    def _advance(self) -> None:
        while self.waypoint < len(self.path) and self.position == self.path[self.waypoint]:
            self.waypoint += 1

    def _observe(self, req: dict) -> None:
        self.step_no = req["step"]
        self.position = tuple(req["position"])
        self._advance()
        self.here = {tuple(h["object"]): h for h in req["here"]}
        self.joined_now = False
        self.fired = []

    def step(self, req: dict) -> dict:
        """R1822: phase (b) of a step: sense, file the inbox, run search, motion, comm."""
        self._observe(req)
        self.sensed = sorted(k for k in (tuple(s["object"]) for s in req["sensed"])
                             if k not in self.known and self.rect.contains((k[0], k[1]))
                             and is_sensed(self.position, (k[0], k[1]), self.r))
        for msg in req["inbox"]:
            p = msg["payload"]
            if msg["kind"] == "found":
                self.known.add(tuple(p["object"]))
            elif msg["kind"] == "search_done":
                self.roster[msg["from"]] = (p["step"], tuple(p["position"]))
            elif msg["kind"] == "select":
                self.ballots.setdefault(p["round"], []).append((msg["from"], tuple(p["object"])))
        for module in _MODULE_ORDER:
            self._run_module(module)
        return {"transitions": self.fired, "move": self._move()}

    def settle(self, req: dict) -> dict:
        """R1823: phase (c): run the motion module again."""
        self._observe(req)
        self._run_module("motion")
        return {"transitions": self.fired, "move": self._move()}

    def _move(self) -> list[int] | None:
        """R1824: the cell the agent moves toward in the move phase (its motion state's activity)."""
        m = self.modules["motion"]
        if m == "SWEEPING":
            return list(self.path[self.waypoint]) if self.waypoint < len(self.path) else None
        if m == "HELPING":
            return [self.target[0], self.target[1]]
        if m == "MOVING":
            return [self.target[2], self.target[3]]
        return None

    def _bound(self, kind: str, name: str | None, module: str):
        if name is None:
            return None
        return getattr(self, f"{kind}_{module}_{name}", None) or getattr(self, f"{kind}_{name}")

    def _run_module(self, module: str) -> None:
        """R603: fire the first enabled row of the current state until none is enabled."""
        machine = self.protocol.module(module)
        while True:
            for t in machine.outgoing(self.modules[module]):
                guard = self._bound("guard", t.guard, module)
                if self._bound("event", t.event, module)() and (guard is None or guard()):
                    self.current = {"module": module, "from": t.source, "event": t.event, "to": t.target}
                    action = self._bound("action", t.action, module)
                    if action is not None:
                        action()
                    self.modules[module] = t.target
                    self.fired.append(self.current)
                    break
            else:
                return

    def _send(self, kind: str, payload: dict) -> None:
        self.current.setdefault("send", []).append({"kind": kind, "to": None, "payload": payload})

    # -- search (R611) -----------------------------------------------------------------------
    def event_search_object_found(self) -> bool:
        return bool(self.sensed)

    def action_record_found(self) -> None:
        self.current["found"] = [list(k) for k in self.sensed]
        for k in self.sensed:
            self.known.add(k)
            self.to_announce.append(k)
        self.sensed = []

    def event_search_search_complete(self) -> bool:
        return self.waypoint >= len(self.path)

    def event_search_complete(self) -> bool:
        return self.modules["search"] == "DONE"

    # -- comm (R612) -------------------------------------------------------------------------
    def event_comm_object_found(self) -> bool:
        return bool(self.to_announce)

    def action_broadcast_found(self) -> None:
        for k in sorted(self.to_announce):
            self._send("found", {"object": list(k)})
        self.to_announce = []

    def action_broadcast_search_done(self) -> None:
        self.roster[self.id] = (self.step_no, self.position)
        found = sum(1 for k in self.known if self.rect.contains((k[0], k[1])))
        self._send("search_done", {"step": self.step_no, "position": list(self.position), "found": found})

    def event_all_searched(self) -> bool:
        if len(self.roster) < self.n:
            return False
        return self.step_no >= max(t for t, _ in self.roster.values()) + self.latency

    def action_start_coordination(self) -> None:
        keys = sorted(self.known)
        base_cost = self.step_no + self.get_coordination_length(len(keys))
        self.key_of = keys
        self.id_of = {k: i for i, k in enumerate(keys)}
        self.replica = CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost={j: base_cost for j in range(self.n)},
            location={j: self.roster[j][1] for j in range(self.n)},
            unscheduled=list(range(len(keys))),
            moves=self.moves,
        )
        self.round = 0
        if keys:
            self._select()

    def get_coordination_length(self, m: int) -> int:
        """R705: m rounds of one latency each."""
        return m * self.latency

    def _select(self) -> None:
        self.selection = self.key_of[compute_selection(self.replica, self.id)]
        self.deadline = self.step_no + self.latency
        self._send("select", {"round": self.round, "object": list(self.selection)})

    def guard_objects_remain(self) -> bool:
        return bool(self.replica.unscheduled)

    def guard_no_objects_remain(self) -> bool:
        return not self.replica.unscheduled

    def event_comm_schedule_complete(self) -> bool:
        return True

    def event_motion_schedule_complete(self) -> bool:
        return self.modules["comm"] == "SCHEDULED"

    def event_round_closed(self) -> bool:
        return self.deadline is not None and self.step_no >= self.deadline

    def compute_round_on_replica(self):
        """R703-R705: steps 2-3 of the algorithm on this agent's replica for the current round's ballot;
        returns the ballot, Opt, its threshold and the assignment."""
        state = self.replica
        ballot = sorted([(self.id, self.selection)] + self.ballots.pop(self.round, []))
        candidates = [self.id_of[k] for _, k in ballot if k in self.id_of and self.id_of[k] in state.unscheduled]
        opt = compute_opt(state, candidates)
        threshold = compute_threshold(state, opt)
        return ballot, opt, threshold, process_assignment(state, opt)

    def process_round_on_replica(self):
        """R703-R705, R1825: the round decided on the replica, its decision reported by object id."""
        ballot, opt, threshold, a = self.compute_round_on_replica()
        self.current["decision"] = {
            "round": self.round, "selections": [[s, self.id_of[k]] for s, k in ballot if k in self.id_of],
            "opt": opt, "threshold": threshold, "assigned": list(a.agents), "start": a.start, "finish": a.finish,
        }
        return opt, a

    def action_close_round(self) -> None:
        state = self.replica
        self.process_round_on_replica()
        self.round += 1
        self.deadline = None
        if state.unscheduled:
            self._select()

    def action_adopt_schedule(self) -> None:
        state = self.replica
        self.tasks = [self.key_of[x.object] for x in state.assignments if self.id in x.agents]
        self.current["schedule"] = {
            "schedule": [{"object": x.object, "agents": list(x.agents), "start": x.start, "finish": x.finish}
                         for x in state.assignments],
            "makespan": max(state.cost.values()),
        }

    # -- motion (R613) -----------------------------------------------------------------------
    def event_next_object(self) -> bool:
        return True

    def event_all_finished(self) -> bool:
        return True

    def guard_has_next_object(self) -> bool:
        return self.task_index < len(self.tasks)

    def guard_no_next_object(self) -> bool:
        return self.task_index >= len(self.tasks)

    def action_finish(self) -> None:
        return None

    def action_take_next_object(self) -> None:
        self.target = self.tasks[self.task_index]
        self.current["object"] = list(self.target)

    def event_reach(self) -> bool:
        return self.position == (self.target[0], self.target[1])

    def action_join(self) -> None:
        self.joined_now = True

    def event_enough_agents(self) -> bool:
        h = self.here.get(self.target)
        if h is None or not h["at_location"]:
            return False
        return h["committed"] + (1 if self.joined_now else 0) >= self.target[4]

    def action_lift(self) -> None:
        return None

    def event_arrive(self) -> bool:
        return self.position == (self.target[2], self.target[3])

    def action_release(self) -> None:
        self.task_index += 1
        self.target = None




class CoordinatorAgentPlayer(CCPAgentPlayer):
    """R1410-R1415, R1872: one ccp-coordinator agent: CCP's search, announcement and execution; each
    round's selection goes to agent 0, which decides the round and broadcasts the result."""

    COORDINATOR = 0

    def __init__(self, agent_id: int, world: dict):
        self.results: dict[int, dict] = {}
        self.decide_at: int | None = None
        self.result_at: int | None = None
        self.decided = False
        super().__init__(agent_id, world)
        self.protocol = get_protocol("ccp-coordinator")
        self.modules = {m.name: m.initial for m in self.protocol.modules}

    def step(self, req: dict) -> dict:
        """R1411: besides CCP's messages, file the coordinator's results by round."""
        for msg in req["inbox"]:
            if msg["kind"] == "result":
                self.results[msg["payload"]["round"]] = msg["payload"]
        return super().step(req)

    def _select(self) -> None:
        """R1411: select as in CCP; send the selection to the coordinator only (it keeps its own)."""
        self.selection = self.key_of[compute_selection(self.replica, self.id)]
        self.decide_at = self.step_no + self.latency
        self.result_at = self.step_no + 2 * self.latency
        self.decided = False
        if self.id != self.COORDINATOR:
            self.current.setdefault("send", []).append(
                {"kind": "select", "to": [self.COORDINATOR], "payload": {"round": self.round,
                                                                         "object": list(self.selection)}})

    def get_coordination_length(self, m: int) -> int:
        """R1412: each round takes two latencies: selections in, result out."""
        return 2 * m * self.latency

    def guard_is_coordinator(self) -> bool:
        return self.id == self.COORDINATOR

    def event_selections_in(self) -> bool:
        """R1412: the coordinator decides round k once its selections are due."""
        return self.result_at is not None and not self.decided and self.step_no >= self.decide_at

    def action_decide_round(self) -> None:
        """R1412: steps 2-3 of the algorithm on the coordinator's replica; the result goes to everyone."""
        opt, a = self.process_round_on_replica()
        self._send("result", {"round": self.round, "object": list(self.key_of[opt]), "agents": list(a.agents),
                              "start": a.start, "finish": a.finish})
        self.decided = True

    def guard_round_pending(self) -> bool:
        return self.result_at is not None

    def event_result_in(self) -> bool:
        """R1413: round k's result is applied at S + (2k+2) x latency."""
        if self.result_at is None or self.step_no < self.result_at:
            return False
        return self.id == self.COORDINATOR or self.round in self.results

    def action_apply_result(self) -> None:
        """R1413: the result updates the replica (cost, location, schedule); select again."""
        state = self.replica
        if self.id != self.COORDINATOR:
            r = self.results.pop(self.round)
            i = self.id_of[tuple(r["object"])]
            obj = state.objects[i]
            for j in r["agents"]:
                state.cost[j] = r["finish"]
                state.location[j] = obj.destination
            state.unscheduled.remove(i)
            state.assignments.append(Assignment(i, tuple(r["agents"]), r["start"], r["finish"]))
        self.round += 1
        self.result_at = self.decide_at = None
        if state.unscheduled:
            self._select()

    def guard_no_objects_remain(self) -> bool:
        return not self.replica.unscheduled and self.result_at is None


#: R1850, R1872: the agent players by protocol.
PLAYERS = {"ccp": CCPAgentPlayer, "ccp-coordinator": CoordinatorAgentPlayer}


class BatchAgentPlayer(CCPAgentPlayer):
    """R1420-R1428, R1880: one ccp-batch agent: coordination runs in batches during the search.

    Mid-search an agent cannot know the world's object ids (they rank every object's key, R301), so
    its decisions and schedules name objects by key on the wire (R1880)."""

    def __init__(self, agent_id: int, world: dict):
        super().__init__(agent_id, world)
        self.protocol = get_protocol("ccp-batch")
        self.modules = {m.name: m.initial for m in self.protocol.modules}
        options = world.get("protocol_options") or {}
        self.batch_size = options.get("batch_size", DEFAULT_BATCH_SIZE)
        area = Area(world["area"]["width"], world["area"]["height"])
        p = world["partition"]
        paths = [compute_sweep_path(rect, self.r, self.sweep) for rect in compute_subareas(area, p["cols"], p["rows"])]
        self.cost = {j: get_path_length(get_start_cell(world, path), path, self.moves)  # R1422: CA_j = T_j
                     for j, path in enumerate(paths)}
        self.location = {j: tuple(path[-1]) for j, path in enumerate(paths)}
        self.announced: dict[Key, int] = {}
        self.batched: set[Key] = set()
        self.batches: list[tuple[int, int]] = []
        self.schedule: list[tuple] = []
        self.search_end: int | None = None

    def step(self, req: dict) -> dict:
        """R1421: besides CCP's filing, note when each found message was sent."""
        for msg in req["inbox"]:
            if msg["kind"] == "found":
                self.announced[tuple(msg["payload"]["object"])] = msg["sent_at"]
        return super().step(req)

    def action_broadcast_found(self) -> None:
        for k in sorted(self.to_announce):
            self.announced[k] = self.step_no
        super().action_broadcast_found()

    def action_broadcast_search_done(self) -> None:
        super().action_broadcast_search_done()
        self.search_end = self.step_no

    def guard_search_unannounced(self) -> bool:
        return self.search_end is None

    def _unbatched(self) -> list[Key]:
        limit = self.step_no - self.latency
        return sorted(k for k, s in self.announced.items() if s <= limit and k not in self.batched)

    def event_batch_due(self) -> bool:
        """R1421, R1423: K announced objects wait, or the search is over and any object waits."""
        unbatched = self._unbatched()
        if self.event_all_searched():
            return bool(unbatched)
        return compute_batch_trigger(len(unbatched) + len(self.batched), len(self.batched), self.batch_size)

    def action_start_batch(self) -> None:
        """R1422: the batch's replica: its objects by rank; CA_j = max(CA_j, B + m x latency)."""
        keys = self._unbatched()
        end = self.step_no + len(keys) * self.latency
        for j in self.cost:
            self.cost[j] = max(self.cost[j], end)
        self.batched.update(keys)
        self.batches.append((self.step_no, len(keys)))
        self.key_of = keys
        self.id_of = {k: i for i, k in enumerate(keys)}
        self.replica = CoordinationState(
            objects={i: ProblemObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)},
            cost=self.cost, location=self.location, unscheduled=list(range(len(keys))), moves=self.moves)
        self._select()

    def action_close_round(self) -> None:
        """R704-R705 in a batch; the decision names objects by key and its batch (R1428, R1880)."""
        state = self.replica
        ballot, opt, threshold, a = self.compute_round_on_replica()
        start, _ = self.batches[-1]
        self.current["decision"] = {
            "round": self.round, "selections": [[s, list(k)] for s, k in ballot], "opt": list(self.key_of[opt]),
            "threshold": threshold, "assigned": list(a.agents), "start": a.start, "finish": a.finish,
            "batch": {"index": len(self.batches) - 1, "start": start, "objects": [list(k) for k in self.key_of]},
        }
        self.round += 1
        self.deadline = None
        if state.unscheduled:
            self._select()

    def _report_schedule(self) -> None:
        self.current["schedule"] = {
            "schedule": [{"object": list(k), "agents": list(ag), "start": s, "finish": f} for k, ag, s, f in self.schedule],
            "makespan": max(self.cost.values())}

    def event_batch_complete(self) -> bool:
        return True

    def action_adopt_batch(self) -> None:
        """R1424: the batch's assignments extend the schedule and the agent's own tasks."""
        part = [(self.key_of[x.object], x.agents, x.start, x.finish) for x in self.replica.assignments]
        self.schedule = self.schedule + part
        self.tasks = self.tasks + [k for k, agents, _, _ in part if self.id in agents]
        self._report_schedule()

    def event_all_scheduled(self) -> bool:
        return self.event_all_searched() and not self._unbatched()

    def action_finish_coordination(self) -> None:
        """R1423: coordination is over; the complete schedule is reported once more."""
        if not self.batches:
            for j in self.cost:
                self.cost[j] = max(self.cost[j], self.step_no)
        self._report_schedule()

    def event_tasks_ready(self) -> bool:
        return self.guard_has_next_object() or self.modules["comm"] == "SCHEDULED"

    def event_await_batch(self) -> bool:
        return True

    def guard_all_scheduled_and_done(self) -> bool:
        return self.guard_no_next_object() and self.modules["comm"] == "SCHEDULED"

    def guard_awaiting_batch(self) -> bool:
        return self.guard_no_next_object() and self.modules["comm"] != "SCHEDULED"


PLAYERS["ccp-batch"] = BatchAgentPlayer
