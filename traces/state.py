"""The world state at any step, from the nearest keyframe plus events (spec/TRACE.md R1215).

A keyframe is the configuration at the *start* of its step; the events of step ``t`` and the
move phase of step ``t`` turn the state at ``t`` into the state at ``t + 1``.  The move phase
has no events of its own: it is recomputed from the rules it follows (R606 (d)): each agent
performs the activity of its motion state (``sweep`` toward its next waypoint, R403/R405;
``go_to_object`` toward its target's location, R802; ``carry`` toward its target's
destination, R804) and a carried object stands where its carriers stand.  Nothing is
re-simulated: no protocol logic runs, only the kinematics of the spec.
"""

from __future__ import annotations

import copy
from typing import Callable, Iterator

from ..spec.errors import InputError
from ..spec.events import TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SUMMARY
from ..spec.machines import PROTOCOLS, compute_global_state
from ..spec.scenario import parse_scenario
from ..spec.world import compute_step_toward
from .reader import TraceReader, get_first_step_cut_error

__all__ = ["find_last_step", "get_last_step", "get_state_at", "iter_states", "process_step_events", "process_move_phase", "process_move_phases"]


class _Context:
    """What reconstruction needs besides the state: the protocol's tables, paths and objects."""

    def __init__(self, reader: TraceReader | None = None, *, run_config: dict | None = None,
                 scenario_json: dict | None = None, source: str = "<trace>"):
        if reader is not None:
            run_config, scenario_json, source = reader.run_config, reader.scenario_json, reader.path
        run_config = run_config or {}
        name = run_config.get("protocol") or (run_config.get("options") or {}).get("protocol")
        if name not in PROTOCOLS:
            raise InputError(f"protocol {name!r:.40} is unknown to this ostlab; cannot reconstruct states",
                             source=source, field="run_config.protocol")
        self.protocol = PROTOCOLS[name]
        self.motion = self.protocol.module("motion")
        self.scenario = parse_scenario(scenario_json, source=f"{source}: scenario.json")
        self.paths = self.scenario.sweep_paths
        self.objects = {o.id: o for o in self.scenario.objects}
        faults = (run_config.get("options") or {}).get("faults") or {}
        self.crash_at = {c["agent"]: c["step"] for c in faults.get("crash") or []
                         if isinstance(c, dict) and isinstance(c.get("agent"), int) and isinstance(c.get("step"), int)}
        self.activities = dict(self.motion.activities)  # R604: motion state -> activity (motion.activity)
        self._global: dict[tuple, str] = {}

    def get_global_state(self, search: str, comm: str, motion: str) -> str:
        """R605: compute_global_state of the protocol, remembered per module triple."""
        key = (search, comm, motion)
        state = self._global.get(key)
        if state is None:
            state = self._global[key] = compute_global_state(self.protocol, search, comm, motion)
        return state

    def process_keyframe_crashes(self, state: dict) -> None:
        """R1215: at a keyframe, the agents whose scheduled crash step has come are down (R2014)."""
        objects = _get_objects_index(state)
        for a in state["agents"]:
            crash = self.crash_at.get(a["id"])
            if not a.get("_down") and crash is not None and crash < state["step"]:  # its crash event is past
                _process_crash(state, a, objects)


def _get_activities(ctx) -> dict:
    """R604: motion state -> activity (a context of another shape than _Context gets it from its tables)."""
    activities = getattr(ctx, "activities", None)
    return dict(ctx.motion.activities) if activities is None else activities


def _get_global_state_of(ctx) -> Callable[[str, str, str], str]:
    """R605: the context's global-state function (remembered per module triple by _Context)."""
    get = getattr(ctx, "get_global_state", None)
    return get if get is not None else (lambda s, c, m: compute_global_state(ctx.protocol, s, c, m))


def _get_objects_index(state: dict) -> dict:
    """The state's objects by id (kept while the objects list is the same list)."""
    idx = state.get("_oidx")
    if idx is None or idx[0] is not state["objects"]:
        idx = state["_oidx"] = (state["objects"], {o["id"]: o for o in state["objects"]})
    return idx[1]


