"""The data of ``ostlab view``: a trace as a compact, change-point encoding (spec/TRACE.md R1250-R1258).

A trace holds every event and a keyframe every K steps; the state at any step is the nearest
keyframe plus the events since and the move phase's kinematics (R1215).  The viewer must show
any step at once, in a browser, without re-implementing R1215: so this module reconstructs the
run once and writes down only what changes, when it changes:

* per agent, its position as *breakpoints* ``[step, x, y]`` where its velocity changes (between
  two breakpoints it moves by the same integer vector every step, so the position at any step is
  exact integer interpolation), and its other fields as change rows;
* per object, the same for its position and status (looked at only where it can change: at a
  keyframe, and after a step where it was carried or had an ``object`` event);
* every event of the trace as one row ``[step, channel, agent, record]`` (the log; the page makes
  each row's sentence and shows the record as JSON, SPEC.md R2316);
* each message's flight per recipient ``[first, last, from, to, kind]``: the steps at whose start it
  is sent but not yet delivered (R1253);
* the schedule chart's bars (R1256) and the run's summary.

Its size grows with the number of changes and events, not with steps x agents (R1251).
:func:`build_gantt_data` builds only the schedule chart's part, for ``ostlab replay --gantt`` (R2319).

>>> compute_breakpoints([(0, 0), (1, 1), (2, 2), (2, 3), (2, 4)])
[[0, 0, 0], [2, 2, 2], [4, 2, 4]]
>>> get_position_at([[0, 0, 0], [2, 2, 2], [4, 2, 4]], 3)
[2, 3]
"""

from __future__ import annotations

import json
from typing import Any

import orjson

from ..spec.errors import InputError
from ..spec.events import TOPIC_KEYFRAME, TOPIC_SUMMARY, TOPICS
from ..spec.scenario import parse_scenario
from .reader import TraceReader
from .state import AGENT_FIELDS, get_last_step, iter_states

__all__ = ["VIEW_FORMAT", "GANTT_KINDS", "build_view_data", "build_gantt_data", "get_log_record", "compute_breakpoints",
           "get_position_at", "get_world_at", "compute_gantt_bars", "compute_differing_events", "get_last_step",
           "compute_view_page", "get_template", "KIND_COLORS"]

#: R1250: the format tag of the embedded data.
VIEW_FORMAT = "ostlab-view/2"
#: R1256: the kinds of schedule-chart bars, by the motion state (or crash) that makes them.
GANTT_KINDS = ("search", "travel", "wait", "carry", "return", "down")
_MOTION_KIND = {"SWEEPING": "search", "HELPING": "travel", "WAITING": "wait", "MOVING": "carry",
                "RETURNING": "return"}


def compute_breakpoints(positions: list[tuple[int, int]], start: int = 0) -> list[list[int]]:
    """R1251: the steps where the per-step displacement changes, with the position there (and the last)."""
    out: list[list[int]] = []
    prev_v = None
    n = len(positions)
    for k, (x, y) in enumerate(positions):
        if k == 0:
            out.append([start, x, y])
            continue
        px, py = positions[k - 1]
        v = (x - px, y - py)
        if prev_v is not None and v != prev_v:
            out.append([start + k - 1, px, py])
        prev_v = v
    if n > 1:
        x, y = positions[-1]
        out.append([start + n - 1, x, y])
    return out


class _Breakpoints:
    """R1251: :func:`compute_breakpoints` streamed, one position at a time (bounded memory).

    A position may be given for some steps only: the steps skipped between two given ones are
    taken to hold the earlier position (the caller knows the thing stood still), and
    :meth:`finish` holds the last position through the last step.
    """

    __slots__ = ("points", "last", "v", "step")

    def __init__(self):
        self.points: list[list[int]] = []
        self.last = None
        self.v = None
        self.step = -1

    def add(self, step: int, pos) -> None:
        if self.last is not None and step > self.step + 1:  # still from self.step through step - 1
            self._push(self.step + 1, self.last)
            self.step = step - 1
        self._push(step, pos)

    def _push(self, step: int, pos) -> None:
        x, y = pos
        if self.last is None:
            self.points.append([step, x, y])
        else:
            v = (x - self.last[0], y - self.last[1])
            if self.v is not None and v != self.v:
                self.points.append([self.step, self.last[0], self.last[1]])
            self.v = v
        self.last, self.step = (x, y), step

    def finish(self, last: int | None = None) -> list[list[int]]:
        if last is not None and self.last is not None and last > self.step:
            self.add(last, self.last)
        if self.last is not None and self.points[-1][0] != self.step:
            self.points.append([self.step, self.last[0], self.last[1]])
        return self.points


