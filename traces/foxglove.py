"""The Foxglove channels of a trace, derived from its events as they are written (spec/TRACE.md R1208, R1260-R1266).

Foxglove shows, after a seek, the latest message of each topic before the new time.  So each
scene topic's every message is its whole picture (R1260): ``/foxglove/area`` the area, its
subareas and the base; ``/foxglove/objects`` every object; ``/foxglove/agents`` every agent.  The
deriver keeps the world state live as events arrive (the kinematics of R1215, steps without events
in one go) and sends a topic's picture whenever something it shows changed: discrete changes at
once, motion at most every ``MOTION_STRIDE`` steps (R1261), and all three at every keyframe.
``/foxglove/log`` carries ``foxglove.Log`` messages for object events, agent-level transitions,
schedules, faults and the verdict; ``/ostlab/progress`` the object counts, for a plot (R1263).
Coordinates: cell ``(x, y)`` is the point ``(x, y, 0)`` in frame ``map``.
"""

from __future__ import annotations

import operator
import re

import orjson

from ..spec.events import TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SCHEDULE, TOPIC_SUMMARY
from ..spec.scenario import Scenario
from .format import AGENTS_TOPIC, AREA_TOPIC, OBJECTS_TOPIC, PROGRESS_TOPIC, STEP_NS

__all__ = ["FRAME_ID", "MOTION_STRIDE", "STATE_COLORS", "SceneDeriver", "get_log_record", "get_timestamp"]

FRAME_ID = "map"
#: R1261 (Choice): while only motion changes, a scene picture at most every this many steps.
MOTION_STRIDE = 10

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
CRASHED = (0.05, 0.05, 0.05, 1.0)
IDENTITY = {"x": 0, "y": 0, "z": 0, "w": 1}
LOG_INFO, LOG_WARNING = 2, 3


def get_timestamp(step: int) -> dict:
    """R1203: a step's log time as Foxglove's ``{sec, nsec}``."""
    ns = step * STEP_NS
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


_COLORS: dict[tuple, dict] = {}


def _color(c: tuple) -> dict:
    """A Foxglove colour (shared dicts: messages are only serialized, never changed)."""
    d = _COLORS.get(c)
    if d is None:
        d = _COLORS[c] = {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}
    return d


def _pose(x: float, y: float, z: float) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": IDENTITY}


_SIZES: dict[tuple, dict] = {}


def _cube(x: float, y: float, z: float, sx: float, sy: float, sz: float, color: tuple) -> dict:
    size = _SIZES.get((sx, sy, sz))
    if size is None:
        size = _SIZES[(sx, sy, sz)] = {"x": sx, "y": sy, "z": sz}
    return {"pose": {"position": {"x": x, "y": y, "z": z}, "orientation": IDENTITY}, "size": size,
            "color": _color(color)}


def _text(x: float, y: float, z: float, text: str) -> dict:
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": 12, "scale_invariant": True,
            "color": _color((1, 1, 1, 1)), "text": text}


_EMPTY: list = []
_LIFETIME = {"sec": 0, "nsec": 0}


def _entity(step: int, eid: str, *, cubes=_EMPTY, spheres=_EMPTY, lines=_EMPTY, texts=_EMPTY, meta=(),
            timestamp: dict | None = None) -> dict:
    return {"timestamp": timestamp or get_timestamp(step), "frame_id": FRAME_ID, "id": eid,
            "lifetime": _LIFETIME, "frame_locked": False,
            "metadata": [{"key": k, "value": v} for k, v in meta],
            "arrows": _EMPTY, "cubes": cubes, "spheres": spheres, "cylinders": _EMPTY,
            "lines": lines, "triangles": _EMPTY, "texts": texts, "models": _EMPTY}


