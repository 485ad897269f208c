"""Pictures of a trace: the map at a step as PNG, or a run as an animated GIF (matplotlib).

The map shows the area and its subareas (thin grey, subarea j labelled ``j``), every object not
yet delivered (a square sized by n_i, orange waiting, red carried) with a thin line to its
destination (a grey x), delivered objects (small green squares), and the agents (circles
coloured by global state, labelled by id); a carried group is circled.  Rendering is
deterministic: fixed size and DPI, no timestamps in the files.
"""

from __future__ import annotations

from ..spec.errors import InputError
from ..spec.scenario import Scenario, parse_scenario
from .foxglove import OBJECT_COLORS, STATE_COLORS
from .reader import TraceReader
from .state import iter_states

__all__ = ["render_png", "render_gif", "draw_state"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_state(ax, scenario: Scenario, state: dict, title: str = "") -> None:
    """Draw one world state on a matplotlib axes."""
    from matplotlib.patches import Circle, Rectangle

    ax.clear()
    w, h = scenario.area.width, scenario.area.height
    ax.add_patch(Rectangle((-0.5, -0.5), w, h, fill=False, lw=1.2, ec="black"))
    for j, r in enumerate(scenario.subareas):
        ax.add_patch(Rectangle((r.x0 - 0.5, r.y0 - 0.5), r.width, r.height, fill=False, lw=0.6, ec="0.6"))
        ax.text(r.x0 + 1, r.y1 - 1, str(j), fontsize=7, color="0.45", va="top")
    need = {o.id: o for o in scenario.objects}
    scale = max(w, h) / 100.0
    for o in state["objects"]:
        so = need.get(o["id"])
        x, y = o["position"]
        if o["status"] == "delivered":
            ax.plot([x], [y], "s", ms=3, color=OBJECT_COLORS["delivered"], zorder=2)
            continue
        if so is not None:
            dx, dy = so.destination
            ax.plot([x, dx], [y, dy], "-", lw=0.4, color="0.75", zorder=1)
            ax.plot([dx], [dy], "x", ms=4, color="0.45", zorder=1)
        n = so.agents_needed if so else 1
        ax.plot([x], [y], "s", ms=3 + 1.2 * n, color=OBJECT_COLORS[o["status"]], mec="black", mew=0.4, zorder=3)
        if o["status"] == "carried":
            ax.add_patch(Circle((x, y), 3.0 * scale, fill=False, ec=OBJECT_COLORS["carried"], lw=1.0, zorder=4))
    groups: dict[tuple[int, int], list[int]] = {}
    for a in state["agents"]:
        x, y = a["position"]
        color = STATE_COLORS.get(a["state"], (0.6, 0.6, 0.6, 1.0))
        ax.plot([x], [y], "o", ms=7, color=color, mec="black", mew=0.6, zorder=5)
        groups.setdefault((x, y), []).append(a["id"])
    for (x, y), ids in sorted(groups.items()):
        ax.text(x + 1.2 * scale, y + 1.2 * scale, ",".join(map(str, sorted(ids))), fontsize=7, zorder=6,
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7})
    ax.set_xlim(-0.05 * w, 1.05 * w)
    ax.set_ylim(-0.08 * h, 1.08 * h)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="o", ls="", color=c, mec="black", label=s) for s, c in STATE_COLORS.items()
               if any(a["state"] == s for a in state["agents"])]
    handles += [Line2D([], [], marker="s", ls="", color=OBJECT_COLORS[k], mec="black", label=f"object {k}")
                for k in ("waiting", "carried", "delivered")]
    ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def _title(reader: TraceReader, state: dict) -> str:
    proto = reader.run_config.get("protocol", "?")
    done = sum(o["status"] == "delivered" for o in state["objects"])
    return f"{proto}: step {state['step']}, {done}/{len(state['objects'])} delivered"


def render_png(reader: TraceReader, step: int, out: str) -> None:
    """The map at ``step`` as a PNG at ``out``."""
    plt = _plt()
    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    state = next(iter_states(reader, [step]))
    fig, ax = plt.subplots(figsize=(10, 4.6), dpi=110)
    draw_state(ax, scenario, state, _title(reader, state))
    fig.tight_layout()
    try:
        fig.savefig(out, metadata={"Software": None})
    except OSError as err:
        raise InputError(f"cannot write: {err.strerror or err}", source=out) from None
    finally:
        plt.close(fig)


def render_gif(reader: TraceReader, out: str, *, every: int | None = None, max_frames: int = 100,
               fps: int = 8) -> int:
    """The run as an animated GIF at ``out``: one frame every ``every`` steps; returns the frame count."""
    plt = _plt()
    from matplotlib.animation import PillowWriter

    scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")
    last = reader.summary["steps"] if reader.summary else None
    if reader.truncated_after is not None:
        last = reader.truncated_after + 1 if reader.truncated_after >= 0 else 0
    if last is None:
        raise InputError("the trace has no summary; cannot tell where the run ends", source=reader.path)
    if every is None:
        every = max(1, -(-last // max_frames))
    if every < 1:
        raise InputError(f"--every must be >= 1, got {every}", field="--every")
    steps = list(range(0, last + 1, every))
    if len(steps) > max_frames:
        raise InputError(f"{len(steps)} frames is more than {max_frames}; use a larger --every", field="--every")
    fig, ax = plt.subplots(figsize=(8, 3.8), dpi=80)
    writer = PillowWriter(fps=fps)
    try:
        with writer.saving(fig, out, dpi=80):
            for state in iter_states(reader, steps):
                draw_state(ax, scenario, state, _title(reader, state))
                writer.grab_frame()
    except OSError as err:
        raise InputError(f"cannot write: {err.strerror or err}", source=out) from None
    finally:
        plt.close(fig)
    return len(steps)
