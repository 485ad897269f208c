"""The data of ``ostlab view``: a trace as a compact, change-point encoding (spec/TRACE.md R1250-R1258).

A trace holds every event and a keyframe every K steps; the state at any step is the nearest
keyframe plus the events since and the move phase's kinematics (R1215).  The viewer must show
any step at once, in a browser, without re-implementing R1215: so this module reconstructs the
run once and writes down only what changes, when it changes:

* per agent, its position as *breakpoints* ``[step, x, y]`` where its velocity changes (between
  two breakpoints it moves by the same integer vector every step, so the position at any step is
  exact integer interpolation), and its other fields as change rows;
* per object, the same for its position and status;
* every event of the trace as one row ``[step, channel, agent, text]`` (the log);
* each message's flight per recipient ``[first, last, from, to, kind]``: the steps at whose start it
  is sent but not yet delivered (R1253);
* the schedule chart's bars (R1256) and the run's summary.

Its size grows with the number of changes and events, not with steps x agents (R1251).

>>> compute_breakpoints([(0, 0), (1, 1), (2, 2), (2, 3), (2, 4)])
[[0, 0, 0], [2, 2, 2], [4, 2, 4]]
>>> get_position_at([[0, 0, 0], [2, 2, 2], [4, 2, 4]], 3)
[2, 3]
"""

from __future__ import annotations

import json
from typing import Any

from ..spec.errors import InputError
from ..spec.events import TOPIC_KEYFRAME, TOPIC_SUMMARY, TOPICS
from ..spec.scenario import parse_scenario
from .reader import TraceReader
from .state import AGENT_FIELDS, iter_states

__all__ = ["VIEW_FORMAT", "MAX_TEXT", "GANTT_KINDS", "build_view_data", "compute_breakpoints",
           "get_position_at", "get_world_at", "compute_gantt_bars", "compute_differing_events", "get_last_step"]

#: R1250: the format tag of the embedded data.
VIEW_FORMAT = "ostlab-view/1"
#: R1252 (Choice): the longest text of one log row; longer records are cut and end in "...".
MAX_TEXT = 240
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
    """R1251: :func:`compute_breakpoints` streamed, one position at a time (bounded memory)."""

    __slots__ = ("points", "last", "v", "step")

    def __init__(self):
        self.points: list[list[int]] = []
        self.last = None
        self.v = None
        self.step = -1

    def add(self, step: int, pos) -> None:
        x, y = pos
        if self.last is None:
            self.points.append([step, x, y])
        else:
            v = (x - self.last[0], y - self.last[1])
            if self.v is not None and v != self.v:
                self.points.append([self.step, self.last[0], self.last[1]])
            self.v = v
        self.last, self.step = (x, y), step

    def finish(self) -> list[list[int]]:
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


def get_last_step(reader: TraceReader) -> int:
    """R1250: the last step with a state: the summary's step count, else the truncation point."""
    s = reader.summary
    if s is not None and isinstance(s.get("steps"), int):
        return s["steps"]
    t = reader.truncated_after
    if t is not None and t >= 0:
        return t + 1
    raise InputError("the trace has no complete step; there is nothing to show", source=reader.path)


def _agent_of(rec: Any) -> int:
    if isinstance(rec, dict):
        for k in ("agent", "from"):
            if isinstance(rec.get(k), int):
                return rec[k]
    return -1


def _text(topic: str, rec: Any) -> str:
    """R1252: a log row's text: the record's canonical JSON without ``step``, cut at MAX_TEXT."""
    if topic == TOPIC_KEYFRAME:
        return f"keyframe: {len(rec['agents'])} agents, {len(rec['objects'])} objects"
    body = {k: v for k, v in rec.items() if k != "step"} if isinstance(rec, dict) else rec
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT - 3] + "..."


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


def _index(table: list, value) -> int:
    if value not in table:
        table.append(value)
    return table.index(value)


def _get_global_states(protocol, seen: list[str]) -> list[str]:
    """R2303: the legend's states: the protocol's global states (and any other state the run shows)."""
    from ..spec.machines import PROTOCOLS

    proto = PROTOCOLS.get(protocol)
    names = list(proto.global_machine.states) if proto is not None else []
    return names + [s for s in seen if s not in names]


