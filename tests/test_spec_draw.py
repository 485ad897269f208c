"""``ostlab spec draw``: legible diagrams with or without Graphviz (SPEC.md R2314)."""

from __future__ import annotations

import shutil

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.drawing import compute_arc_midpoint, compute_arc_point, draw_machine, get_label
from ostlab.spec.machines import PROTOCOLS

MACHINES = [(name, m) for name, p in sorted(PROTOCOLS.items()) for m in (p.global_machine, *p.modules)
            if name in ("ccp", "hcp")]


def _expected_labels(machine):
    loops: dict = {}
    out = []
    for t in machine.transitions:
        if t.source == t.target:
            loops.setdefault(t.source, []).append(get_label(t).replace("\n", " "))
        else:
            out.append(get_label(t))
    out += ["\n".join(v) for s, v in loops.items()]
    return sorted(out)


@pytest.mark.parametrize("name,machine", MACHINES, ids=[f"{n}-{m.name}" for n, m in MACHINES])
def test_R2314_every_row_is_drawn_labels_do_not_overlap_and_names_fit(name, machine):
    """R2314: one label per transition (actions included), no two labels overlapping, names inside boxes."""
    import matplotlib.pyplot as plt

    fig = draw_machine(machine)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    texts = {t.get_text(): t for t in ax.texts}
    labels = [t for t in ax.texts if t.get_text() and t.get_text() not in machine.states
              and ":" not in t.get_text()]
    assert sorted(t.get_text() for t in labels) == _expected_labels(machine)
    assert all(t.action is None or f"/ {t.action}" in "".join(x.get_text() for x in labels)
               for t in machine.transitions)
    boxes = [t.get_bbox_patch().get_window_extent(renderer) for t in labels]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            inter_w = min(a.x1, b.x1) - max(a.x0, b.x0)
            inter_h = min(a.y1, b.y1) - max(a.y0, b.y0)
            assert inter_w <= 1 or inter_h <= 1, (labels[i].get_text(), labels[j].get_text())
    patches = [p for p in ax.patches if p.__class__.__name__ == "FancyBboxPatch"]
    for s in machine.states:
        te = texts[s].get_window_extent(renderer)
        assert any(p.get_window_extent(renderer).x0 <= te.x0 and te.x1 <= p.get_window_extent(renderer).x1
                   for p in patches), s
    plt.close(fig)


def test_R2314_labels_sit_on_their_own_arcs():
    """R2314: the label point is on the drawn curve (matplotlib's arc3), not the straight-line midpoint."""
    p0, p1 = (0.0, 0.0), (4.0, 0.0)
    assert compute_arc_point(p0, p1, 0.3, 0.5) == compute_arc_midpoint(p0, p1, 0.3)
    assert compute_arc_midpoint(p0, p1, 0.3) != (2.0, 0.0)  # negative control: the chord's midpoint is off the arc
    from matplotlib.patches import ConnectionStyle

    path = ConnectionStyle.Arc3(rad=0.3)(p0, p1, shrinkA=0, shrinkB=0)  # matplotlib's own curve: start, control point, end
    (cx, cy) = path.vertices[1]
    want = (0.25 * p0[0] + 0.5 * cx + 0.25 * p1[0], 0.25 * p0[1] + 0.5 * cy + 0.25 * p1[1])
    assert compute_arc_midpoint(p0, p1, 0.3) == pytest.approx(want)


@pytest.mark.parametrize("graphviz", [False, True])
def test_R2314_spec_draw_writes_dot_and_png_with_and_without_graphviz(tmp_path, graphviz):
    """R2314: DOT and PNG for every machine, with Graphviz (where installed) or matplotlib."""
    if graphviz and not shutil.which("dot"):
        pytest.skip("Graphviz is not installed (apt-get install -y graphviz); .ci/run installs it where it can")
    args = ["spec", "draw", "--protocol", "hcp", "--out", str(tmp_path)] + ([] if graphviz else ["--no-graphviz"])
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 4 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert len(list(tmp_path.glob("*.dot"))) == 4
    bad = CliRunner().invoke(cli, ["spec", "draw", "--out", "/proc/x/y"])
    assert bad.exit_code == 2 and bad.output.count("\n") == 1