def process_step_events(state: dict, events: list[tuple[str, dict]], ctx: _Context) -> None:
    """R1215: apply one step's fsa and object events to ``state`` (module states, targets, objects)."""
    agents = {a["id"]: a for a in state["agents"]}
    objects = _get_objects_index(state)
    for topic, rec in events:
        if topic == TOPIC_FSA and rec["module"] != "agent":
            a = agents[rec["agent"]]
            if rec["module"] == "motion" and rec["from"] == "SWEEPING" and rec["to"] != "SWEEPING":
                a["_resume"] = list(a["position"])  # R1215: a sweep is suspended where the agent stands
            a["modules"][rec["module"]] = rec["to"]
            if rec["module"] == "motion" and "target" in rec:
                if a.get("target") is not None and rec["target"] is None and "task_index" in a:
                    a["task_index"] += 1  # R1215: a release ends a task of the agent's schedule
                a["target"] = rec["target"]
        elif topic == "fault" and rec.get("fault") == "crash" and rec.get("agent") in agents:
            _process_crash(state, agents[rec["agent"]], objects)
        elif topic == TOPIC_OBJECT:
            o = objects.get(rec["object"])
            if o is None:
                continue
            if rec["event"] == "pickup":
                o["status"] = "carried"
            elif rec["event"] == "delivered":
                o["status"] = "delivered"
                o["position"] = list(rec["position"])
    get_global_state = _get_global_state_of(ctx)
    for a in state["agents"]:
        m = a["modules"]
        a["state"] = get_global_state(m["search"], m["comm"], m["motion"])


def _process_crash(state: dict, a: dict, objects: dict) -> None:
    """R1215 (R2014): a crashed agent stops for good; an object it was carrying is dropped, and its
    other carriers stand still with it."""
    a["_down"] = True
    target = a.get("target")
    if a["modules"].get("motion") == "MOVING" and target is not None:
        o = objects.get(target)
        dropped = state.setdefault("_dropped", [])
        if o is not None and o["status"] != "delivered" and target not in dropped:
            dropped.append(target)


def _is_still(state: dict, a: dict) -> bool:
    """R1215 (R2014): whether the agent cannot move: crashed, or holding a dropped object."""
    if a.get("_down"):
        return True
    return a["modules"].get("motion") == "MOVING" and a.get("target") in state.get("_dropped", ())


def process_move_phase(state: dict, ctx: _Context) -> None:
    """R606 (d), R1215: every agent performs its motion state's activity; carried objects follow."""
    moves = ctx.scenario.moves
    _process_moves(state, ctx, 1, lambda pos, goal, k: compute_step_toward(pos, goal, moves))


def _move_toward(pos: tuple[int, int], goal: tuple[int, int], n: int) -> tuple[int, int]:
    """R102 repeated ``n`` times: each coordinate moves min(n, distance) cells toward the goal."""
    dx, dy = goal[0] - pos[0], goal[1] - pos[1]
    return (pos[0] + max(-n, min(n, dx)), pos[1] + max(-n, min(n, dy)))


def process_move_phases(state: dict, ctx: _Context, n: int) -> None:
    """R1215, R1261: ``n`` move phases at once, for steps without events (the activities and goals
    stay fixed): the same as ``n`` calls of :func:`process_move_phase`, in time independent of ``n``
    except for the waypoints a sweep passes."""
    if n <= 0:
        return
    if getattr(ctx.scenario, "moves", 8) != 8:  # the closed form below is for 8-connected moves (R102)
        for _ in range(n):
            process_move_phase(state, ctx)
        return
    _process_moves(state, ctx, n, _move_toward)