def build_view_data(reader: TraceReader, *, progress=None) -> dict:
    """R1250-R1256: the viewer's data for one trace (reconstructed once, encoded by change points)."""
    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    last = get_last_step(reader)
    states: list[str] = []
    modules: list[str] = []
    agent_pos: dict[int, list] = {}
    agent_rows: dict[int, list] = {}
    object_pos: dict[int, list] = {}
    object_rows: dict[int, list] = {}
    for state in iter_states(reader, list(range(0, last + 1)), raw=True):
        k = state["step"]
        down = {a["id"] for a in state["agents"] if a.get("_down")}
        for a in state["agents"]:
            agent_pos.setdefault(a["id"], _Breakpoints()).add(k, a["position"])
            m = a["modules"]
            row = [k, _index(states, a["state"]), _index(modules, m["search"]), _index(modules, m["comm"]),
                   _index(modules, m["motion"]), a.get("target"), a.get("task_index", -1),
                   a.get("waypoint", -1), 1 if a["id"] in down else 0]
            rows = agent_rows.setdefault(a["id"], [])
            if not rows or rows[-1][1:] != row[1:]:
                rows.append(row)
        for o in state["objects"]:
            object_pos.setdefault(o["id"], _Breakpoints()).add(k, o["position"])
            rows = object_rows.setdefault(o["id"], [])
            if not rows or rows[-1][1] != o["status"]:
                rows.append([k, o["status"]])
        if progress is not None:
            progress(1)
    agent_ids = sorted(agent_pos)
    fields = [f for f in AGENT_FIELDS if f not in ("id", "position", "state", "modules")]
    first = next(reader.events((TOPIC_KEYFRAME,)), None)
    present = set(first[2]["agents"][0]) if first and first[2]["agents"] else set(AGENT_FIELDS)
    agents = [{"id": i, "points": agent_pos[i].finish(), "rows": agent_rows[i]} for i in agent_ids]
    objects = [{"id": i, "points": object_pos[i].finish(), "rows": object_rows[i]}
               for i in sorted(object_pos)]
    channels = [t for t in TOPICS]
    events: list[list] = []
    raw: list[str] = []  # full records, for comparing two traces (not embedded)
    messages: dict[int, list] = {}
    delivered_over_time: list[list[int]] = []
    schedules: dict[int, list] = {}
    summary = None
    count = 0
    for topic, step, rec in reader.events():
        if topic == TOPIC_SUMMARY:
            summary = rec
        events.append([step, channels.index(topic), _agent_of(rec), _text(topic, rec)])
        raw.append(json.dumps(rec, sort_keys=True, separators=(",", ":")))
        if topic == "message_sent":
            messages[rec["id"]] = [step, rec["from"], list(rec["to"]), rec.get("kind"), rec.get("deliver_at"), {}]
        elif topic == "message_delivered" and rec.get("id") in messages:
            messages[rec["id"]][5].setdefault(rec["to"], step)
        elif topic == "object" and rec.get("event") == "delivered":
            count += 1
            delivered_over_time.append([step, count])
        elif topic == "schedule":
            schedules[rec["agent"]] = [[x["object"], x["start"], x["finish"]] for x in rec["schedule"]
                                       if rec["agent"] in x["agents"]]
    kinds: list[str] = []
    flights = []
    for mid, (sent, src, to, kind, deliver_at, got) in sorted(messages.items()):
        for r in to:
            end = got.get(r)
            if end is None:  # never delivered (lost, or the run ended): drawn until deliver_at
                end = deliver_at if isinstance(deliver_at, int) else sent + 1
            end = min(end, last)
            if end > sent:
                flights.append([sent + 1, end, src, r, _index(kinds, kind)])
    flights.sort()
    tracks = agents
    bars = compute_gantt_bars(tracks, last, modules)
    cfg = reader.run_config
    return {
        "format": VIEW_FORMAT,
        "name": str(reader.path).replace("\\", "/").rsplit("/", 1)[-1],
        "protocol": cfg.get("protocol"), "engine": cfg.get("engine"), "seed": cfg.get("seed"),
        "last": last, "truncated_after": reader.truncated_after,
        "area": [scenario.area.width, scenario.area.height],
        "subareas": [[r.x0, r.y0, r.x1, r.y1] for r in scenario.subareas],
        "base": list(scenario.base),
        "scenario_objects": [[o.id, o.location[0], o.location[1], o.destination[0], o.destination[1],
                              o.agents_needed] for o in scenario.objects],
        "states": states, "modules": modules, "global_states": _get_global_states(cfg.get("protocol"), states), "agent_fields": [f for f in fields if f in present],
        "agents": agents, "objects": objects,
        "channels": channels, "events": events, "message_kinds": kinds, "flights": flights,
        "gantt_kinds": list(GANTT_KINDS), "bars": bars,
        "planned": {str(a): s for a, s in sorted(schedules.items())},
        "delivered": delivered_over_time, "summary": summary,
        "_raw": raw,
    }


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
            panes.append(build_view_data(reader, progress=progress))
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
        pane.pop("_raw")
    data["traces"] = panes
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    # inside <script>, "</" could end the element: JSON allows "<\/" for "</"
    text = text.replace("</", "<\\/").replace("<!--", "<\\u0021--")
    return get_template().replace(_PLACEHOLDER, text, 1)
