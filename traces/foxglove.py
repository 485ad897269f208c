"""The Foxglove channels of a trace, derived from keyframes and events (spec/TRACE.md R1208).

``/foxglove/scene`` carries ``foxglove.SceneUpdate`` messages: at the first keyframe the area,
its subareas and one entity per object (a cube where it is and a flat marker at its
destination); at every keyframe one entity per agent; an object's entity again whenever its
position or status changed since it was last sent; and every ``FULL_REFRESH`` keyframes the
whole scene, so that a viewer that seeks sees everything again soon.  ``/foxglove/log``
carries ``foxglove.Log`` messages for object events, agent-level transitions, schedules and
the verdict.  Coordinates: cell ``(x, y)`` is the point ``(x, y, 0)`` in frame ``map``.
"""

from __future__ import annotations

from ..spec.events import TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SCHEDULE, TOPIC_SUMMARY
from ..spec.scenario import Scenario
from .format import STEP_NS

__all__ = ["FRAME_ID", "FULL_REFRESH", "STATE_COLORS", "SceneDeriver", "get_log_record", "get_timestamp"]

FRAME_ID = "map"
#: R1208 (Choice): every 50th keyframe repeats the whole scene (bounded size, seekable viewer).
FULL_REFRESH = 50

#: Agent colours by global state (RGBA); unknown states are grey.
STATE_COLORS = {
    "SEARCHING": (0.20, 0.45, 0.90, 1.0),
    "SELECTING": (0.55, 0.30, 0.85, 1.0),
    "DECISION": (0.95, 0.75, 0.10, 1.0),
    "HELPING": (0.10, 0.70, 0.70, 1.0),
    "WAITING": (0.95, 0.45, 0.10, 1.0),
    "MOVING": (0.85, 0.15, 0.15, 1.0),
    "FINISH": (0.35, 0.35, 0.35, 1.0),
    "OFFERING": (0.90, 0.35, 0.65, 1.0),
    "BACKOFF": (0.55, 0.35, 0.20, 1.0),
    "IDLE": (0.70, 0.78, 0.85, 1.0),
}
OBJECT_COLORS = {"waiting": (1.0, 0.6, 0.0, 1.0), "carried": (0.85, 0.1, 0.1, 1.0),
                 "delivered": (0.1, 0.65, 0.2, 1.0)}
GREY = (0.6, 0.6, 0.6, 1.0)
IDENTITY = {"x": 0, "y": 0, "z": 0, "w": 1}
LOG_INFO, LOG_WARNING = 2, 3


def get_timestamp(step: int) -> dict:
    """R1203: a step's log time as Foxglove's ``{sec, nsec}``."""
    ns = step * STEP_NS
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _color(c: tuple) -> dict:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _pose(x: float, y: float, z: float) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": IDENTITY}


def _cube(x: float, y: float, z: float, sx: float, sy: float, sz: float, color: tuple) -> dict:
    return {"pose": _pose(x, y, z), "size": {"x": sx, "y": sy, "z": sz}, "color": _color(color)}


def _text(x: float, y: float, z: float, text: str) -> dict:
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": 12, "scale_invariant": True,
            "color": _color((1, 1, 1, 1)), "text": text}


def _entity(step: int, eid: str, *, cubes=(), spheres=(), lines=(), texts=(), meta=()) -> dict:
    return {"timestamp": get_timestamp(step), "frame_id": FRAME_ID, "id": eid,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": k, "value": v} for k, v in meta],
            "arrows": [], "cubes": list(cubes), "spheres": list(spheres), "cylinders": [],
            "lines": list(lines), "triangles": [], "texts": list(texts), "models": []}


