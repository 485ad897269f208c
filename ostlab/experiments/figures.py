"""Figures of the experiment report: error bars, y from 0, the paper's numbers overlaid (R1981).

Each figure is written as PNG, SVG and PDF with no date or software stamp and fixed SVG ids, so
the same data give the same bytes.
"""

from __future__ import annotations

import io
from pathlib import Path

__all__ = ["FORMATS", "plot_lines", "plot_heatmap"]

#: R1981: the formats every figure is written in.
FORMATS = ("png", "svg", "pdf")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "ostlab"
    plt.rcParams["svg.fonttype"] = "none"
    return plt


def _save(fig, stem: Path, write, formats=FORMATS) -> None:
    meta = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None},
            "pdf": {"CreationDate": None, "Producer": None, "Creator": None}}
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, metadata=meta[fmt])
        write(stem.with_suffix("." + fmt), buf.getvalue())


def plot_lines(stem: Path, series: dict[str, list[tuple[float, float, float, float]]], title: str, ylabel: str,
               write, overlay: dict[str, list[tuple[float, float]]] | None = None, hline: tuple[float, str] | None = None,
               formats=FORMATS) -> None:
    """R1981: lines with 95% CI error bars (points (x, mean, lo, hi)), y from 0; ``overlay``: the paper's points."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    markers = "os^dvx*"
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, pts) in enumerate(series.items()):
        if not pts:
            continue
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        err = [[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]]
        ax.errorbar(xs, ys, yerr=err, marker=markers[k % len(markers)], ms=3.5, capsize=2.5, lw=1.2,
                    color=colours[k % len(colours)], label=label)
    for k, (label, pts) in enumerate((overlay or {}).items()):
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], ls="none", marker="x", ms=7, mew=1.6,
                    color=colours[k % len(colours)], label=label)
    if hline is not None:
        ax.axhline(hline[0], ls="--", lw=1, color="grey")
        ax.annotate(hline[1], (0.01, hline[0]), xycoords=("axes fraction", "data"), va="bottom", fontsize=8,
                    color="grey")
    ax.set_ylim(bottom=0)
    ax.set_xlim(left=0)
    ax.set_xlabel("Number of objects M")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    _save(fig, stem, write, formats)
    plt.close(fig)


def plot_heatmap(stem: Path, panels: dict[str, tuple[list[int], list[int], list[list[float | None]]]], title: str,
                 write, formats=FORMATS) -> None:
    """R1981: ours / paper per Table 1 cell, one panel per reading (blank: the paper's cell is unreadable)."""
    import numpy as np

    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels) + 1, 4.2), dpi=120, squeeze=False)
    im = None
    for ax, (name, (rows, cols, vals)) in zip(axes[0], panels.items()):
        arr = np.array([[np.nan if v is None else v for v in r] for r in vals], dtype=float)
        im = ax.imshow(arr, cmap="RdBu_r", vmin=0.7, vmax=1.3, aspect="auto")
        ax.set_xticks(range(len(cols)), [f"N={c}" for c in cols])
        ax.set_yticks(range(len(rows)), [f"M={r}" for r in rows])
        for i, r in enumerate(vals):
            for j, v in enumerate(r):
                if v is not None:
                    ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=8)
        ax.set_title(name, fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="ours / paper")
    fig.suptitle(title, fontsize=10)
    _save(fig, stem, write, formats)
    plt.close(fig)
