"""Drawing state machines with matplotlib when Graphviz is absent (``ostlab spec draw``, SPEC.md R2314).

The layout follows Graphviz's ``rankdir=LR``: states in columns by their distance from the initial
state (breadth first, in table order), each state a box sized to its name (bold: initial; double:
final).  Every transition is an arc labelled ``event [guard] / action`` exactly as in the DOT file;
the label sits on the arc's own midpoint, and parallel transitions between two states bend by
different amounts so that neither arcs nor labels coincide.  The picture is cropped to what is
drawn and has no timestamp.
"""

from __future__ import annotations

import io

from .spec.machines import Machine

__all__ = ["draw_machine_png", "compute_layout", "get_label", "compute_arc_midpoint", "compute_arc_point"]

COLUMN = 4.2  # data units between columns
ROW = 1.9     # between states of one column


def get_label(t) -> str:
    """R2314: a transition's label, as in the DOT file (event, [guard], / action)."""
    return t.event + (f" [{t.guard}]" if t.guard else "") + (f"\n/ {t.action}" if t.action else "")


def compute_layout(machine: Machine) -> dict[str, tuple[float, float]]:
    """R2314: state positions: column = breadth-first distance from the initial state, rows in table order."""
    depth = {machine.initial: 0}
    queue = [machine.initial]
    while queue:
        s = queue.pop(0)
        for t in machine.transitions:
            if t.source == s and t.target not in depth:
                depth[t.target] = depth[s] + 1
                queue.append(t.target)
    last = max(depth.values(), default=0)
    for s in machine.states:  # unreachable states get a column of their own
        if s not in depth:
            depth[s] = last + 1
    columns: dict[int, list[str]] = {}
    for s in machine.states:
        columns.setdefault(depth[s], []).append(s)
    pos = {}
    for c, names in columns.items():
        for r, s in enumerate(names):
            pos[s] = (c * COLUMN, ((len(names) - 1) / 2 - r) * ROW)
    return pos


def compute_arc_midpoint(p0, p1, rad: float) -> tuple[float, float]:
    """R2314: the midpoint of matplotlib's ``arc3,rad`` curve from p0 to p1 (a quadratic Bezier).

    >>> compute_arc_midpoint((0, 0), (2, 0), 0.5)
    (1.0, -0.5)
    """
    (x0, y0), (x1, y1) = p0, p1
    dx, dy = x1 - x0, y1 - y0
    return ((x0 + x1) / 2 + 0.5 * rad * dy, (y0 + y1) / 2 - 0.5 * rad * dx)


def compute_arc_point(p0, p1, rad: float, t: float) -> tuple[float, float]:
    """R2314: the point at parameter ``t`` of matplotlib's ``arc3,rad`` curve from p0 to p1."""
    (x0, y0), (x1, y1) = p0, p1
    dx, dy = x1 - x0, y1 - y0
    cx, cy = (x0 + x1) / 2 + rad * dy, (y0 + y1) / 2 - rad * dx
    u = 1 - t
    return (u * u * x0 + 2 * u * t * cx + t * t * x1, u * u * y0 + 2 * u * t * cy + t * t * y1)


def _overlap(a, b) -> float:
    """The area two label or state boxes (centre x, y, half width, half height) share."""
    w = min(a[0] + a[2], b[0] + b[2]) - max(a[0] - a[2], b[0] - b[2])
    h = min(a[1] + a[3], b[1] + b[3]) - max(a[1] - a[3], b[1] - b[3])
    return w * h if w > 0 and h > 0 else 0.0


#: R2314: where along its own arc a label may sit, in order of preference (0.5: the midpoint).
LABEL_POSITIONS = (0.5, 0.4, 0.6, 0.45, 0.55, 0.35, 0.65, 0.3, 0.7, 0.25, 0.75, 0.2, 0.8)


def draw_machine_png(machine: Machine) -> bytes:
    """R2314: ``machine`` as a PNG (bytes): boxed states in columns, labelled arcs, nothing dropped."""
    import matplotlib.pyplot as plt

    fig = draw_machine(machine)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None}, bbox_inches="tight", pad_inches=0.15)
    plt.close(fig)
    return buf.getvalue()