class SceneDeriver:
    """R1208: turns keyframes into ``foxglove.SceneUpdate`` messages, sending only what changed."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.keyframes = 0
        self.sent: dict[int, tuple] = {}  # object id -> (position, status) last sent
        self.need = {o.id: o.agents_needed for o in scenario.objects}
        self.dest = {o.id: o.destination for o in scenario.objects}

    def _area(self, step: int) -> dict:
        s = self.scenario
        w, h = s.area.width, s.area.height
        pts = []
        for r in [s.area.rect] + list(s.subareas):
            x0, y0, x1, y1 = r.x0 - 0.5, r.y0 - 0.5, r.x1 + 0.5, r.y1 + 0.5
            corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            for k in range(4):
                (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
                pts += [{"x": ax, "y": ay, "z": 0}, {"x": bx, "y": by, "z": 0}]
        line = {"type": 2, "pose": _pose(0, 0, 0), "thickness": 1.5, "scale_invariant": True, "points": pts,
                "color": _color(GREY), "colors": [], "indices": []}
        base = _cube(s.base[0], s.base[1], 0, 4, 4, 0.2, (0.2, 0.2, 0.2, 1.0))
        return _entity(step, "area", lines=[line], cubes=[base], meta=[("size", f"{w}x{h}")])

    def _object(self, step: int, o: dict) -> dict:
        x, y = o["position"]
        n = self.need.get(o["id"], 1)
        cubes = [_cube(x, y, n / 2, 3, 3, n, OBJECT_COLORS.get(o["status"], GREY))]
        if o["status"] != "delivered" and o["id"] in self.dest:
            dx, dy = self.dest[o["id"]]
            cubes.append(_cube(dx, dy, 0.05, 3, 3, 0.1, GREY))
        return _entity(step, f"object/{o['id']}", cubes=cubes,
                       meta=[("status", o["status"]), ("agents_needed", str(n))])

    def _agent(self, step: int, a: dict) -> dict:
        x, y = a["position"]
        sphere = _cube(x, y, 1.5, 3, 3, 3, STATE_COLORS.get(a["state"], GREY))
        label = f"{a['id']} {a['state']}"
        return _entity(step, f"agent/{a['id']}", spheres=[sphere], texts=[_text(x, y, 4, label)],
                       meta=[("state", a["state"]), ("target", str(a.get("target")))])

    def process_keyframe(self, record: dict) -> dict:
        """R1208: the scene update for one keyframe."""
        step = record["step"]
        full = self.keyframes % FULL_REFRESH == 0
        self.keyframes += 1
        entities = [self._area(step)] if full else []
        for o in record["objects"]:
            now = (tuple(o["position"]), o["status"])
            if full or self.sent.get(o["id"]) != now:
                self.sent[o["id"]] = now
                entities.append(self._object(step, o))
        entities.extend(self._agent(step, a) for a in record["agents"])
        return {"deletions": [], "entities": entities}


def get_log_record(topic: str, step: int, record: dict) -> dict | None:
    """R1208: the ``foxglove.Log`` message an event gives, or None for events not logged."""
    if topic == TOPIC_OBJECT:
        who = ",".join(str(a) for a in record["agents"])
        text = f"object {record['object']} {record['event']} by agent(s) {who} at {tuple(record['position'])}"
        level = LOG_INFO
    elif topic == TOPIC_FSA and record["module"] == "agent":
        text = f"agent {record['agent']}: {record['from']} --{record['event']}--> {record['to']}"
        level = LOG_INFO
    elif topic == TOPIC_SCHEDULE:
        mine = sum(1 for x in record["schedule"] if record["agent"] in x["agents"])
        text = (f"agent {record['agent']} adopted its schedule: {len(record['schedule'])} objects, "
                f"{mine} its own, makespan {record['makespan']}")
        level = LOG_INFO
    elif topic == "fault":
        detail = ", ".join(f"{k} {v}" for k, v in sorted(record.items()) if k not in ("step", "fault"))
        text = f"fault {record.get('fault')}: {detail}"
        level = LOG_WARNING
    elif topic == TOPIC_SUMMARY:
        text = f"run ended: {record['verdict']}, makespan {record.get('makespan')}, steps {record.get('steps')}"
        level = LOG_INFO if record["verdict"] == "finished" else LOG_WARNING
    else:
        return None
    return {"timestamp": get_timestamp(step), "level": level, "message": text, "name": "ostlab",
            "file": topic, "line": 0}


def is_scene_topic(topic: str) -> bool:
    """Whether events of ``topic`` feed the scene channel."""
    return topic == TOPIC_KEYFRAME