def _object_entity(step: int, ident, position, status: str, n: int, dest, ts: dict | None) -> dict:
    """R1260: an object's entity: a cube of height n coloured by status and, when ``dest`` is given
    (a waiting or carried object), a flat grey cube at its destination."""
    x, y = position
    cubes = [_cube(x, y, n / 2, 3, 3, n, OBJECT_COLORS.get(status, GREY))]
    if dest is not None:
        dx, dy = dest
        cubes.append(_cube(dx, dy, 0.05, 3, 3, 0.1, GREY))
    return _entity(step, f"object/{ident}", cubes=cubes, timestamp=ts,
                   meta=[("status", status), ("agents_needed", str(n))])


def _deletion(step: int) -> dict:
    """R1260: a message replaces its topic's whole picture: delete every entity of the topic first."""
    return {"timestamp": get_timestamp(step), "type": 1, "id": ""}


_SORTED = orjson.OPT_SORT_KEYS


class _Template:
    """R1222: an entity's canonical JSON with slots, filled by bytes formatting.

    ``build(*slots)`` is called once with a marker string per slot; the encoding is cut at the
    markers: a marker standing alone as a JSON value becomes a number slot, one inside a string
    becomes part of that string.  ``fill(values)`` gives, for values the callers pass (ints, or
    bytes needing no JSON escape), exactly the bytes ``orjson.dumps(build(*values), option=_SORTED)``
    would (tests/test_writer_speed.py compares them).
    """

    __slots__ = ("fmt", "pick")

    def __init__(self, build, kinds: str):
        marks = [f"zq{k}qz" for k in range(len(kinds))]
        data = orjson.dumps(build(*marks), option=_SORTED)
        rx = re.compile(b"|".join(b'"%s"|%s' % (m.encode(), m.encode()) for m in marks))
        found = rx.findall(data)
        parts, order = rx.split(data), [int(m.strip(b'"')[2:-2]) for m in found]
        pieces = []
        for part, m, k in zip(parts, found, order):
            slot = b"%d" if kinds[k] == "d" else b'"%s"' if m.startswith(b'"') else b"%s"
            pieces += [part.replace(b"%", b"%%"), slot]
        self.fmt = b"".join(pieces) + parts[-1].replace(b"%", b"%%")
        self.pick = operator.itemgetter(*order) if len(order) > 1 else (lambda v, _k=order[0]: (v[_k],))

    def fill(self, values: tuple) -> bytes:
        return self.fmt % self.pick(values)


