"""Pictures of a trace: the map at a step, the run as an animated GIF, the schedule chart (matplotlib).

The map (R2310) shows the area and its subareas (thin grey, subarea j's number just outside the
outline beside it), every object not yet delivered (a square sized by n_i, orange
waiting, red carried) with a thin line to its destination (a grey x), delivered objects (small
green squares), the agents (circles coloured by global state, labelled by id; a crashed agent
black with a white x) and a red ring around a carried group.  The legend, below the map, names
every mark.  The schedule chart (R2312) has one row per agent and a bar per stretch of one
activity.  Rendering is deterministic: fixed size and DPI, no timestamps or random ids in the
files (R2311).
"""

from __future__ import annotations

import os
from typing import IO, Callable

from ..spec.errors import InputError
from ..spec.machines import PROTOCOLS
from ..spec.scenario import Scenario, parse_scenario
from .foxglove import OBJECT_COLORS, STATE_COLORS
from .reader import TraceReader
from .state import get_last_step, iter_states

__all__ = ["PICTURE_FORMATS", "get_picture_format", "render_map", "render_gif", "render_gantt", "draw_state",
           "get_gif_steps", "CRASHED_COLOR"]

#: R2311: the formats of still pictures, by file extension.
PICTURE_FORMATS = ("png", "svg", "pdf")
CRASHED_COLOR = (0.0, 0.0, 0.0, 1.0)
OTHER_COLOR = (0.6, 0.6, 0.6, 1.0)


def get_picture_format(path: str, allowed: tuple[str, ...] = PICTURE_FORMATS, option: str = "--out") -> str:
    """R2311: the picture format named by ``path``'s extension; anything else is an input error."""
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext in allowed:
        return ext
    names = ", ".join("." + a for a in allowed) if len(allowed) > 1 else "." + allowed[0]
    what = f"extension .{ext}" if ext else "no extension"
    raise InputError(f"{what}: the picture format must be {'one of ' if len(allowed) > 1 else ''}{names}", source=path, field=option)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matplotlib.rcParams["svg.hashsalt"] = "ostlab"  # R2311: stable ids in SVG files
    return plt


def _metadata(fmt: str) -> dict:
    """R2311: no software name, date or producer in the file (same bytes on every run)."""
    if fmt == "png":
        return {"Software": None}
    if fmt == "svg":
        return {"Date": None, "Creator": None}
    if fmt == "pdf":
        return {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}
    return {}


def _states_of(reader: TraceReader) -> list[str]:
    """The global states of the trace's protocol (all of them, so every frame has the same legend)."""
    proto = PROTOCOLS.get(reader.run_config.get("protocol"))
    return list(proto.global_machine.states) if proto is not None else list(STATE_COLORS)


def get_legend_handles(states: list[str]) -> list:
    """R2310: one legend entry per mark the map can show."""
    from matplotlib.lines import Line2D

    h = [Line2D([], [], marker="o", ls="", color=STATE_COLORS.get(s, OTHER_COLOR), mec="black", label=s)
         for s in states]
    h.append(Line2D([], [], marker="X", ls="", color=CRASHED_COLOR, mec="white", ms=8, label="crashed agent"))
    h += [Line2D([], [], marker="s", ls="", color=OBJECT_COLORS[k], mec="black", label=f"object {k}")
          for k in ("waiting", "carried", "delivered")]
    h.append(Line2D([], [], marker="o", ls="", mfc="none", mec=OBJECT_COLORS["carried"], ms=11, label="carried group"))
    h.append(Line2D([], [], marker="x", ls="", color="0.45", label="destination"))
    h.append(Line2D([], [], ls="-", lw=0.8, color="0.7", label="object to destination"))
    h.append(Line2D([], [], marker="s", ls="", color="0.2", label="base"))
    h.append(Line2D([], [], ls="", marker="$0$", color="0.6", label="subarea number"))
    return h


#: R2317: where a label may sit around its agents' marks, in order of preference, at each distance (px)
LABEL_SIDES = ("ne", "nw", "se", "sw", "e", "w", "n", "s")
LABEL_DISTANCES = (0, 10, 22)


