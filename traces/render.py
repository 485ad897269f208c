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
from .state import iter_states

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


def draw_state(ax, scenario: Scenario, state: dict, title: str = "") -> None:
    """R2310: draw one world state on a matplotlib axes (legend excluded: see get_legend_handles)."""
    from matplotlib.patches import Rectangle

    ax.clear()
    w, h = scenario.area.width, scenario.area.height
    ax.add_patch(Rectangle((-0.5, -0.5), w, h, fill=False, lw=1.2, ec="black", zorder=1))
    for j, r in enumerate(scenario.subareas):
        ax.add_patch(Rectangle((r.x0 - 0.5, r.y0 - 0.5), r.width, r.height, fill=False, lw=0.6, ec="0.6", zorder=1))
        # R2310: the number sits outside the outline, beside the edge the subarea touches, so it never
        # covers an agent's label; a subarea touching neither edge gets it faint at its centre
        cx = (r.x0 + r.x1) / 2
        if r.y1 >= h - 1:
            ax.annotate(str(j), (cx, h - 0.5), xytext=(0, 2), textcoords="offset points", ha="center",
                        va="bottom", fontsize=7, color="0.45")
        elif r.y0 <= 0:
            ax.annotate(str(j), (cx, -0.5), xytext=(0, -2), textcoords="offset points", ha="center", va="top",
                        fontsize=7, color="0.45")
        else:
            ax.text(cx, (r.y0 + r.y1) / 2, str(j), fontsize=14, color="0.88", ha="center", va="center", zorder=0)
    ax.plot([scenario.base[0]], [scenario.base[1]], "s", ms=6, color="0.2", zorder=2)
    need = {o.id: o for o in scenario.objects}
    for o in state["objects"]:
        so = need.get(o["id"])
        x, y = o["position"]
        if o["status"] == "delivered":
            ax.plot([x], [y], "s", ms=3, color=OBJECT_COLORS["delivered"], zorder=2)
            continue
        if so is not None:
            dx, dy = so.destination
            ax.plot([x, dx], [y, dy], "-", lw=0.5, color="0.7", zorder=1)
            ax.plot([dx], [dy], "x", ms=4, color="0.45", zorder=1)
        n = so.agents_needed if so else 1
        ax.plot([x], [y], "s", ms=3 + 1.2 * n, color=OBJECT_COLORS[o["status"]], mec="black", mew=0.4, zorder=3)
        if o["status"] == "carried":
            ax.plot([x], [y], "o", ms=15, mfc="none", mec=OBJECT_COLORS["carried"], mew=1.0, zorder=4)
    down = set(state.get("down", ()))
    groups: dict[tuple[int, int], list[int]] = {}
    for a in state["agents"]:
        x, y = a["position"]
        if a["id"] in down:
            ax.plot([x], [y], "X", ms=8, color=CRASHED_COLOR, mec="white", mew=0.6, zorder=5)
        else:
            ax.plot([x], [y], "o", ms=7, color=STATE_COLORS.get(a["state"], OTHER_COLOR), mec="black", mew=0.6,
                    zorder=5)
        groups.setdefault((x, y), []).append(a["id"])
    for (x, y), ids in sorted(groups.items()):
        ax.annotate(",".join(map(str, sorted(ids))), (x, y), xytext=(5, 5), textcoords="offset points",
                    fontsize=7, zorder=6, bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7})
    # R2310: margins in cells, so the outline and the marks of a small map are never clipped
    mx, my = max(1.0, 0.03 * w), max(1.2, 0.07 * h)
    ax.set_xlim(-0.5 - mx, w - 0.5 + mx)
    ax.set_ylim(-0.5 - my, h - 0.5 + my)
    ax.set_aspect("equal")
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


def get_last_step(reader: TraceReader) -> int:
    """R2313: the run's last state: the summary's step count, else the truncation point."""
    last = reader.summary["steps"] if reader.summary else None
    if reader.truncated_after is not None:
        last = reader.truncated_after + 1 if reader.truncated_after >= 0 else 0
    if last is None:
        raise InputError("the trace has no summary; cannot tell where the run ends", source=reader.path)
    return last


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
    """R2313: the run as an animated GIF written to ``fh``; the last frame is the final state."""
    import io

    from PIL import Image

    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    steps = get_gif_steps(get_last_step(reader), every, max_frames)
    plt, fig, ax = _figure(scenario, _states_of(reader), 8, 80)
    frames = []
    try:
        for state in iter_states(reader, steps, with_down=True):
            draw_state(ax, scenario, state, _title(reader, state))
            buf = io.BytesIO()
            fig.savefig(buf, format="png", metadata=_metadata("png"))
            frames.append(Image.open(buf).convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT,
                                                                  dither=Image.Dither.NONE))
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
    for agent, start, end, kind, obj in data["bars"]:
        k = kinds[kind]
        y = row[agent]
        thin = k in ("search", "return")
        hgt = 0.3 if thin else 0.62
        ax.barh(y, end - start, left=start, height=hgt, color=KIND_COLORS[k],
                edgecolor="black" if k == "wait" else "none", linewidth=0.4, zorder=2)
        if k == "carry" and obj is not None and (end - start) > last / 60:
            ax.text(start + (end - start) / 2, y, str(obj), fontsize=6, color="white", ha="center", va="center",
                    zorder=3)
    for agent, sched in sorted(data["planned"].items(), key=lambda kv: int(kv[0])):
        y = row[int(agent)] + 0.42
        for _obj, s, f in sched:
            ax.plot([s, f], [y, y], "-", color="0.15", lw=0.8, zorder=3)
            ax.plot([s], [y], "|", color="0.15", ms=3, zorder=3)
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