def draw_machine(machine: Machine):
    """R2314: the matplotlib figure of ``machine`` (see :func:`draw_machine_png`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    pos = compute_layout(machine)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    width = max(xs) - min(xs) + 4.0
    height = max(ys) - min(ys) + 4.5
    scale = 0.95  # inches per data unit
    fig = plt.figure(figsize=(width * scale, height * scale), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_xlim(min(xs) - 2.0, max(xs) + 2.0)
    ax.set_ylim(min(ys) - 2.25, max(ys) + 2.25)
    ax.set_aspect("equal")
    patches = {}
    half_h = 0.28
    for s, (x, y) in pos.items():
        half_w = 0.085 * len(s) + 0.25  # the box fits the name (fontsize 9)
        box = FancyBboxPatch((x - half_w, y - half_h), 2 * half_w, 2 * half_h, boxstyle="round,pad=0.02,rounding_size=0.2",
                             fc="#f5f9ff", ec="black", lw=2.2 if s == machine.initial else 1.0, zorder=3)
        ax.add_patch(box)
        if s in machine.final:
            ax.add_patch(FancyBboxPatch((x - half_w + 0.06, y - half_h + 0.06), 2 * half_w - 0.12, 2 * half_h - 0.12,
                                        boxstyle="round,pad=0.02,rounding_size=0.15", fc="none", ec="black", lw=0.8,
                                        zorder=4))
        ax.text(x, y, s, ha="center", va="center", fontsize=9, zorder=5)
        patches[s] = (box, half_w)
    x0, y0 = pos[machine.initial]
    ax.annotate("", xy=(x0 - patches[machine.initial][1], y0), xytext=(x0 - patches[machine.initial][1] - 0.6, y0),
                arrowprops=dict(arrowstyle="-|>", lw=1.2, color="black"), zorder=2)
    ax.plot([x0 - patches[machine.initial][1] - 0.6], [y0], "o", ms=4, color="black")
    placed = [(x, y, patches[n][1], half_h) for n, (x, y) in pos.items()]
    ax.apply_aspect()
    renderer = fig.canvas.get_renderer()
    unit = ax.transData.transform((1, 0))[0] - ax.transData.transform((0, 0))[0]  # pixels per data unit

    def _extent(label: str) -> tuple[float, float]:
        """The label's half width and half height in data units, measured, with its box's padding."""
        probe = ax.text(0, 0, label, fontsize=6.5, ha="center", va="center")
        e = probe.get_window_extent(renderer)
        probe.remove()
        return (e.width / 2 + 4) / unit, (e.height / 2 + 4) / unit

    seen: dict[tuple[str, str], int] = {}
    label_box = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.75", "lw": 0.5, "alpha": 0.95}
    # R2314: a state's self-transitions share one loop; its label lists them all, one per line
    for s in machine.states:
        rows = [t for t in machine.transitions if t.source == s and t.target == s]
        if not rows:
            continue
        x, y = pos[s]
        label = "\n".join(get_label(t).replace("\n", " ") for t in rows)
        hw, hh = _extent(label)
        best = None
        for side in (1, -1):
            for shift in (0.0, -0.6, 0.6):
                here = (x + shift * hw, y + side * (half_h + 0.5 + hh), hw, hh)
                cost = sum(_overlap(here, o) for o in placed)
                if best is None or cost < best[0] - 1e-12:
                    best = (cost, side, here)
        _, side, here = best
        edge = y + side * half_h
        ax.add_patch(FancyArrowPatch((x - 0.3, edge), (x + 0.3, edge), connectionstyle=f"arc3,rad={-1.5 * side}",
                                     arrowstyle="-|>", mutation_scale=9, lw=0.9, color="0.25", zorder=2))
        placed.append(here)
        ax.text(here[0], here[1], label, ha="center", va="center", fontsize=6.5, zorder=6, bbox=label_box)
    for t in machine.transitions:
        if t.source == t.target:
            continue
        label = get_label(t)
        pair = tuple(sorted((t.source, t.target)))
        k = seen.get(pair, 0)
        seen[pair] = k + 1
        p0, p1 = pos[t.source], pos[t.target]
        # R2314: the k-th transition of a pair bends further; opposite directions bend to opposite sides
        same_column = abs(p0[0] - p1[0]) < 1e-9
        far = abs(p0[0] - p1[0]) > COLUMN + 1e-9
        rad = (0.35 if (same_column or far) else 0.12) + 0.28 * k
        arc = FancyArrowPatch(p0, p1, connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>", mutation_scale=10,
                              lw=0.9, color="0.25", patchA=patches[t.source][0], patchB=patches[t.target][0],
                              shrinkA=1, shrinkB=1, zorder=2)
        ax.add_patch(arc)
        # R2314: the label sits on its own arc, at the first place that covers no other label or state
        hw, hh = _extent(label)
        best = None
        for t_ in LABEL_POSITIONS:
            mx, my = compute_arc_point(p0, p1, rad, t_)
            here = (mx, my, hw, hh)
            cost = sum(_overlap(here, o) for o in placed)
            if best is None or cost < best[0] - 1e-12:
                best = (cost, here)
            if cost == 0:
                break
        choice = best[1]
        placed.append(choice)
        ax.text(choice[0], choice[1], label, ha="center", va="center", fontsize=6.5, zorder=6, bbox=label_box)
    title = f"{machine.name}: initial {machine.initial}, final {', '.join(machine.final) or '-'}"
    ax.text(min(xs) - 1.9, max(ys) + 2.15, title, ha="left", va="top", fontsize=10)
    return fig