def _overlap(a, b) -> float:
    """The area two boxes ``(x0, y0, x1, y1)`` share."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return w * h if w > 0 and h > 0 else 0.0


def compute_label_groups(points: list[tuple[int, float, float]], near: float) -> list[tuple[list[int], tuple]]:
    """R2317: agents whose marks lie within ``near`` (px, each axis) of one already in a group join it;
    a group is its ids ascending and the box around its marks (points ``(id, x, y)`` in px, y up).

    >>> compute_label_groups([(0, 0, 0), (1, 5, 0), (2, 50, 0)], 9)
    [([0, 1], (-5, -5, 10, 5)), ([2], (45, -5, 55, 5))]
    """
    groups: list[list[tuple[int, float, float]]] = []
    for p in sorted(points, key=lambda p: (p[1], p[2], p[0])):
        for g in groups:
            if any(abs(q[1] - p[1]) <= near and abs(q[2] - p[2]) <= near for q in g):
                g.append(p)
                break
        else:
            groups.append([p])
    out = []
    for g in groups:
        xs, ys = [p[1] for p in g], [p[2] for p in g]
        out.append((sorted(p[0] for p in g), (min(xs) - 5, min(ys) - 5, max(xs) + 5, max(ys) + 5)))
    return out


def compute_label_places(marks: list[tuple], sizes: list[tuple[float, float]], obstacles: list[tuple],
                         bounds: tuple) -> list[tuple[tuple, bool]]:
    """R2317: each label's box (px, y up) and whether it sits away from its marks (a leader line).

    A label takes the first place around its marks (LABEL_SIDES at each of LABEL_DISTANCES) that
    covers no label placed before it, no obstacle (the subarea numbers) and no group's marks, kept
    inside ``bounds``; where none is free, the place covering least.
    """
    placed: list[tuple] = []
    out = []
    for m, (tw, th) in zip(marks, sizes):
        best = None
        for k, far in enumerate(LABEL_DISTANCES):
            cx, cy = (m[0] + m[2] - tw) / 2, (m[1] + m[3] - th) / 2
            at = {"ne": (m[2] + far, m[3] + far), "nw": (m[0] - tw - far, m[3] + far),
                  "se": (m[2] + far, m[1] - th - far), "sw": (m[0] - tw - far, m[1] - th - far),
                  "e": (m[2] + 1 + far, cy), "w": (m[0] - tw - 1 - far, cy),
                  "n": (cx, m[3] + 1 + far), "s": (cx, m[1] - th - 1 - far)}
            for side in LABEL_SIDES:
                x = max(bounds[0], min(bounds[2] - tw, at[side][0]))
                y = max(bounds[1], min(bounds[3] - th, at[side][1]))
                box = (x, y, x + tw, y + th)
                cost = sum(_overlap(box, b) for b in placed) + sum(_overlap(box, b) for b in obstacles) + \
                    sum(_overlap(box, b) for b in marks)
                if best is None or cost < best[0] - 1e-9:
                    best = (cost, box, k > 0)
                if cost == 0:
                    break
            if best[0] == 0:
                break
        placed.append(best[1])
        out.append((best[1], best[2]))
    return out


def draw_map_frame(ax, scenario: Scenario) -> list:
    """R2310: what every picture of the map shares: the area, the subareas and their numbers, the base,
    the margins; returns the subarea numbers' text artists."""
    from matplotlib.patches import Rectangle

    w, h = scenario.area.width, scenario.area.height
    ax.add_patch(Rectangle((-0.5, -0.5), w, h, fill=False, lw=1.2, ec="black", zorder=1))
    numbers = []
    for j, r in enumerate(scenario.subareas):
        ax.add_patch(Rectangle((r.x0 - 0.5, r.y0 - 0.5), r.width, r.height, fill=False, lw=0.6, ec="0.6", zorder=1))
        # R2310: the number sits outside the outline, beside the edge the subarea touches, so it never
        # covers an agent's label; a subarea touching neither edge gets it faint at its centre
        cx = (r.x0 + r.x1) / 2
        if r.y1 >= h - 1:
            numbers.append(ax.annotate(str(j), (cx, h - 0.5), xytext=(0, 2), textcoords="offset points",
                                       ha="center", va="bottom", fontsize=7, color="0.45", gid=f"subarea-number-{j}"))
        elif r.y0 <= 0:
            numbers.append(ax.annotate(str(j), (cx, -0.5), xytext=(0, -2), textcoords="offset points",
                                       ha="center", va="top", fontsize=7, color="0.45", gid=f"subarea-number-{j}"))
        else:
            numbers.append(ax.text(cx, (r.y0 + r.y1) / 2, str(j), fontsize=14, color="0.88", ha="center",
                                   va="center", zorder=0, gid=f"subarea-number-{j}"))
    ax.plot([scenario.base[0]], [scenario.base[1]], "s", ms=6, color="0.2", zorder=2)
    # R2310: margins in cells, so the outline and the marks of a small map are never clipped
    mx, my = max(1.0, 0.03 * w), max(1.2, 0.07 * h)
    ax.set_xlim(-0.5 - mx, w - 0.5 + mx)
    ax.set_ylim(-0.5 - my, h - 0.5 + my)
    ax.set_aspect("equal")
    return numbers


