"""Drawing state machines with matplotlib when Graphviz is absent (``ostlab spec draw``)."""

from __future__ import annotations

import math

from .spec.machines import Machine

__all__ = ["draw_machine_png"]


def draw_machine_png(machine: Machine, path: str) -> None:
    """Draw ``machine`` as a circle of states with labelled arrows and save a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(machine.states)
    pos = {s: (math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)) for k, s in enumerate(machine.states)}
    fig, ax = plt.subplots(figsize=(9, 9), dpi=100)
    ax.set_axis_off()
    ax.set_title(f"{machine.name}: initial {machine.initial}, final {', '.join(machine.final)}")
    for s, (x, y) in pos.items():
        ax.add_patch(plt.Circle((x, y), 0.16, fill=False, lw=2.5 if s == machine.initial else 1.2))
        if s in machine.final:
            ax.add_patch(plt.Circle((x, y), 0.135, fill=False, lw=1.0))
        ax.text(x, y, s, ha="center", va="center", fontsize=8)
    for k, t in enumerate(machine.transitions):
        (x0, y0), (x1, y1) = pos[t.source], pos[t.target]
        label = t.event + (f"\n[{t.guard}]" if t.guard else "")
        if t.source == t.target:
            ax.annotate("", xy=(x0 + 0.12, y0 + 0.12), xytext=(x0 - 0.12, y0 + 0.12),
                        arrowprops=dict(arrowstyle="->", connectionstyle="arc3,rad=-1.6"))
            ax.text(x0, y0 + 0.32 + 0.06 * (k % 3), label, ha="center", fontsize=6)
            continue
        dx, dy = x1 - x0, y1 - y0
        d = math.hypot(dx, dy) or 1.0
        ux, uy = dx / d, dy / d
        ax.annotate("", xy=(x1 - 0.17 * ux, y1 - 0.17 * uy), xytext=(x0 + 0.17 * ux, y0 + 0.17 * uy),
                    arrowprops=dict(arrowstyle="->", connectionstyle="arc3,rad=0.15"))
        ax.text((x0 + x1) / 2 - 0.08 * uy, (y0 + y1) / 2 + 0.08 * ux, label, ha="center", fontsize=6)
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-1.5, 1.5)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