class SceneDeriver:
    """R1260-R1263: turns the event stream into whole-picture scene updates and progress counts.

    ``process(topic, step, record)`` returns the derived ``(channel topic, step, message)`` to write
    before the event itself; ``finish(step)`` those of the final state.
    """

    def __init__(self, scenario: Scenario, run_config: dict | None = None, scenario_json: dict | None = None):
        self.scenario = scenario
        self.need = {o.id: o.agents_needed for o in scenario.objects}
        self.dest = {o.id: o.destination for o in scenario.objects}
        self.ctx = None
        if run_config is not None and scenario_json is not None:
            from ..spec.errors import InputError
            from .state import _Context

            try:
                self.ctx = _Context(run_config=run_config, scenario_json=scenario_json)
            except InputError:
                self.ctx = None  # R1262: no live state: pictures at keyframes only
        self.state: dict | None = None
        self.at = -1  # the step whose start ``state`` is
        self.pending: list = []
        self.sent_agents = None
        self.sent_objects = None
        self.sent_counts = None
        # id -> (content key, entity bytes) of agents, carried objects and objects at rest: an unchanged
        # entity is reused (R1260: its timestamp is when its content last changed)
        self._agent_cache: dict = {}
        self._carried_cache: dict = {}
        self._object_cache: dict = {}
        self._agent_templates: dict = {}  # R1222: (state, crashed) -> _Template
        self._object_templates: dict = {}  # R1222: (status, agents needed, destination shown) -> _Template
        self._area_template: _Template | None = None
        self._object_events = 0  # object events applied to the live state (statuses change only there)
        self._keyframes = 0
        self._carried_at = None

    # -- entities --------------------------------------------------------------------------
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
        texts = [_text((r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, 0.5, f"subarea {j}") for j, r in enumerate(s.subareas)]
        return _entity(step, "area", lines=[line], cubes=[base], texts=texts, meta=[("size", f"{w}x{h}")])

    def _object(self, step: int, o: dict, ts: dict | None = None) -> dict:
        dest = self.dest.get(o["id"]) if o["status"] != "delivered" else None
        return _object_entity(step, o["id"], o["position"], o["status"], self.need.get(o["id"], 1), dest, ts)

    def _agent(self, step: int, a: dict, down: bool = False, ts: dict | None = None) -> dict:
        x, y = a["position"]
        state = "CRASHED" if down else a["state"]
        sphere = _cube(x, y, 1.5, 3, 3, 3, CRASHED if down else STATE_COLORS.get(a["state"], GREY))
        label = f"{a['id']} {state}"
        return _entity(step, f"agent/{a['id']}", spheres=[sphere], texts=[_text(x, y, 4, label)], timestamp=ts,
                       meta=[("state", state), ("target", "-" if a.get("target") is None else str(a["target"]))])

    def _agent_bytes(self, step: int, a: dict, down: bool, sec: int, nsec: int) -> bytes:
        """R1260: :meth:`_agent`'s canonical JSON, from a template per (state, crashed)."""
        ident, (x, y), target = a["id"], a["position"], a.get("target")
        if type(ident) is int and type(x) is int and type(y) is int and (target is None or type(target) is int):
            state = a["state"]
            t = self._agent_templates.get((state, down))
            if t is None:
                t = self._agent_templates[(state, down)] = _Template(lambda i, x, y, s, n, tg: self._agent(
                    step, {"id": i, "position": [x, y], "state": state, "target": tg}, down, {"sec": s, "nsec": n}),
                    "ddddds")
            return t.fmt % t.pick((ident, x, y, sec, nsec, b"-" if target is None else b"%d" % target))
        return orjson.dumps(self._agent(step, a, down, {"sec": sec, "nsec": nsec}), option=_SORTED)

    def _object_bytes(self, step: int, o: dict, sec: int, nsec: int) -> bytes:
        """R1260: :meth:`_object`'s canonical JSON, from a template per (status, agents needed, destination)."""
        ident, (x, y), status = o["id"], o["position"], o["status"]
        if type(ident) is int and type(x) is int and type(y) is int:
            n, dest = self.need.get(ident, 1), self.dest.get(ident)
            shown = status != "delivered" and dest is not None
            if not shown or (type(dest[0]) is int and type(dest[1]) is int):
                t = self._object_templates.get((status, n, shown))
                if t is None:
                    t = self._object_templates[(status, n, shown)] = _Template(
                        lambda i, x, y, s, ns, dx, dy: _object_entity(step, i, (x, y), status, n,
                                                                      (dx, dy) if shown else None,
                                                                      {"sec": s, "nsec": ns}), "ddddddd")
                return t.fill((ident, x, y, sec, nsec) + (tuple(dest) if shown else (0, 0)))
        return orjson.dumps(self._object(step, o, {"sec": sec, "nsec": nsec}), option=_SORTED)

    # -- whole pictures (R1260) ------------------------------------------------------------
    _HEAD = _Template(lambda s, n: {"deletions": [_deletion(0) | {"timestamp": {"sec": s, "nsec": n}}],
                                    "entities": "zq9qz"}, "dd")

    @classmethod
    def _picture(cls, topic: str, step: int, entities: list[bytes]) -> tuple:
        """R1260: a whole picture as canonical JSON bytes: delete all of the topic's entities, then these."""
        head = cls._HEAD.fill(divmod(step * STEP_NS, 1_000_000_000))
        return (topic, step, head.replace(b'"zq9qz"', b"[" + b",".join(entities) + b"]"))

    def _agents_update(self, step: int, state: dict, keys: tuple) -> tuple:
        """R1260: every agent, and every carried object (they move with their carriers); ``keys`` are
        :meth:`_agents_key`'s.  An entity is re-encoded only when its content changed (its timestamp
        is when it last changed)."""
        sec, nsec = divmod(step * STEP_NS, 1_000_000_000)
        out = []
        cache = self._agent_cache
        for a, key in zip(state["agents"], keys[0]):
            hit = cache.get(a["id"])
            if hit is None or hit[0] != key:
                hit = cache[a["id"]] = (key, self._agent_bytes(step, a, key[2], sec, nsec))
            out.append(hit[1])
        cache = self._carried_cache
        for o in self._carried():
            key = (tuple(o["position"]), o["status"])
            hit = cache.get(o["id"])
            if hit is None or hit[0] != key:
                hit = cache[o["id"]] = (key, self._object_bytes(step, o, sec, nsec))
            out.append(hit[1])
        return self._picture(AGENTS_TOPIC, step, out)

    def _carried(self) -> list:
        """The carried objects (recomputed only when an object's status may have changed)."""
        key = (self._keyframes, self._object_events)
        if self._carried_at is None or self._carried_at[0] != key:
            self._carried_at = (key, [o for o in self.state["objects"] if o["status"] == "carried"])
        return self._carried_at[1]

    def _objects_update(self, step: int, state: dict) -> tuple:
        """R1260: every object not being carried (waiting where it lies, delivered at its destination)."""
        sec, nsec = divmod(step * STEP_NS, 1_000_000_000)
        out = []
        cache = self._object_cache
        for o in state["objects"]:
            status = o["status"]
            if status != "carried":
                key = (tuple(o["position"]), status)
                hit = cache.get(o["id"])
                if hit is None or hit[0] != key:
                    hit = cache[o["id"]] = (key, self._object_bytes(step, o, sec, nsec))
                out.append(hit[1])
        return self._picture(OBJECTS_TOPIC, step, out)

    def _progress(self, step: int, state: dict) -> tuple:
        counts = {k: 0 for k in ("waiting", "carried", "delivered")}
        for o in state["objects"]:
            counts[o["status"]] = counts.get(o["status"], 0) + 1
        return (PROGRESS_TOPIC, step, dict(counts, timestamp=get_timestamp(step), step=step,
                                           objects=len(state["objects"])))

    def _agents_key(self, state: dict) -> tuple:
        """What ``/foxglove/agents`` shows: per agent (position, state, crashed, target), and where the
        carried objects are."""
        return (tuple([(tuple(a["position"]), a["state"], bool(a.get("_down")), a.get("target"))
                       for a in state["agents"]]),
                tuple([tuple(o["position"]) for o in self._carried()]))

    def _objects_key(self, state: dict) -> int:
        """Changes when some object's status may have changed (object or fault events applied, or a
        keyframe whose statuses differ from the live state's)."""
        return self._object_events

    def _area_bytes(self, step: int) -> bytes:
        """R1260: :meth:`_area`'s canonical JSON (the area never changes: a template of its timestamp)."""
        if self._area_template is None:
            def build(s, n):
                entity = self._area(0)
                entity["timestamp"] = {"sec": s, "nsec": n}
                return entity
            self._area_template = _Template(build, "dd")
        return self._area_template.fill(divmod(step * STEP_NS, 1_000_000_000))

    def _emit(self, step: int, full: bool = False, motion_only: bool = False, keys: tuple | None = None) -> list:
        """R1261: the pictures that changed since they were last sent (area and agents when ``full``);
        ``keys``: :meth:`_agents_key` of the state, when known."""
        out = []
        state = self.state
        if full:
            out.append(self._picture(AREA_TOPIC, step, [self._area_bytes(step)]))
        ak, ok = keys or self._agents_key(state), self._objects_key(state)
        if full or ak != self.sent_agents:
            out.append(self._agents_update(step, state, ak))
            self.sent_agents = ak
        if self.sent_objects is None or ok != self.sent_objects:
            out.append(self._objects_update(step, state))
            self.sent_objects = ok
        if not motion_only and (self.sent_counts is None or ok != self.sent_counts):
            out.append(self._progress(step, state))
            self.sent_counts = ok
        return out

    def _is_discrete_change(self, keys: tuple) -> bool:
        """R1261: whether a global state, a crash, a target or an object's status changed since the agents
        and objects were last sent (``keys``: :meth:`_agents_key` of the state)."""
        sent = self.sent_agents
        return (sent is None or [k[1:] for k in keys[0]] != [k[1:] for k in sent[0]]
                or self._objects_key(self.state) != self.sent_objects)

    # -- the live state (R1262) ------------------------------------------------------------
    def _advance(self, to: int, keyframe_next: bool) -> list:
        """Bring the live state from the start of step ``self.at`` to the start of step ``to``."""
        from ..spec.errors import InputError
        from .state import process_move_phase, process_move_phases, process_step_events

        out: list = []
        if self.state is None or self.ctx is None or to <= self.at:
            return out
        try:
            if any((t == TOPIC_OBJECT and r.get("event") in ("pickup", "delivered")) or t == "fault"
                   for t, r in self.pending):
                self._object_events += 1
            process_step_events(self.state, self.pending, self.ctx)
            self.pending = []
            process_move_phase(self.state, self.ctx)
            self.at += 1
            self.state["step"] = self.at
            keys = self._agents_key(self.state)
            if self._is_discrete_change(keys) and not (keyframe_next and self.at == to):
                out += self._emit(self.at, keys=keys)
            while self.at < to:
                nxt = min(to, (self.at // MOTION_STRIDE + 1) * MOTION_STRIDE)
                process_move_phases(self.state, self.ctx, nxt - self.at)
                self.at = nxt
                self.state["step"] = nxt
                if nxt % MOTION_STRIDE == 0 and not (keyframe_next and nxt == to):
                    out += self._emit(nxt, motion_only=True)
        except (InputError, KeyError, TypeError, ValueError, IndexError):
            self.ctx = None  # R1262: events this ostlab cannot reconstruct: pictures at keyframes only
        return out

    def process(self, topic: str, step: int, record: dict) -> list:
        """R1260-R1262: the derived messages to write before the event ``(topic, step, record)``."""
        out: list = []
        if topic == TOPIC_KEYFRAME:
            out += self._advance(step, keyframe_next=True)
            before = [o["status"] for o in self.state["objects"]] if self.state else None
            if before != [o["status"] for o in record["objects"]]:
                self._object_events += 1
            self._keyframes += 1
            kept = {a["id"]: (a.get("_resume"), a.get("_down")) for a in self.state["agents"]} if self.state else {}
            dropped = list(self.state.get("_dropped", [])) if self.state else []
            self.state = _copy_keyframe(record)
            for a in self.state["agents"]:
                a["_resume"], a["_down"] = kept.get(a["id"], (None, None))
            if dropped:
                self.state["_dropped"] = dropped
            if self.ctx is not None:
                self.ctx.process_keyframe_crashes(self.state)
            self.at, self.pending = step, []
            out += self._emit(step, full=True)
        elif self.state is not None:
            if step > self.at:
                out += self._advance(step, keyframe_next=False)
            if topic != TOPIC_SUMMARY:
                self.pending.append((topic, record))
        return out

    def finish(self, step: int) -> list:
        """R1262: the final state's pictures (the run's last step), once the summary is known."""
        if self.state is None:
            return []
        out = self._advance(step, keyframe_next=False) if step > self.at else []
        if self.ctx is not None and self.at == step:
            out += self._emit(step)
        return out


def _copy_keyframe(record: dict) -> dict:
    """R1262: the live state's own copy of a keyframe: the record, its agents, their modules and its
    objects are new dicts (traces/state.py rebinds positions and other fields, never changes a list in
    place); a keyframe of another shape is deep-copied."""
    try:
        agents = [dict(a, modules=dict(a["modules"])) for a in record["agents"]]
        state = dict(record, agents=agents, objects=[dict(o) for o in record["objects"]])
    except (KeyError, TypeError, ValueError, AttributeError):
        return orjson.loads(orjson.dumps(record))
    return state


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