def draw_marks(ax, scenario: Scenario, state: dict, numbers: list) -> list:
    """R2310, R2317: the objects and agents of one state, and the agents' labels placed so that none
    covers another or a subarea number; returns the artists added."""
    from matplotlib.collections import LineCollection

    added: list = []
    plot = lambda *a, **k: added.extend(ax.plot(*a, **k))  # noqa: E731
    # the marks of one kind are one artist each (grouped by status and size), so a frame costs the same
    # for 20 objects as for 2,000
    need = {o.id: o for o in scenario.objects}
    delivered: list[tuple[int, int]] = []
    lines: list[list[tuple[int, int]]] = []
    crosses: list[tuple[int, int]] = []
    squares: dict[tuple[str, int], list[tuple[int, int]]] = {}
    rings: list[tuple[int, int]] = []
    for o in state["objects"]:
        so = need.get(o["id"])
        x, y = o["position"]
        if o["status"] == "delivered":
            delivered.append((x, y))
            continue
        if so is not None:
            lines.append([(x, y), tuple(so.destination)])
            crosses.append(tuple(so.destination))
        squares.setdefault((o["status"], so.agents_needed if so else 1), []).append((x, y))
        if o["status"] == "carried":
            rings.append((x, y))
    if delivered:
        plot(*zip(*delivered), "s", ms=3, ls="", color=OBJECT_COLORS["delivered"], zorder=2)
    if lines:
        added.append(ax.add_collection(LineCollection(lines, linewidths=0.5, colors="0.7", zorder=1)))
        plot(*zip(*crosses), "x", ms=4, ls="", color="0.45", zorder=1)
    for (status, n), pts in sorted(squares.items()):
        plot(*zip(*pts), "s", ms=3 + 1.2 * n, ls="", color=OBJECT_COLORS[status], mec="black", mew=0.4,
             zorder=3 if status == "waiting" else 3.5)
    if rings:
        plot(*zip(*rings), "o", ms=15, ls="", mfc="none", mec=OBJECT_COLORS["carried"], mew=1.0, zorder=4)
    down = set(state.get("down", ()))
    by_color: dict[tuple, list[tuple[int, int]]] = {}
    crashed: list[tuple[int, int]] = []
    for a in state["agents"]:
        x, y = a["position"]
        if a["id"] in down:
            crashed.append((x, y))
        else:
            by_color.setdefault(tuple(STATE_COLORS.get(a["state"], OTHER_COLOR)), []).append((x, y))
    for color, pts in sorted(by_color.items()):
        plot(*zip(*pts), "o", ms=7, ls="", color=color, mec="black", mew=0.6, zorder=5)
    if crashed:
        plot(*zip(*crashed), "X", ms=8, ls="", color=CRASHED_COLOR, mec="white", mew=0.6, zorder=5)
    added.extend(_draw_labels(ax, state, numbers))
    return added