def get_position_at(points: list[list[int]], step: int) -> list[int]:
    """R1251: the position at ``step`` from breakpoints: exact integer interpolation between two."""
    lo = 0
    for i, p in enumerate(points):
        if p[0] <= step:
            lo = i
        else:
            break
    s, x, y = points[lo]
    if lo + 1 >= len(points) or step == s:
        return [x, y]
    s1, x1, y1 = points[lo + 1]
    return [x + (x1 - x) // (s1 - s) * (step - s), y + (y1 - y) // (s1 - s) * (step - s)]


def _row_at(rows: list[list], step: int) -> list:
    lo, hi = 0, len(rows) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if rows[mid][0] <= step:
            lo = mid
        else:
            hi = mid - 1
    return rows[lo]


def get_world_at(data: dict, step: int) -> dict:
    """R1251, R2302: the world at ``step`` decoded from the viewer's data (what the page computes),
    in the shape of ``ostlab replay --at STEP --json``."""
    s = min(step, data["last"])
    agents = []
    for a in data["agents"]:
        r = _row_at(a["rows"], s)
        out = {"id": a["id"], "position": get_position_at(a["points"], s), "state": data["states"][r[1]],
               "modules": {"search": data["modules"][r[2]], "comm": data["modules"][r[3]],
                           "motion": data["modules"][r[4]]}}
        for name, value in (("target", r[5]), ("task_index", r[6]), ("waypoint", r[7])):
            if name in data["agent_fields"]:
                out[name] = value
        agents.append(out)
    objects = [{"id": o["id"], "position": get_position_at(o["points"], s), "status": _row_at(o["rows"], s)[1]}
               for o in data["objects"]]
    return {"step": s, "agents": agents, "objects": objects}


def _agent_of(rec: Any) -> int:
    if isinstance(rec, dict):
        for k in ("agent", "from"):
            if isinstance(rec.get(k), int):
                return rec[k]
    return -1


def get_log_record(topic: str, rec: Any) -> Any:
    """R1252: the record a log row holds: the event's record without ``step``; a keyframe's counts."""
    if topic == TOPIC_KEYFRAME:
        return {"agents": len(rec.get("agents") or ()), "objects": len(rec.get("objects") or ())}
    return {k: v for k, v in rec.items() if k != "step"} if isinstance(rec, dict) else rec


def compute_gantt_bars(tracks: list[dict], last: int, motions: list[str]) -> list[list]:
    """R1256: per agent, maximal runs of one bar kind (and one target) as ``[agent, start, end, kind, object]``.

    The kind is the motion state's (SWEEPING search, HELPING travel, WAITING wait, MOVING carry,
    RETURNING return) or ``down`` once the agent has crashed; other states make no bar.  ``end``
    is exclusive (the bar covers steps start .. end-1).
    """
    bars: list[list] = []
    for agent, tr in enumerate(tracks):
        rows = tr["rows"]
        for i, row in enumerate(rows):
            start = row[0]
            end = rows[i + 1][0] if i + 1 < len(rows) else last
            motion, target, down = motions[row[4]], row[5], row[8]
            kind = "down" if down else _MOTION_KIND.get(motion)
            if kind is None or end <= start:
                continue
            obj = target if kind in ("travel", "wait", "carry") else None
            prev = bars[-1] if bars else None
            if prev and prev[0] == agent and prev[2] == start and prev[3] == GANTT_KINDS.index(kind) and prev[4] == obj:
                prev[2] = end
            else:
                bars.append([agent, start, end, GANTT_KINDS.index(kind), obj])
    return bars


class _Table(list):
    """R1251: a table of names (global states, module states); a name's index is its first appearance."""

    def __init__(self):
        super().__init__()
        self._index: dict = {}

    def index_of(self, value) -> int:
        i = self._index.get(value)
        if i is None:
            i = self._index[value] = len(self)
            self.append(value)
        return i


def _get_global_states(protocol, seen: list[str]) -> list[str]:
    """R2303: the legend's states: the protocol's global states (and any other state the run shows)."""
    from ..spec.machines import PROTOCOLS

    proto = PROTOCOLS.get(protocol)
    names = list(proto.global_machine.states) if proto is not None else []
    return names + [s for s in seen if s not in names]


class _Tracks:
    """R1251: the change rows of every agent (and, when asked, breakpoints and object rows), fed the
    reconstructed state at ascending steps.

    Agents are looked at in every state given.  An object is looked at only where it can have
    changed (R1215): in a state that is a new keyframe's, and at the steps after one where it was
    carried or had an ``object`` event; between, it stands still with its status (``_Breakpoints``
    holds its position over the steps skipped).
    """

    def __init__(self, *, positions: bool, object_steps: dict[int, list[int]] | None):
        self.positions = positions
        self.object_steps = object_steps  # step -> ids of the objects with an event then; None: no objects
        self.states, self.modules = _Table(), _Table()
        self.agent_pos: dict[int, _Breakpoints] = {}
        self.agent_rows: dict[int, list] = {}
        self.agent_key: dict[int, tuple] = {}
        self.object_pos: dict[int, _Breakpoints] = {}
        self.object_rows: dict[int, list] = {}
        self.carried: set[int] = set()
        self.objects_list = None
        self.objects_index: dict = {}

    def add(self, state: dict) -> None:
        k = state["step"]
        states, modules = self.states, self.modules
        for a in state["agents"]:
            aid = a["id"]
            if self.positions:
                bp = self.agent_pos.get(aid)
                if bp is None:
                    bp = self.agent_pos[aid] = _Breakpoints()
                bp.add(k, a["position"])
            m = a["modules"]
            key = (a["state"], m["search"], m["comm"], m["motion"], a.get("target"), a.get("task_index", -1),
                   a.get("waypoint", -1), 1 if a.get("_down") else 0)
            if self.agent_key.get(aid) != key:
                self.agent_key[aid] = key
                self.agent_rows.setdefault(aid, []).append(
                    [k, states.index_of(key[0]), modules.index_of(key[1]), modules.index_of(key[2]),
                     modules.index_of(key[3]), key[4], key[5], key[6], key[7]])
        if self.object_steps is not None:
            self._add_objects(state, k)

    def _add_objects(self, state: dict, k: int) -> None:
        objs = state["objects"]
        if objs is not self.objects_list:  # a keyframe (or the first state): every object
            self.objects_list = objs
            self.objects_index = {o["id"]: o for o in objs}
            look = objs
        else:
            index = self.objects_index
            ids = set(self.carried)
            ids.update(self.object_steps.get(k - 1, ()))
            look = [index[i] for i in sorted(ids) if i in index]
        carried = self.carried
        for o in look:
            oid = o["id"]
            bp = self.object_pos.get(oid)
            if bp is None:
                bp = self.object_pos[oid] = _Breakpoints()
            bp.add(k, o["position"])
            rows = self.object_rows.setdefault(oid, [])
            if not rows or rows[-1][1] != o["status"]:
                rows.append([k, o["status"]])
            if o["status"] == "carried":
                carried.add(oid)
            else:
                carried.discard(oid)

    def get_agents(self, last: int) -> list[dict]:
        if self.positions:
            return [{"id": i, "points": self.agent_pos[i].finish(last), "rows": self.agent_rows[i]}
                    for i in sorted(self.agent_rows)]
        return [{"id": i, "rows": self.agent_rows[i]} for i in sorted(self.agent_rows)]

    def get_objects(self, last: int) -> list[dict]:
        return [{"id": i, "points": self.object_pos[i].finish(last), "rows": self.object_rows[i]}
                for i in sorted(self.object_pos)]


def _get_agent_fields(reader: TraceReader) -> list[str]:
    """R1251: the agent fields the trace's keyframes have (besides id, position, state, modules)."""
    fields = [f for f in AGENT_FIELDS if f not in ("id", "position", "state", "modules")]
    first = next(reader.events((TOPIC_KEYFRAME,)), None)
    present = set(first[2]["agents"][0]) if first and first[2]["agents"] else set(AGENT_FIELDS)
    return [f for f in fields if f in present]


def _get_planned(schedules: dict[int, dict]) -> dict[str, list]:
    """R1256: per agent, the tasks ``[object, start, finish]`` of its last adopted schedule that include it."""
    return {str(a): [[x["object"], x["start"], x["finish"]] for x in rec["schedule"] if a in x["agents"]]
            for a, rec in sorted(schedules.items())}


class _Decoded:
    """A trace reader whose events were already read, decoded and checked: :meth:`events` yields them again
    (the same records, in log order, from ``from_step`` on) and every other attribute is the reader's."""

    def __init__(self, reader: TraceReader, decoded: list[tuple[str, int, dict]]):
        self._reader, self._decoded = reader, decoded

    def __getattr__(self, name: str) -> Any:
        return getattr(self._reader, name)

    def events(self, topics: tuple[str, ...] | None = None, *, from_step: int = 0):
        wanted = None if topics is None else frozenset(topics)
        for event in self._decoded:
            if event[1] >= from_step and (wanted is None or event[0] in wanted):
                yield event


def build_view_data(reader: TraceReader, *, progress=None, with_raw: bool = False) -> dict:
    """R1250-R1256: the viewer's data for one trace (reconstructed once, encoded by change points).

    ``progress(n)`` is told of every step reconstructed; ``with_raw`` keeps each event's canonical
    JSON under ``_raw`` (to compare two traces, R1258; never embedded).
    """
    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    last = get_last_step(reader)
    channels = list(TOPICS)
    channel_index = {t: i for i, t in enumerate(channels)}
    events: list[list] = []
    raw: list[str] = []
    messages: dict[int, list] = {}
    delivered_over_time: list[list[int]] = []
    schedules: dict[int, dict] = {}
    object_steps: dict[int, list[int]] = {}
    summary = None
    count = 0
    decoded = list(reader.events())  # R1250: read and checked once; the reconstruction reads this list again
    for topic, step, rec in decoded:
        if topic == TOPIC_SUMMARY:
            summary = rec
        events.append([step, channel_index[topic], _agent_of(rec), get_log_record(topic, rec)])
        if with_raw:
            raw.append(json.dumps(rec, sort_keys=True, separators=(",", ":")))
        if topic == "message_sent":
            messages[rec["id"]] = [step, rec["from"], list(rec["to"]), rec.get("kind"), rec.get("deliver_at"), {}]
        elif topic == "message_delivered" and rec.get("id") in messages:
            messages[rec["id"]][5].setdefault(rec["to"], step)
        elif topic == "object":
            object_steps.setdefault(step, []).append(rec["object"])
            if rec.get("event") == "delivered":
                count += 1
                delivered_over_time.append([step, count])
        elif topic == "schedule":
            schedules[rec["agent"]] = rec
    tracks = _Tracks(positions=True, object_steps=object_steps)
    for state in iter_states(_Decoded(reader, decoded), list(range(0, last + 1)), raw=True):
        tracks.add(state)
        if progress is not None:
            progress(1)
    agents = tracks.get_agents(last)
    objects = tracks.get_objects(last)
    kinds = _Table()
    flights = []
    for mid, (sent, src, to, kind, deliver_at, got) in sorted(messages.items()):
        for r in to:
            end = got.get(r)
            if end is None:  # never delivered (lost, or the run ended): drawn until deliver_at
                end = deliver_at if isinstance(deliver_at, int) else sent + 1
            end = min(end, last)
            if end > sent:
                flights.append([sent + 1, end, src, r, kinds.index_of(kind)])
    flights.sort()
    modules = list(tracks.modules)
    cfg = reader.run_config
    data = {
        "format": VIEW_FORMAT,
        "name": str(reader.path).replace("\\", "/").rsplit("/", 1)[-1],
        "protocol": cfg.get("protocol"), "engine": cfg.get("engine"), "seed": cfg.get("seed"),
        "last": last, "truncated_after": reader.truncated_after,
        "area": [scenario.area.width, scenario.area.height],
        "subareas": [[r.x0, r.y0, r.x1, r.y1] for r in scenario.subareas],
        "base": list(scenario.base),
        "scenario_objects": [[o.id, o.location[0], o.location[1], o.destination[0], o.destination[1],
                              o.agents_needed] for o in scenario.objects],
        "states": list(tracks.states), "modules": modules,
        "global_states": _get_global_states(cfg.get("protocol"), list(tracks.states)),
        "agent_fields": _get_agent_fields(reader),
        "agents": agents, "objects": objects,
        "channels": channels, "events": events, "message_kinds": list(kinds), "flights": flights,
        "gantt_kinds": list(GANTT_KINDS), "bars": compute_gantt_bars(agents, last, modules),
        "planned": _get_planned(schedules),
        "delivered": delivered_over_time, "summary": summary,
    }
    if with_raw:
        data["_raw"] = raw
    return data


def build_gantt_data(reader: TraceReader, *, progress=None) -> dict:
    """R1256, R2312: only what the schedule chart needs: the agents' bars, their adopted tasks, the summary.

    An agent's motion state, target and crash change only through a step's events or a keyframe
    (R1215), so its state is read only at step 0, at each step with events and at the step after
    one; positions and objects are not encoded at all.
    """
    last = get_last_step(reader)
    steps = {0, last}
    schedules: dict[int, dict] = {}
    summary = None
    decoded = list(reader.events())  # read and checked once (as build_view_data)
    for topic, step, rec in decoded:
        if topic == TOPIC_SUMMARY:
            summary = rec
            continue
        steps.add(step)
        steps.add(step + 1)
        if topic == "schedule":
            schedules[rec["agent"]] = rec
    tracks = _Tracks(positions=False, object_steps=None)
    for state in iter_states(_Decoded(reader, decoded), sorted(s for s in steps if 0 <= s <= last), raw=True):
        tracks.add(state)
        if progress is not None:
            progress(1)
    agents = tracks.get_agents(last)
    modules = list(tracks.modules)
    cfg = reader.run_config
    return {"protocol": cfg.get("protocol"), "last": last, "agents": agents, "gantt_kinds": list(GANTT_KINDS),
            "bars": compute_gantt_bars(agents, last, modules), "planned": _get_planned(schedules),
            "summary": summary}


def compute_differing_events(a: dict, b: dict) -> tuple[list[int], list[int]]:
    """R1258 (R1219): the indices of A's and B's log rows that differ: within each step, the k-th
    event of a channel in A against the k-th of that channel in B (unmatched ones differ too)."""
    def group(rows: list[list]) -> dict:
        out: dict = {}
        for i, r in enumerate(rows):
            out.setdefault((r[0], r[1]), []).append(i)
        return out

    ga, gb = group(a["events"]), group(b["events"])
    a, b = a["_raw"], b["_raw"]

    da: list[int] = []
    db: list[int] = []
    for key in sorted(set(ga) | set(gb)):
        la, lb = ga.get(key, []), gb.get(key, [])
        for k in range(max(len(la), len(lb))):
            i = la[k] if k < len(la) else None
            j = lb[k] if k < len(lb) else None
            if i is None or j is None or a[i] != b[j]:
                if i is not None:
                    da.append(i)
                if j is not None:
                    db.append(j)
    return sorted(da), sorted(db)


#: R1254: the viewer's colours (agents by global state as in the pictures, objects by status, bar kinds).
KIND_COLORS = {"search": "#90caf9", "travel": "#fdd835", "wait": "#ff9800", "carry": "#d32f2f",
               "return": "#4db6ac", "down": "#212121"}
TEMPLATE = "viewer.html"
_PLACEHOLDER = "/*OSTLAB_DATA*/"


def get_template() -> str:
    """R1250: the page template, shipped as package data beside this module."""
    from importlib.resources import files

    return (files(__package__) / TEMPLATE).read_text(encoding="utf-8")


def compute_view_page(a_path: str, b_path: str | None = None, *, progress=None) -> str:
    """R1250, R1257: the self-contained HTML page of one trace, or of two side by side with their
    first divergence (``ostlab diff``'s answer) and the differing records."""
    from .diff import diff_traces
    from .foxglove import OBJECT_COLORS, STATE_COLORS
    from .reader import open_trace

    panes = []
    for path in [a_path] + ([b_path] if b_path is not None else []):
        with open_trace(path) as reader:
            panes.append(build_view_data(reader, progress=progress, with_raw=b_path is not None))
    data: dict = {"format": VIEW_FORMAT, "generator": "ostlab view, " + VIEW_FORMAT,
                  "style": {"states": {k: list(v) for k, v in STATE_COLORS.items()},
                            "objects": {k: list(v) for k, v in OBJECT_COLORS.items()},
                            "kinds": KIND_COLORS, "kind_order": list(GANTT_KINDS)},
                  "divergence": None, "differing": None, "equivalent": None}
    if b_path is not None:
        report = diff_traces(a_path, b_path)
        data["equivalent"] = report.equivalent
        if report.first is not None:
            d = report.first
            rows = []
            for pane in panes:
                ev = pane["events"]
                rows.append(d.index if d.index < len(ev) and ev[d.index][0] == d.step else -1)
            data["divergence"] = {"step": d.step, "index": d.index, "channel": d.channel, "agent": d.agent,
                                  "field": d.field, "rows": rows}
        data["differing"] = list(compute_differing_events(panes[0], panes[1]))
    for pane in panes:
        pane.pop("_raw", None)
    data["traces"] = panes
    # sorted keys, no spaces, ASCII only: json.dumps(..., sort_keys=True, separators=(",", ":"),
    # ensure_ascii=True), by orjson (8x faster here); a value orjson refuses falls back to json
    try:
        text = orjson.dumps(data, option=orjson.OPT_SORT_KEYS).decode("utf-8")
        if not text.isascii():
            raise ValueError("non-ASCII text")
    except (TypeError, ValueError, orjson.JSONEncodeError):
        text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    # inside <script>, "</" could end the element: JSON allows "<\/" for "</"
    text = text.replace("</", "<\\/").replace("<!--", "<\\u0021--")
    return get_template().replace(_PLACEHOLDER, text, 1)
