"""The Foxglove derivation's kinematics and layout (spec/TRACE.md R1261, R1265)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces.format import AGENTS_TOPIC, LOG_TOPIC, PROGRESS_TOPIC, SCENE_TOPICS
from ostlab.traces.state import _Context, process_move_phase, process_move_phases

ROOT = Path(__file__).resolve().parent.parent
SCEN = generate_scenario(3, 4, 5, area=Area(30, 12))
CTX = _Context(run_config={"protocol": "ccp"}, scenario_json=scenario_to_json(SCEN))


def _state(kind: str) -> dict:
    """Agents sweeping from their starts, or going to / carrying object 0."""
    o = SCEN.objects[0]
    agents = []
    for j, path in enumerate(SCEN.sweep_paths):
        a = {"id": j, "position": list(path[0]), "state": "SEARCHING", "target": None, "task_index": 0,
             "waypoint": 0, "modules": {"search": "SEARCHING", "comm": "ANNOUNCING", "motion": "SWEEPING"}}
        if kind == "go":
            a["modules"]["motion"], a["target"] = "HELPING", o.id
        elif kind == "carry":
            a["modules"]["motion"], a["target"], a["position"] = "MOVING", o.id, list(o.location)
        agents.append(a)
    objects = [{"id": x.id, "position": list(x.location), "status": "carried" if kind == "carry" and x.id == o.id
                else "waiting"} for x in SCEN.objects]
    return {"step": 0, "agents": agents, "objects": objects}


def _naive_many(state, n):
    for _ in range(n):
        process_move_phase(state, CTX)


@given(st.sampled_from(["sweep", "go", "carry"]), st.integers(min_value=0, max_value=400))
def test_R1261_many_move_phases_at_once_equal_one_at_a_time(kind, n):
    """R1261: n move phases in one go give exactly the state of n single move phases (R1215)."""
    a, b = _state(kind), _state(kind)
    process_move_phases(a, CTX, n)
    _naive_many(b, n)
    assert a == b


def test_R1261_negative_control_a_sweep_that_skips_waypoints_is_caught():
    """R1261 negative control: jumping straight to the n-th waypoint differs from walking there."""
    a, b = _state("sweep"), _state("sweep")
    _naive_many(a, 57)
    for ag in b["agents"]:
        path = SCEN.sweep_paths[ag["id"]]
        ag["position"] = list(path[min(len(path) - 1, 3)])
    assert a != b


def test_R1265_the_layout_file_shows_map_log_and_delivered_plot():
    """R1265: docs/foxglove-layout.json is valid JSON naming a 3D panel on our scene topics, a log panel on
    /foxglove/log and a plot of /ostlab/progress.delivered."""
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    configs = layout["configById"]
    kinds = {k.split("!")[0] for k in configs}
    assert {"3D", "RosOut", "Plot"} <= kinds
    three = next(v for k, v in configs.items() if k.startswith("3D!"))
    assert {t for t, c in three["topics"].items() if c.get("visible")} == set(SCENE_TOPICS)
    assert three["followTf"] == "map"
    log = next(v for k, v in configs.items() if k.startswith("RosOut!"))
    assert log["topicToRender"] == LOG_TOPIC
    plot = next(v for k, v in configs.items() if k.startswith("Plot!"))
    assert any(p["value"] == f"{PROGRESS_TOPIC}.delivered" for p in plot["paths"])
    assert AGENTS_TOPIC in SCENE_TOPICS

    def panels(node):
        if isinstance(node, str):
            return {node}
        return panels(node["first"]) | panels(node["second"])

    assert panels(layout["layout"]) == set(configs)