def _process_moves(state: dict, ctx: _Context, n: int,
                   toward: Callable[[tuple[int, int], tuple[int, int], int], tuple[int, int]]) -> None:
    """R606 (d), R1215: ``n`` move phases with the activities fixed; ``toward(pos, goal, k)`` is where
    ``k <= n`` steps toward ``goal`` lead (``n = 1``: one step under the scenario's metric)."""
    objects = _get_objects_index(state)
    activities, paths, dropped = _get_activities(ctx), ctx.paths, state.get("_dropped")
    for a in state["agents"]:
        activity = activities.get(a["modules"]["motion"])
        if activity is None or a.get("_down") or (dropped and _is_still(state, a)):
            continue
        pos = tuple(a["position"])
        if activity == "sweep":
            path = paths[a["id"]]
            w, left, end = a.get("waypoint", 0), n, len(path)
            while left > 0 and w < end:
                goal = path[w]
                # standing on the waypoint still spends one step
                t = min(max(abs(goal[0] - pos[0]), abs(goal[1] - pos[1]), 1), left)
                pos = toward(pos, goal, t)
                left -= t
                while w < end and pos == path[w]:
                    w += 1
            a["waypoint"] = w
        elif activity == "return_to_sweep":
            if a.get("_resume") is None:
                raise _MissingHistory(f"agent {a['id']} returns to its sweep at step {state['step']} but where "
                                      "it left it is unknown")
            pos = toward(pos, tuple(a["_resume"]), n)
        elif activity in ("go_to_object", "carry"):
            obj = ctx.objects.get(a.get("target"))
            if obj is None:
                raise InputError(f"agent {a['id']} performs {activity} without a known target at step "
                                 f"{state['step']}; the trace cannot be reconstructed")
            goal = obj.location if activity == "go_to_object" else obj.destination
            pos = toward(pos, goal, n)
            if activity == "carry" and obj.id in objects and objects[obj.id]["status"] != "delivered":
                objects[obj.id]["position"] = list(pos)
        else:
            raise InputError(f"activity {activity!r} has no kinematics rule; cannot reconstruct step "
                             f"{state['step']}")
        a["position"] = list(pos)


#: R1215: the agent fields a reconstructed state has (others in keyframes are protocol-private).
AGENT_FIELDS = ("id", "position", "state", "modules", "target", "task_index", "waypoint")


def get_view(state: dict, with_down: bool = False) -> dict:
    """R1215: the reconstructed state as reported: the keyframe's shape, agents with AGENT_FIELDS only
    (and, for pictures, ``down``: the ids of crashed agents, R2301)."""
    view = {"step": state["step"],
            "agents": [{k: copy.deepcopy(a[k]) for k in AGENT_FIELDS if k in a} for a in state["agents"]],
            "objects": copy.deepcopy(state["objects"])}
    if with_down:
        view["down"] = [a["id"] for a in state["agents"] if a.get("_down")]
    return view


def _copy_json(value):
    """A deep copy of decoded JSON (a keyframe), through orjson: the same value, many times faster than
    ``copy.deepcopy`` (which stays for what orjson cannot encode, such as integers past 64 bits)."""
    import orjson

    try:
        return orjson.loads(orjson.dumps(value))
    except (TypeError, orjson.JSONEncodeError):
        return copy.deepcopy(value)


def _needs_history(state: dict, ctx: "_Context") -> bool:
    """Whether some agent's activity needs memory a keyframe does not hold (a suspended sweep)."""
    activities = _get_activities(ctx)
    return any(activities.get(a["modules"]["motion"]) == "return_to_sweep" and a.get("_resume") is None
               for a in state["agents"])


def iter_states(reader: TraceReader, steps: list[int], *, with_down: bool = False, raw: bool = False
                ) -> Iterator[dict]:
    """R1215: the states at the given steps (ascending), one streaming pass from the nearest keyframe.

    ``raw=True`` yields the live internal state itself (no copy; crashed agents have ``_down``): read
    it before asking for the next one, never change it.
    """
    steps = sorted(set(steps))
    done = 0
    try:
        for state in _iter_states(reader, steps, from_zero=False, with_down=with_down, raw=raw):
            done += 1
            yield state
    except _Restart:
        for k, state in enumerate(_iter_states(reader, steps, from_zero=True, with_down=with_down, raw=raw)):
            if k >= done:
                yield state


class _Restart(Exception):
    """Internal: the chosen keyframe lacks history; start again from step 0."""


class _MissingHistory(InputError):
    """An activity needs memory that neither the keyframe nor the events since hold."""


