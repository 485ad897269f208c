"""Where a CCP run's time goes: each agent's steps split into seven parts (R1975-R1977).

Every agent of a finished CCP run spends each step 0 .. makespan - 1 in exactly one part:

- ``walk``: from its start cell to the first waypoint of its sweep (R403);
- ``search``: the rest of its sweep, until its search ends (T_j, R405);
- ``wait_coordination``: from T_j until the schedule is fixed (the coordination end, R702-R706);
- ``to_object``: moving toward its next object;
- ``wait_partners``: standing at that object until the last of its partners arrives (the start M_p);
- ``carry``: carrying it to its destination;
- ``idle``: after its last delivery (or, without a task, after the coordination end) until the makespan.

:func:`compute_breakdown` reads the parts from the finished engine's state (the schedule every
replica executed, the search ends, the coordination end); :class:`BreakdownSink` reads them from
the event stream alone (the motion module's transitions, R1102), and the two agree (tested).

>>> from ostlab.spec.scenario import generate_scenario
>>> from ostlab.spec.world import Area
>>> from ostlab.refimpl.fast.engine import run_scenario_fast
>>> s = generate_scenario(agents=2, objects=2, seed=3, nmax=2, area=Area(20, 10))
>>> b = compute_breakdown(s, run_scenario_fast(s))
>>> [sum(a.values()) for a in b["agents"]] == [b["makespan"]] * 2
True
"""

from __future__ import annotations

from ..spec.scenario import Scenario
from ..spec.world import get_distance

__all__ = ["PARTS", "compute_breakdown", "BreakdownSink", "sum_parts"]

#: R1975: the parts of an agent's time, in the order they happen.
PARTS = ("walk", "search", "wait_coordination", "to_object", "wait_partners", "carry", "idle")

#: R1976: the motion module's states (R802) and the part a step spent in each counts toward.
_STATE_PART = {"SWEEPING": "search", "IDLE": "wait_coordination", "HELPING": "to_object",
               "WAITING": "wait_partners", "MOVING": "carry", "FINISH": "idle", "DECISION": "idle"}


def _first_leg(scenario: Scenario, j: int) -> int:
    path = scenario.sweep_paths[j]
    return get_distance(scenario.get_start(j), path[0], scenario.moves) if path else 0


def compute_breakdown(scenario: Scenario, run) -> dict | None:
    """R1975: each agent's seven parts of a finished CCP run (None when the run did not finish)."""
    s = run.summary
    if s.get("verdict") != "finished" or s.get("coordination_end") is None:
        return None
    makespan, coord_end = s["makespan"], s["coordination_end"]
    agents = run.engine.agents
    schedule = agents[0].mem.get("schedule") or []
    tasks: dict[int, list] = {j: [] for j in range(scenario.agents)}
    for key, who, start, finish in schedule:
        for j in who:
            tasks[j].append((start, finish, key))
    out = []
    for j in range(scenario.agents):
        t_j = s["agents"][j]["search_end"]
        walk = min(_first_leg(scenario, j), t_j)
        parts = dict.fromkeys(PARTS, 0)
        parts["walk"], parts["search"], parts["wait_coordination"] = walk, t_j - walk, coord_end - t_j
        t, pos = coord_end, _position_at_coordination(scenario, j)
        for start, finish, key in sorted(tasks[j]):
            go = get_distance(pos, (key[0], key[1]), scenario.moves)
            parts["to_object"] += go
            parts["wait_partners"] += start - (t + go)
            parts["carry"] += finish - start
            t, pos = finish, (key[2], key[3])
        parts["idle"] = makespan - t
        out.append(parts)
    return {"makespan": makespan, "coordination_end": coord_end, "agents": out}


def _position_at_coordination(scenario: Scenario, j: int):
    path = scenario.sweep_paths[j]
    return path[-1] if path else scenario.get_start(j)


def sum_parts(breakdown: dict) -> dict[str, int]:
    """R1977: the parts summed over the agents (their total is N times the makespan)."""
    return {p: sum(a[p] for a in breakdown["agents"]) for p in PARTS}


class BreakdownSink:
    """R1976: the parts from the event stream: the motion module's transitions of each agent."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.state = ["SWEEPING"] * scenario.agents
        self.since = [0] * scenario.agents
        self.parts = [dict.fromkeys(PARTS, 0) for _ in range(scenario.agents)]
        self.makespan = None

    def emit(self, topic: str, step: int, record: dict) -> None:
        if topic == "fsa" and record["module"] == "motion":
            j = record["agent"]
            self._close(j, step)
            self.state[j] = record["to"]
        elif topic == "summary":
            self.makespan = record["makespan"]

    def _close(self, j: int, step: int) -> None:
        self.parts[j][_STATE_PART[self.state[j]]] += step - self.since[j]
        self.since[j] = step

    def result(self) -> list[dict[str, int]]:
        """Each agent's parts, the sweep's first leg moved from ``search`` to ``walk``."""
        for j in range(self.scenario.agents):
            self._close(j, self.makespan)
            walk = min(_first_leg(self.scenario, j), self.parts[j]["search"])
            self.parts[j]["walk"] += walk
            self.parts[j]["search"] -= walk
        return self.parts
