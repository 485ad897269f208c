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
from typing import Iterator

from ..spec.errors import InputError
from ..spec.events import TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SUMMARY
from ..spec.machines import PROTOCOLS, compute_global_state
from ..spec.scenario import parse_scenario
from ..spec.world import compute_step_toward
from .reader import TraceReader

__all__ = ["get_state_at", "iter_states", "process_step_events", "process_move_phase"]


class _Context:
    """What reconstruction needs besides the state: the protocol's tables, paths and objects."""

    def __init__(self, reader: TraceReader):
        name = reader.run_config.get("protocol") or (reader.run_config.get("options") or {}).get("protocol")
        if name not in PROTOCOLS:
            raise InputError(f"protocol {name!r:.40} is unknown to this ostlab; cannot reconstruct states",
                             source=reader.path, field="run_config.protocol")
        self.protocol = PROTOCOLS[name]
        self.motion = self.protocol.module("motion")
        self.scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
        self.paths = self.scenario.sweep_paths
        self.objects = {o.id: o for o in self.scenario.objects}
        faults = (reader.run_config.get("options") or {}).get("faults") or {}
        self.crash_at = {c["agent"]: c["step"] for c in faults.get("crash") or []
                         if isinstance(c, dict) and isinstance(c.get("agent"), int) and isinstance(c.get("step"), int)}

    def process_keyframe_crashes(self, state: dict) -> None:
        """R1215: at a keyframe, the agents whose scheduled crash step has come are down (R2014)."""
        objects = {o["id"]: o for o in state["objects"]}
        for a in state["agents"]:
            crash = self.crash_at.get(a["id"])
            if not a.get("_down") and crash is not None and crash < state["step"]:  # its crash event is past
                _process_crash(state, a, objects)


def process_step_events(state: dict, events: list[tuple[str, dict]], ctx: _Context) -> None:
    """R1215: apply one step's fsa and object events to ``state`` (module states, targets, objects)."""
    agents = {a["id"]: a for a in state["agents"]}
    objects = {o["id"]: o for o in state["objects"]}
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
    for a in state["agents"]:
        m = a["modules"]
        a["state"] = compute_global_state(ctx.protocol, m["search"], m["comm"], m["motion"])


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
    objects = {o["id"]: o for o in state["objects"]}
    for a in state["agents"]:
        activity = ctx.motion.activity(a["modules"]["motion"])
        pos = tuple(a["position"])
        if activity is None or _is_still(state, a):
            continue
        if activity == "sweep":
            path = ctx.paths[a["id"]]
            w = a.get("waypoint", 0)
            if w < len(path):
                pos = compute_step_toward(pos, path[w], ctx.scenario.moves)
                while w < len(path) and pos == path[w]:
                    w += 1
                a["waypoint"] = w
        elif activity == "return_to_sweep":
            if a.get("_resume") is None:
                raise _MissingHistory(f"agent {a['id']} returns to its sweep at step {state['step']} but where "
                                      "it left it is unknown")
            pos = compute_step_toward(pos, tuple(a["_resume"]), ctx.scenario.moves)
        elif activity in ("go_to_object", "carry"):
            obj = ctx.objects.get(a.get("target"))
            if obj is None:
                raise InputError(f"agent {a['id']} performs {activity} without a known target at step "
                                 f"{state['step']}; the trace cannot be reconstructed")
            goal = obj.location if activity == "go_to_object" else obj.destination
            pos = compute_step_toward(pos, goal, ctx.scenario.moves)
            if activity == "carry" and obj.id in objects and objects[obj.id]["status"] != "delivered":
                objects[obj.id]["position"] = list(pos)
        else:
            raise InputError(f"activity {activity!r} has no kinematics rule; cannot reconstruct step "
                             f"{state['step']}")
        a["position"] = list(pos)


#: R1215: the agent fields a reconstructed state has (others in keyframes are protocol-private).
AGENT_FIELDS = ("id", "position", "state", "modules", "target", "task_index", "waypoint")


def get_view(state: dict) -> dict:
    """R1215: the reconstructed state as reported: the keyframe's shape, agents with AGENT_FIELDS only."""
    return {"step": state["step"],
            "agents": [{k: copy.deepcopy(a[k]) for k in AGENT_FIELDS if k in a} for a in state["agents"]],
            "objects": copy.deepcopy(state["objects"])}


def _needs_history(state: dict, ctx: "_Context") -> bool:
    """Whether some agent's activity needs memory a keyframe does not hold (a suspended sweep)."""
    return any(ctx.motion.activity(a["modules"]["motion"]) == "return_to_sweep" and a.get("_resume") is None
               for a in state["agents"])


def iter_states(reader: TraceReader, steps: list[int]) -> Iterator[dict]:
    """R1215: the states at the given steps (ascending), one streaming pass from the nearest keyframe."""
    steps = sorted(set(steps))
    done = 0
    try:
        for state in _iter_states(reader, steps, from_zero=False):
            done += 1
            yield state
    except _Restart:
        for k, state in enumerate(_iter_states(reader, steps, from_zero=True)):
            if k >= done:
                yield state


class _Restart(Exception):
    """Internal: the chosen keyframe lacks history; start again from step 0."""


class _MissingHistory(InputError):
    """An activity needs memory that neither the keyframe nor the events since hold."""


def _iter_states(reader: TraceReader, steps: list[int], from_zero: bool) -> Iterator[dict]:
    if not steps:
        return
    ctx = _Context(reader)
    interval = reader.keyframe_interval or 0
    first = steps[0]
    start = (first // interval) * interval if interval > 0 else 0
    last = _get_last_step(reader)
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
            try:
                process_move_phase(state, ctx)
            except _MissingHistory:
                if from_zero or start == 0:
                    raise
                raise _Restart() from None
            state["step"] += 1
            while target is not None and state["step"] == target:
                yield get_view(state)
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
            state = copy.deepcopy(rec)
            for a in state["agents"]:
                a["_resume"], a["_down"] = kept.get(a["id"], (None, None))
            if dropped:
                state["_dropped"] = dropped
            ctx.process_keyframe_crashes(state)
            if _needs_history(state, ctx):
                raise _Restart()
            pending, current = [], step
            while target is not None and state["step"] == target:
                yield get_view(state)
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
    if target is not None and target <= end:
        yield from advance_to(target)
    if target is not None:
        raise InputError(f"step {target} is beyond the readable part of the trace", source=reader.path)


def _get_last_step(reader: TraceReader) -> int | None:
    """The last step whose state is defined: the summary's step count, or the truncation point."""
    summary = reader.summary
    if summary is not None and isinstance(summary.get("steps"), int):
        return summary["steps"]
    if reader.truncated_after is not None:
        return reader.truncated_after + 1 if reader.truncated_after >= 0 else None
    return None


def get_state_at(reader: TraceReader, step: int) -> dict:
    """R1215: the world state at the start of ``step``: agents (position, state, modules, target,
    schedule position) and objects (position, status), from the nearest keyframe plus events."""
    for state in iter_states(reader, [step]):
        return state
    raise InputError(f"no state at step {step} in the trace", source=reader.path)