def _draw_labels(ax, state: dict, numbers: list) -> list:
    """R2317: one label per group of agents standing together, placed by compute_label_places."""
    fig = ax.figure
    ax.apply_aspect()
    renderer = fig.canvas.get_renderer()
    to_px = ax.transData.transform
    dpi = fig.dpi
    near = 7 * dpi / 72  # an agent's mark is 7 points wide: marks closer than that touch
    pts = [(a["id"], *to_px(a["position"])) for a in state["agents"]]
    groups = compute_label_groups(pts, near)
    from matplotlib.font_manager import FontProperties

    prop = FontProperties(size=7)
    sizes = []
    for ids, _ in groups:
        tw, th, _d = renderer.get_text_width_height_descent(",".join(map(str, ids)), prop, ismath=False)
        sizes.append((tw + 4, th + 4))
    obstacles = []
    for t in numbers:
        e = t.get_window_extent(renderer)
        obstacles.append((e.x0, e.y0, e.x1, e.y1))
    b = ax.bbox
    places = compute_label_places([m for _, m in groups], sizes, obstacles, (b.x0, b.y0, b.x1, b.y1))
    out = []
    to_data = ax.transData.inverted().transform
    for (ids, m), (box, far) in zip(groups, places):
        anchor = to_data(((m[0] + m[2]) / 2, (m[1] + m[3]) / 2))
        corner = to_data((box[0] + 2, box[1] + 2))
        arrow = {"arrowstyle": "-", "lw": 0.5, "color": "0.35", "shrinkA": 0, "shrinkB": 3} if far else None
        out.append(ax.annotate(",".join(map(str, ids)), tuple(anchor), xytext=tuple(corner), textcoords="data",
                               ha="left", va="baseline", fontsize=7, zorder=6, arrowprops=arrow,
                               gid="agent-label-" + "-".join(map(str, ids)),
                               bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75}))
    return out


def draw_state(ax, scenario: Scenario, state: dict, title: str = "") -> None:
    """R2310: draw one world state on a matplotlib axes (legend excluded: see get_legend_handles)."""
    ax.clear()
    numbers = draw_map_frame(ax, scenario)
    draw_marks(ax, scenario, state, numbers)
    ax.set_title(title, fontsize=9)


def _title(reader: TraceReader, state: dict) -> str:
    proto = reader.run_config.get("protocol", "?")
    done = sum(o["status"] == "delivered" for o in state["objects"])
    down = state.get("down") or []
    extra = f", crashed: {','.join(map(str, down))}" if down else ""
    return f"{proto}: step {state['step']}, {done}/{len(state['objects'])} delivered{extra}"


def _figure(scenario: Scenario, states: list[str], width: float, dpi: int):
    """A figure with the map on top and the full legend in a band below it (never cut off)."""
    plt = _plt()
    w, h = scenario.area.width + 4, scenario.area.height + 4
    map_h = min(max(width * h / w, 1.6), width * 0.75)
    legend_h = 0.9
    fig = plt.figure(figsize=(width, map_h + legend_h + 0.4), dpi=dpi)
    ax = fig.add_axes((0.04, (legend_h + 0.05) / (map_h + legend_h + 0.4), 0.92, map_h / (map_h + legend_h + 0.4)))
    handles = get_legend_handles(states)
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6 if width < 9 else 7), fontsize=6.5,
               frameon=False, bbox_to_anchor=(0.5, 0.01), handletextpad=0.3, columnspacing=1.0)
    return plt, fig, ax


def render_map(reader: TraceReader, step: int, fh: IO[bytes], fmt: str = "png") -> None:
    """R2310-R2311: the map at ``step`` as a PNG, SVG or PDF written to ``fh``."""
    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    state = next(iter_states(reader, [step], with_down=True))
    plt, fig, ax = _figure(scenario, _states_of(reader), 10, 110)
    try:
        draw_state(ax, scenario, state, _title(reader, state))
        fig.savefig(fh, format=fmt, metadata=_metadata(fmt))
    finally:
        plt.close(fig)