def _iter_states(reader: TraceReader, steps: list[int], from_zero: bool, with_down: bool = False,
                 raw: bool = False) -> Iterator[dict]:
    if not steps:
        return
    ctx = _Context(reader)
    interval = reader.keyframe_interval or 0
    first = steps[0]
    start = (first // interval) * interval if interval > 0 else 0
    last = find_last_step(reader)
    if last is not None and interval > 0 and last > 0:
        start = min(start, ((last - 1) // interval) * interval)  # no keyframe at the final step
    if from_zero:
        start = 0
    if last is not None and steps[-1] > last:
        raise InputError(f"step {steps[-1]} is beyond the end of the trace (last step {last})", source=reader.path)
    if first < 0:
        raise InputError(f"step {first} is negative", source=reader.path)
    state: dict | None = None
    pending: list[tuple[str, dict]] = []
    current = None  # the step whose events are in ``pending``
    want = iter(steps)
    target = next(want)

    def advance_to(step: int):
        """Finish the steps before ``step``; yield the wanted states on the way."""
        nonlocal state, pending, current, target
        while state is not None and state["step"] < step:
            if state["step"] == current:
                process_step_events(state, pending, ctx)
                pending = []
            # R1262: the steps before the next event or wanted state have no events: their move
            # phases are taken in one go (exactly as many single ones)
            n = (step if target is None else min(step, target)) - state["step"]
            try:
                if n > 1:
                    process_move_phases(state, ctx, n)
                else:
                    process_move_phase(state, ctx)
            except _MissingHistory:
                if from_zero or start == 0:
                    raise
                raise _Restart() from None
            state["step"] += max(1, n)
            while target is not None and state["step"] == target:
                yield state if raw else get_view(state, with_down)
                target = next(want, None)

    for topic, step, rec in reader.events(from_step=start):
        if target is None:
            return
        if topic == TOPIC_KEYFRAME and step <= target and (state is None or step > state["step"]):
            if state is not None:
                yield from advance_to(step)
                if target is None:
                    return
            kept = {a["id"]: (a.get("_resume"), a.get("_down")) for a in state["agents"]} if state else {}
            dropped = list(state.get("_dropped", [])) if state else []
            state = _copy_json(rec)
            for a in state["agents"]:
                a["_resume"], a["_down"] = kept.get(a["id"], (None, None))
            if dropped:
                state["_dropped"] = dropped
            ctx.process_keyframe_crashes(state)
            if _needs_history(state, ctx):
                raise _Restart()
            pending, current = [], step
            while target is not None and state["step"] == target:
                yield state if raw else get_view(state, with_down)
                target = next(want, None)
            continue
        if state is None:
            continue
        if step != current:
            yield from advance_to(step)
            if target is None:
                return
            current = step
        if topic == TOPIC_SUMMARY:
            break
        pending.append((topic, rec))
    if state is None:
        raise InputError(f"no keyframe at or before step {first} in the trace", source=reader.path)
    end = last if last is not None else state["step"]
    while target is not None and target <= end:  # steps after the last event: the move phase alone
        yield from advance_to(target)
    if target is not None:
        raise InputError(f"step {target} is beyond the readable part of the trace", source=reader.path)


def find_last_step(reader: TraceReader) -> int | None:
    """R1212, R2313: the last step whose state is defined: the summary's step count, else the step after the
    truncation point; None when neither is known (no summary and no complete step)."""
    summary = reader.summary
    if summary is not None and isinstance(summary.get("steps"), int):
        return summary["steps"]
    t = reader.truncated_after
    return t + 1 if t is not None and t >= 0 else None


def get_last_step(reader: TraceReader) -> int:
    """R1212, R2313: :func:`find_last_step`, or a one-line input error naming why there is none."""
    last = find_last_step(reader)
    if last is None:
        if reader.truncated_after is not None:
            raise get_first_step_cut_error(reader.path, "show")
        raise InputError("the trace has no summary; cannot tell where the run ends", source=reader.path)
    return last


def get_state_at(reader: TraceReader, step: int) -> dict:
    """R1215: the world state at the start of ``step``: agents (position, state, modules, target,
    schedule position) and objects (position, status), from the nearest keyframe plus events."""
    for state in iter_states(reader, [step]):
        return state
    raise InputError(f"no state at step {step} in the trace", source=reader.path)