def get_gif_steps(last: int, every: int | None, max_frames: int) -> list[int]:
    """R2313: one frame every ``every`` steps from 0, and always the final state (step ``last``) last.

    >>> get_gif_steps(10, 4, 100)
    [0, 4, 8, 10]
    >>> get_gif_steps(8, 4, 100)
    [0, 4, 8]
    """
    if every is None:
        every = max(1, -(-last // max(1, max_frames - 1)))
    if every < 1:
        raise InputError(f"--every must be >= 1, got {every}", field="--every")
    steps = list(range(0, last + 1, every))
    if steps[-1] != last:
        steps.append(last)
    if len(steps) > max_frames:
        raise InputError(f"{len(steps)} frames is more than {max_frames}; use a larger --every", field="--every")
    return steps


def render_gif(reader: TraceReader, fh: IO[bytes], *, every: int | None = None, max_frames: int = 100,
               fps: int = 8, progress: Callable[[int], object] | None = None) -> int:
    """R2313: the run as an animated GIF written to ``fh``; the last frame is the final state.

    What every frame shares (the area, subareas, legend, axes) is drawn once; each frame restores
    that background and draws only its state's marks and title on it (matplotlib's blitting).
    """
    from PIL import Image

    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    steps = get_gif_steps(get_last_step(reader), every, max_frames)
    plt, fig, ax = _figure(scenario, _states_of(reader), 8, 80)
    frames = []
    try:
        numbers = draw_map_frame(ax, scenario)
        title = ax.set_title(" ", fontsize=9)
        canvas = fig.canvas
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        for state in iter_states(reader, steps, with_down=True):
            canvas.restore_region(background)
            artists = draw_marks(ax, scenario, state, numbers)
            title.set_text(_title(reader, state))
            for a in sorted(artists, key=lambda a: a.get_zorder()) + [title]:
                ax.draw_artist(a)
            width, height = canvas.get_width_height()
            image = Image.frombuffer("RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
            frames.append(image.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT,
                                                        dither=Image.Dither.NONE))
            for a in artists:
                a.remove()
            if progress is not None:
                progress(1)
    finally:
        plt.close(fig)
    durations = [int(1000 / fps)] * len(frames)
    durations[-1] = 2000  # hold the final state
    frames[0].save(fh, format="GIF", save_all=True, append_images=frames[1:], duration=durations, loop=0,
                   optimize=False)
    return len(frames)


def render_gantt(data: dict, fh: IO[bytes], fmt: str = "png") -> None:
    """R2312: the schedule chart alone (``ostlab replay --gantt``): agents by time, a bar per stretch of
    one activity (search, travel, wait, carry, return, down), the adopted schedule's tasks as lines."""
    from matplotlib.patches import Patch
    from matplotlib.lines import Line2D

    from .view import KIND_COLORS

    plt = _plt()
    agents = [a["id"] for a in data["agents"]]
    row = {a: i for i, a in enumerate(agents)}
    n = len(agents)
    rows_h = 0.32 * max(n, 1)
    height = 0.45 + rows_h + 0.85  # title, rows, axis label and legend (inches)
    fig = plt.figure(figsize=(10, height), dpi=110)
    ax = fig.add_axes((0.08, 0.85 / height, 0.9, rows_h / height))
    kinds = data["gantt_kinds"]
    last = max(1, data["last"])
    from matplotlib.collections import LineCollection, PolyCollection

    # one collection per bar kind and one for the planned tasks: the chart costs the same for 20 bars as
    # for 20,000
    boxes: dict[str, list] = {}
    for agent, start, end, kind, obj in data["bars"]:
        k = kinds[kind]
        y = row[agent]
        half = (0.3 if k in ("search", "return") else 0.62) / 2
        boxes.setdefault(k, []).append([(start, y - half), (end, y - half), (end, y + half), (start, y + half)])
        if k == "carry" and obj is not None and (end - start) > last / 60:
            ax.text(start + (end - start) / 2, y, str(obj), fontsize=6, color="white", ha="center", va="center",
                    zorder=3)
    for k in kinds:
        if k in boxes:
            ax.add_collection(PolyCollection(boxes[k], facecolors=KIND_COLORS[k],
                                             edgecolors="black" if k == "wait" else "none", linewidths=0.4,
                                             zorder=2))
    segments, starts = [], []
    for agent, sched in sorted(data["planned"].items(), key=lambda kv: int(kv[0])):
        y = row[int(agent)] + 0.42
        for _obj, s0, f in sched:
            segments.append([(s0, y), (f, y)])
            starts.append((s0, y))
    if segments:
        ax.add_collection(LineCollection(segments, colors="0.15", linewidths=0.8, zorder=3))
        ax.plot(*zip(*starts), "|", ls="", color="0.15", ms=3, zorder=3)
    ax.set_yticks(range(n), [f"agent {a}" for a in agents], fontsize=7)
    ax.set_ylim(n - 0.4, -0.6)
    ax.set_xlim(0, last)
    ax.tick_params(axis="x", labelsize=7)
    ax.set_xlabel("step", fontsize=7)
    s = data.get("summary") or {}
    ax.set_title(f"{data.get('protocol')}: schedule, verdict {s.get('verdict', '-')}, makespan "
                 f"{'-' if s.get('makespan') is None else s.get('makespan')}", fontsize=9)
    handles = [Patch(color=KIND_COLORS[k], label=k) for k in kinds]
    handles.append(Line2D([], [], color="0.15", lw=0.8, marker="|", label="task of the adopted schedule"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    try:
        fig.savefig(fh, format=fmt, metadata=_metadata(fmt))
    finally:
        plt.close(fig)
