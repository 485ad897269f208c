"""The viewer's data and page, and the static pictures (spec/TRACE.md R1250-R1258, SPEC.md chapter 23).

The browser half (the page's world against ``replay --at`` in Chromium) is tests/test_view_browser.py.
"""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from ostlab.cli import cli
from ostlab.traces import open_trace
from ostlab.traces.render import get_gif_steps, get_legend_handles, get_picture_format
from ostlab.traces.state import iter_states
from ostlab.traces.view import (build_view_data, compute_breakpoints, compute_differing_events,
                                compute_gantt_bars, compute_view_page, get_position_at, get_world_at)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A small map (9 x 3, as the model checker's), a 40 x 20 run, and that run with a crash."""
    d = tmp_path_factory.mktemp("viewdata")
    out = {}
    for name, n, m, w, h in (("small", 3, 2, 9, 3), ("mid", 4, 6, 40, 20)):
        scen = d / f"{name}.json"
        assert invoke("scenario", "generate", "-n", n, "-m", m, "-s", 1, "--width", w, "--height", h,
                      "--out", scen).exit_code == 0
        out[name] = str(d / f"{name}.mcap")
        assert invoke("run", scen, "--engine", "step", "--trace", out[name]).exit_code == 0
    out["crash"] = str(d / "crash.mcap")
    r = invoke("run", d / "mid.json", "--engine", "step", "--crash", "1@12", "--trace", out["crash"])
    assert r.exit_code in (0, 1), r.output
    out["hcp"] = str(d / "hcp.mcap")
    r = invoke("run", d / "mid.json", "--engine", "step", "--protocol", "hcp", "--trace", out["hcp"])
    assert r.exit_code in (0, 1), r.output
    out["dir"] = d
    return out


# ---- the encoding (TRACE.md R1251) ----------------------------------------------------------

KING_MOVES = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]


@given(st.lists(st.sampled_from(KING_MOVES), min_size=1, max_size=60), st.integers(0, 50))
def test_R1251_breakpoints_give_every_position_exactly(moves, start):
    """R1251: integer interpolation between breakpoints reproduces every step's position."""
    path = [(0, 0)]
    for dx, dy in moves:
        path.append((path[-1][0] + dx, path[-1][1] + dy))
    points = compute_breakpoints(path, start)
    assert all(get_position_at(points, start + k) == list(p) for k, p in enumerate(path))
    assert len(points) <= len(path) + 1


def test_R1251_negative_control_dropping_a_breakpoint_is_caught():
    """R1251 negative control: an encoding that keeps only the ends misplaces a turning walk."""
    path = [(0, 0), (1, 1), (2, 2), (2, 3), (2, 4)]
    wrong = [[0, 0, 0], [4, 2, 4]]
    assert any(get_position_at(wrong, k) != list(p) for k, p in enumerate(path))
    assert all(get_position_at(compute_breakpoints(path), k) == list(p) for k, p in enumerate(path))


@pytest.mark.parametrize("name", ["small", "mid", "crash", "hcp"])
def test_R1251_decoded_world_equals_the_state_at_every_step(runs, name):
    """R1251, R2302: the data decodes to R1215's state at every step of the run."""
    with open_trace(runs[name]) as reader:
        data = build_view_data(reader)
        last = data["last"]
        states = list(iter_states(reader, list(range(last + 1))))
    assert len(states) == last + 1
    for k, state in enumerate(states):
        assert get_world_at(data, k) == state, k


def test_R1252_log_rows_are_every_event_in_order(runs):
    """R1252: one row per event of the trace, in file order, with its step, channel and agent."""
    with open_trace(runs["mid"]) as reader:
        data = build_view_data(reader)
        events = list(reader.events())
    assert len(data["events"]) == len(events)
    for row, (topic, step, rec) in zip(data["events"], events):
        assert row[0] == step and data["channels"][row[1]] == topic
        if topic == "keyframe":  # the counts only (the whole state is replay --at's)
            assert row[3] == {"agents": len(rec["agents"]), "objects": len(rec["objects"])}
        else:  # the record itself, without its step: the JSON a click away is the trace's
            assert row[3] == {k: v for k, v in rec.items() if k != "step"}
        if isinstance(rec, dict) and isinstance(rec.get("agent"), int):
            assert row[2] == rec["agent"]


def test_R1253_flights_follow_sends_and_deliveries(runs):
    """R1253: a copy is in flight from the step after its send through its delivery step."""
    with open_trace(runs["mid"]) as reader:
        data = build_view_data(reader)
        sent = {r["id"]: (s, r) for t, s, r in reader.events(("message_sent",))}
        got = {(r["id"], r["to"]): s for t, s, r in reader.events(("message_delivered",))}
    assert data["flights"]
    for first, last, src, to, _kind in data["flights"]:
        assert first <= last
    n = sum(1 for (mid, to), s in got.items() if s > sent[mid][0])
    assert len(data["flights"]) >= n


def test_R1256_gantt_bars_are_maximal_runs_of_one_activity(runs):
    """R1256: bars do not overlap per agent, have positive length, and adjacent equal bars are merged."""
    with open_trace(runs["mid"]) as reader:
        data = build_view_data(reader)
    bars = data["bars"]
    kinds = data["gantt_kinds"]
    assert {kinds[b[3]] for b in bars} >= {"search", "carry"}
    by_agent: dict = {}
    for b in bars:
        assert b[2] > b[1]
        by_agent.setdefault(b[0], []).append(b)
    for rows in by_agent.values():
        for x, y in zip(rows, rows[1:]):
            assert x[2] <= y[1]
            assert not (x[2] == y[1] and x[3] == y[3] and x[4] == y[4])
    # negative control: unmerged rows (one per change) would give adjacent equal bars
    raw = compute_gantt_bars([{"rows": [[0, 0, 0, 0, 0, None, 0, 0, 0], [5, 0, 0, 0, 0, None, 0, 1, 0]]}], 9,
                             ["SWEEPING"])
    assert raw == [[0, 0, 9, 0, None]]


def test_R1258_differing_rows_pair_the_kth_event_of_a_channel_per_step():
    """R1258 (R1219): rows are compared k-th against k-th within (step, channel); extras differ."""
    a = {"events": [[0, 2, 0, "x"], [0, 2, 1, "y"], [1, 3, 0, "z"]], "_raw": ["x", "y", "z"]}
    b = {"events": [[0, 2, 0, "x"], [0, 2, 1, "Y"], [1, 3, 0, "z"], [1, 3, 0, "w"]], "_raw": ["x", "Y", "z", "w"]}
    assert compute_differing_events(a, b) == ([1], [1, 3])
    assert compute_differing_events(a, a) == ([], [])


# ---- the page (SPEC.md chapter 23) ------------------------------------------------------------

def test_R2306_the_page_is_self_contained_and_deterministic(runs):
    """R2306, R1250: one file, nothing fetched (no URL, no external script, style or image), same bytes twice;
    the data is the ostlab-view/1 object in its script element, with the pictures' colours (R1254)."""
    page = compute_view_page(runs["mid"])
    assert page == compute_view_page(runs["mid"])
    assert "<script src" not in page and "<link" not in page and "@import" not in page
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:|//)", page)
    assert "default-src 'none'" in page  # the page may not fetch anything, even by mistake
    data = json.loads(re.search(r'<script type="application/json" id="ostlab-data">(.*?)</script>', page,
                                re.S).group(1))
    assert data["format"] == "ostlab-view/2" and len(data["traces"]) == 1
    from ostlab.traces.foxglove import OBJECT_COLORS, STATE_COLORS

    assert data["style"]["states"] == {k: list(v) for k, v in STATE_COLORS.items()}
    assert data["style"]["objects"] == {k: list(v) for k, v in OBJECT_COLORS.items()}


def test_R2306_view_command_writes_the_page_and_refuses_bad_outputs(runs, tmp_path):
    """R2306, R1257: ``ostlab view`` writes HTML at --out; other names are exit 2; with two traces the
    divergence is ``ostlab diff``'s."""
    out = tmp_path / "p.html"
    r = invoke("view", runs["mid"], "--out", out)
    assert r.exit_code == 0 and out.read_text().startswith("<!DOCTYPE html>")
    bad = invoke("view", runs["mid"], "--out", tmp_path / "p.txt")
    assert bad.exit_code == 2 and "html" in bad.output and not (tmp_path / "p.txt").exists()
    mine = tmp_path / "mine.html"
    mine.write_text("the user's page")
    r = invoke("view", runs["mid"], "--out", mine)
    assert r.exit_code == 2 and mine.read_text() == "the user's page"
    assert invoke("view", runs["mid"], "--out", mine, "--force").exit_code == 0
    assert invoke("view", tmp_path / "nope.mcap").exit_code == 2
    r = invoke("view", runs["mid"], runs["crash"], "--out", tmp_path / "two.html")
    assert r.exit_code == 0
    data = json.loads(re.search(r'id="ostlab-data">(.*?)</script>', (tmp_path / "two.html").read_text(),
                                re.S).group(1))
    report = json.loads(invoke("diff", runs["mid"], runs["crash"], "--json").output)
    assert data["divergence"]["step"] == report["first_divergence"]["step"]
    assert data["divergence"]["index"] == report["first_divergence"]["index"]
    assert data["differing"][0] or data["differing"][1]


def test_R1251_page_size_grows_with_events_not_steps(runs):
    """R1251: the embedded data is bounded by the events and changes, not by steps x agents."""
    with open_trace(runs["mid"]) as reader:
        data = build_view_data(reader)
        n_events = sum(reader.channel_counts().get(t, 0) for t in data["channels"])
    positions = sum(len(a["points"]) for a in data["agents"]) + sum(len(o["points"]) for o in data["objects"])
    assert positions < (data["last"] + 1) * (len(data["agents"]) + len(data["objects"]))
    size = len(json.dumps(data, separators=(",", ":")))
    assert size < 400 * n_events + 200 * positions + 20_000


# ---- pictures (SPEC.md R2310-R2313) ---------------------------------------------------------

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "svg": b"<?xml", "pdf": b"%PDF", "gif": b"GIF8"}


@pytest.mark.parametrize("ext", ["png", "svg", "pdf"])
def test_R2311_render_and_gantt_write_png_svg_pdf_deterministically(runs, tmp_path, ext):
    """R2311, R2312: each format has its own bytes, the same on every run."""
    for opt in ("--render", "--gantt"):
        files = []
        for k in (1, 2):
            f = tmp_path / f"{opt[2:]}{k}.{ext}"
            args = ["replay", runs["small"], "--render", "3", "--out", f] if opt == "--render" else \
                ["replay", runs["small"], "--gantt", f]
            r = invoke(*args)
            assert r.exit_code == 0, r.output
            files.append(f.read_bytes())
        assert files[0].startswith(MAGIC[ext]) and files[0] == files[1]


@pytest.mark.parametrize("name", ["f.jpg", "f.webp", "noext", "f.xyz", "f.PNG.txt"])
def test_R2311_other_picture_names_are_refused_in_one_line(runs, tmp_path, name):
    """R2311: an extension that is not .png, .svg or .pdf (or none) is exit 2, one line, nothing written."""
    for args in (["--render", "3", "--out"], ["--gantt"]):
        r = CliRunner().invoke(cli, ["replay", runs["small"], *args, str(tmp_path / name)])
        assert r.exit_code == 2 and r.output.count("\n") == 1 and "one of .png, .svg, .pdf" in r.output
    r = CliRunner().invoke(cli, ["replay", runs["small"], "--gif", str(tmp_path / "g.txt")])
    assert r.exit_code == 2 and "must be .gif" in r.output
    assert list(tmp_path.iterdir()) == []
    assert get_picture_format("A.SVG") == "svg"


def test_R2310_legend_names_every_mark():
    """R2310: rings, crosses, object-to-destination lines, crashed agents and all states are in the legend."""
    labels = [h.get_label() for h in get_legend_handles(["SEARCHING", "OFFERING"])]
    for want in ("carried group", "destination", "object to destination", "crashed agent", "SEARCHING",
                 "OFFERING", "object waiting", "object carried", "object delivered", "base", "subarea number"):
        assert want in labels


def test_R2310_small_maps_are_not_clipped_and_numbers_sit_outside(runs):
    """R2310: on a 9 x 3 map the outline lies inside the axes and subarea numbers outside the outline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ostlab.spec.scenario import parse_scenario
    from ostlab.traces.render import draw_state

    with open_trace(runs["small"]) as reader:
        scen = parse_scenario(reader.scenario_json)
        state = next(iter_states(reader, [3], with_down=True))
    fig, ax = plt.subplots()
    draw_state(ax, scen, state)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    w, h = scen.area.width, scen.area.height
    assert x0 < -0.5 - 0.5 and x1 > w - 0.5 + 0.5 and y0 < -0.5 - 0.5 and y1 > h - 0.5 + 0.5
    numbers = [t for t in ax.texts if t.get_text().isdigit() and t.xyann == (0, 2) or t.xyann == (0, -2)]
    assert len(numbers) == len(scen.subareas)
    plt.close(fig)


def test_R2313_the_gif_ends_with_the_final_state(runs, tmp_path):
    """R2313: frames every --every steps and the final state last, whatever --every is."""
    from PIL import Image

    assert get_gif_steps(10, 3, 100) == [0, 3, 6, 9, 10]
    with open_trace(runs["small"]) as reader:
        last = reader.summary["steps"]
    gif = tmp_path / "run.gif"
    r = invoke("replay", runs["small"], "--gif", gif, "--every", 7)
    assert r.exit_code == 0 and gif.read_bytes().startswith(MAGIC["gif"])
    steps = get_gif_steps(last, 7, 100)
    assert steps[-1] == last and Image.open(gif).n_frames == len(steps)
    assert f"({len(steps)} frames)" in r.output


def test_R2313_a_truncated_trace_whose_summary_was_read_ends_at_the_summary_step(runs, tmp_path):
    """R2313, R1212: a trace cut after its summary event (its footer lost) ends at the summary's step count,
    in the GIF, the viewer and ``ostlab.Trace.last_step`` alike (the GIF once asked for the step after it)."""
    from PIL import Image

    import ostlab

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(open(runs["small"], "rb").read()[:-1])  # the footer's magic lost: truncated (R1212)
    with open_trace(runs["small"]) as whole, open_trace(cut) as reader:
        last = whole.summary["steps"]
        assert reader.truncated_after == last
    gif = tmp_path / "cut.gif"
    r = invoke("replay", cut, "--gif", gif, "--every", 7)
    assert r.exit_code == 0, r.output
    assert Image.open(gif).n_frames == len(get_gif_steps(last, 7, 100))
    with ostlab.open_trace(cut) as t:
        assert t.last_step == last and f"last step {last}" in repr(t)
    info = invoke("replay", cut)  # R1230: its run is complete, only the file's end is lost
    assert info.exit_code == 0 and "the summary was read: the run is complete" in info.stdout
    assert "cut short" not in info.stdout
    from ostlab.traces.state import find_last_step

    with open_trace(cut) as reader:
        assert find_last_step(reader) == last


def test_R2313_a_trace_without_a_complete_step_has_no_last_state(runs, tmp_path):
    """R2313, R1212: a trace cut inside its first step has no final state: a one-line error (exit 2),
    and its ``repr`` says so rather than raising."""
    import ostlab
    from ostlab.spec.errors import InputError

    cut = tmp_path / "first.mcap"
    cut.write_bytes(open(runs["small"], "rb").read()[:3000])
    r = invoke("replay", cut, "--gif", tmp_path / "first.gif")
    assert r.exit_code == 2 and r.output.count("\n") <= 2 and "Traceback" not in r.output
    with ostlab.open_trace(cut) as t:
        assert "no complete step" in repr(t)
        with pytest.raises(InputError, match="cut before the end of its first step"):
            t.last_step


@pytest.mark.parametrize("last", [0, 1, 99, 100, 101, 1000, 12345])
def test_R2313_without_every_the_gif_has_at_most_100_frames(last):
    """R2313: without --every, N is chosen so the GIF has at most 100 frames: 0, N, 2N, ... and the
    final state last, for a run of any length."""
    steps = get_gif_steps(last, None, 100)
    assert 1 <= len(steps) <= 100 and steps[0] == 0 and steps[-1] == last
    every = steps[1] - steps[0] if len(steps) > 1 else 1
    assert all(b - a == every for a, b in zip(steps, steps[1:-1]))
    assert len(get_gif_steps(last, None, 10)) <= 10


def test_R2301_a_crashed_agent_is_shown_crashed(runs, tmp_path):
    """R2301: the picture of a crashed agent says so (not its last module state)."""
    with open_trace(runs["crash"]) as reader:
        state = next(iter_states(reader, [20], with_down=True))
    assert state["down"] == [1]
    from ostlab.traces.render import _title

    with open_trace(runs["crash"]) as reader:
        assert "crashed: 1" in _title(reader, state)


@given(st.lists(st.sampled_from(KING_MOVES), min_size=0, max_size=40), st.integers(0, 9))
def test_R1251_streamed_breakpoints_equal_the_batch_ones(moves, start):
    """R1251: the viewer's streaming encoder gives the same breakpoints as compute_breakpoints."""
    from ostlab.traces.view import _Breakpoints

    path = [(3, 3)]
    for dx, dy in moves:
        path.append((path[-1][0] + dx, path[-1][1] + dy))
    b = _Breakpoints()
    for k, p in enumerate(path):
        b.add(start + k, p)
    assert b.finish() == compute_breakpoints(path, start)


def test_R1212_R1250_a_truncated_trace_is_shown_up_to_its_readable_end(runs, tmp_path):
    """R1212, R1250: a cut trace is viewed on its readable prefix; the steps after its last event (move
    phases alone) are reconstructed one by one, the same as asked singly."""
    from ostlab.recording import record_run, request_from_trace
    from ostlab.traces import get_state_at

    with open_trace(runs["mid"]) as reader:  # (an ostlab-trace/2 run this small is one chunk: re-record in small ones)
        request = request_from_trace(reader)
    record_run(request, str(tmp_path / "chunked.mcap"), chunk_size=4096)
    data = open(tmp_path / "chunked.mcap", "rb").read()
    cut = tmp_path / "cut.mcap"
    for frac in (2, 3, 4, 6, 8):  # the first cut that loses the summary event
        cut.write_bytes(data[: len(data) // frac])
        with open_trace(str(cut)) as reader:
            if reader.summary is None and reader.truncated_after is not None and reader.truncated_after > 10:
                break
    else:
        pytest.fail("no cut of the trace loses its summary")
    with open_trace(str(cut)) as reader:
        view = build_view_data(reader)
        last = view["last"]
        assert last == reader.truncated_after + 1
        tail = list(iter_states(reader, list(range(max(0, last - 30), last + 1))))
        assert [s["step"] for s in tail] == list(range(max(0, last - 30), last + 1))
        for k in (0, last // 2, last - 1, last):
            assert get_world_at(view, k) == get_state_at(reader, k)
    assert invoke("view", cut, "--out", tmp_path / "cut.html").exit_code == 0


# ---- speed without a second encoding (TRACE.md R1250, SPEC.md R2319) --------------------------

@given(st.lists(st.tuples(st.sampled_from(KING_MOVES), st.integers(1, 6)), min_size=0, max_size=25),
       st.integers(0, 9))
def test_R1250_breakpoints_given_only_where_a_thing_moves_equal_the_per_step_ones(walk, start):
    """R1250, R1251: feeding the encoder only the steps where something can have moved (the others held
    still) gives the breakpoints of the whole per-step path."""
    from ostlab.traces.view import _Breakpoints

    path = [(2, 2)]
    for (dx, dy), n in walk:
        path.append((path[-1][0] + dx, path[-1][1] + dy))
        path += [path[-1]] * n  # then stand still n steps
    b = _Breakpoints()
    for k, p in enumerate(path):
        if k == 0 or p != path[k - 1]:
            b.add(start + k, p)
    assert b.finish(start + len(path) - 1) == compute_breakpoints(path, start)


@pytest.mark.parametrize("name", ["mid", "hcp"])
def test_R1250_negative_control_objects_looked_at_only_at_keyframes_go_astray(runs, name, monkeypatch):
    """R1250: an encoder that looks at an object only at keyframes (ignoring carried objects and object
    events) misplaces carried objects: the decoding comparison of R1251 catches it."""
    from ostlab.traces import view as view_mod

    original = view_mod._Tracks._add_objects

    def keyframes_only(self, state, k):
        if state["objects"] is not self.objects_list:
            original(self, state, k)

    monkeypatch.setattr(view_mod._Tracks, "_add_objects", keyframes_only)
    with open_trace(runs[name]) as reader:
        data = build_view_data(reader)
        states = list(iter_states(reader, list(range(data["last"] + 1))))
    assert any(get_world_at(data, k) != s for k, s in enumerate(states))


@pytest.mark.parametrize("name", ["small", "mid", "crash", "hcp"])
def test_R2319_gantt_data_equals_the_viewers_bars(runs, name):
    """R2319: --gantt's own data (agent states at the event steps only) has the viewer's bars and tasks."""
    from ostlab.traces.view import build_gantt_data

    with open_trace(runs[name]) as reader:
        full = build_view_data(reader)
        chart = build_gantt_data(reader)
    assert chart["bars"] == full["bars"] and chart["planned"] == full["planned"] and chart["bars"]
    assert chart["summary"] == full["summary"] and chart["last"] == full["last"]
    assert "events" not in chart and "objects" not in chart  # nothing the chart does not draw


def test_R2319_negative_control_without_the_step_after_each_event_bars_shift(runs, monkeypatch):
    """R2319: a state changed by a step's events shows at the step after it; sampling the event steps
    alone would start every bar one step late."""
    from ostlab.traces import view as view_mod

    with open_trace(runs["mid"]) as reader:
        want = build_view_data(reader)["bars"]
    real = view_mod.iter_states
    monkeypatch.setattr(view_mod, "iter_states",
                        lambda reader, steps, **kw: real(reader, [s for s in steps if s % 2 == 0], **kw))
    with open_trace(runs["mid"]) as reader:
        assert view_mod.build_gantt_data(reader)["bars"] != want


# ---- labels (SPEC.md R2317) ------------------------------------------------------------------

def _overlaps(a, b):
    return min(a[2], b[2]) - max(a[0], b[0]) > 0.5 and min(a[3], b[3]) - max(a[1], b[1]) > 0.5


def test_R2317_labels_of_agents_standing_close_take_free_places():
    """R2317: a crowd of agents in and around one cell: one label per group, none covering another, a
    subarea number or a group's marks; the old fixed offset (up and to the right) overlapped them."""
    from ostlab.traces.render import compute_label_groups, compute_label_places

    pts = [(0, 100, 100), (1, 100, 100), (2, 103, 100), (3, 115, 104), (4, 128, 100), (5, 140, 96), (6, 300, 20)]
    groups = compute_label_groups(pts, 9)
    assert [ids for ids, _ in groups] == [[0, 1, 2], [3], [4], [5], [6]]
    marks = [m for _, m in groups]
    sizes = [(6 * len(",".join(map(str, ids))) + 4, 11) for ids, _ in groups]
    digits = [(95, 112, 102, 121), (296, 27, 303, 36)]
    places = compute_label_places(marks, sizes, digits, (0, 0, 400, 200))
    boxes = [b for b, _ in places]
    for i, a in enumerate(boxes):
        assert not any(_overlaps(a, b) for b in boxes[i + 1:] + digits + marks), (i, a)
        assert 0 <= a[0] and a[2] <= 400 and 0 <= a[1] and a[3] <= 200
    # negative control: every label at the old offset of its mark (5 px right, 5 px up) collides
    old = [(m[2], m[3], m[2] + w, m[3] + h) for m, (w, h) in zip(marks, sizes)]
    assert any(_overlaps(a, b) for i, a in enumerate(old) for b in old[i + 1:] + digits)


def test_R2317_a_label_hemmed_in_on_every_other_side_sits_right_below_its_marks():
    """R2317: the last of LABEL_SIDES, "s": centred, 1 px below the marks, at the first distance (no leader line),
    when obstacles above, left and right leave no other place free."""
    from ostlab.traces.render import compute_label_places

    mark, size = (100, 100, 110, 110), (10, 5)
    obstacles = [(0, 110.5, 400, 200), (0, 0, 99.5, 200), (110.5, 0, 400, 200)]
    assert compute_label_places([mark], [size], obstacles, (0, 0, 400, 200)) == [((100.0, 94, 110.0, 99), False)]
    # negative control: without the obstacles it takes the first side, "ne", at the marks' corner
    assert compute_label_places([mark], [size], [], (0, 0, 400, 200)) == [((110, 110, 120, 115), False)]


def test_R2317_a_label_hemmed_in_above_and_below_sits_right_of_its_marks():
    """R2317: the fifth of LABEL_SIDES, "e": 1 px right of the marks, centred on them, at the first distance
    (no leader line), when obstacles above and below take the four corners."""
    from ostlab.traces.render import compute_label_places

    mark, size, bounds = (100, 100, 110, 110), (10, 5), (0, 0, 400, 200)
    band = [(0, 110.5, 400, 200), (0, 0, 400, 99.5)]
    assert compute_label_places([mark], [size], band, bounds) == [((111, 102.5, 121, 107.5), False)]
    # negative control: with the right blocked too, the next side, "w", 1 px left of the marks
    right = band + [(110.5, 0, 400, 200)]
    assert compute_label_places([mark], [size], right, bounds) == [((89, 102.5, 99, 107.5), False)]


def test_R2317_a_label_at_the_edge_of_the_map_stays_inside_it():
    """R2317: a label is kept inside the bounds: for marks in each corner no box leaves the map; in the top
    right the first side, "ne", clamped back inside would cover the marks, so "nw" takes the place against
    the top edge."""
    from ostlab.traces.render import compute_label_places

    bounds, size = (0, 0, 400, 200), (10, 5)
    for mark in [(392, 192, 400, 200), (0, 192, 8, 200), (392, 0, 400, 8), (0, 0, 8, 8)]:
        ((box, _),) = compute_label_places([mark], [size], [], bounds)
        assert bounds[0] <= box[0] and box[2] <= bounds[2] and bounds[1] <= box[1] and box[3] <= bounds[3], (mark, box)
    assert compute_label_places([(392, 192, 400, 200)], [size], [], bounds)[0][0] == (382, 195, 392, 200)  # "nw"


def test_R2317_picture_labels_do_not_overlap(runs, tmp_path):
    """R2317: in a drawn picture, the label texts' boxes cover neither each other nor a subarea number."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ostlab.spec.scenario import parse_scenario
    from ostlab.traces.render import draw_state

    with open_trace(runs["mid"]) as reader:
        scen = parse_scenario(reader.scenario_json)
        states = list(iter_states(reader, [0, 5, 20, 40], with_down=True))
    for state in states:
        fig, ax = plt.subplots(figsize=(8, 5), dpi=80)
        draw_state(ax, scen, state)
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        labels = [t.get_window_extent(r) for t in ax.texts if (t.get_gid() or "").startswith("agent-label-")]
        numbers = [t.get_window_extent(r) for t in ax.texts if (t.get_gid() or "").startswith("subarea-number-")]
        boxes = [(e.x0, e.y0, e.x1, e.y1) for e in labels]
        nums = [(e.x0, e.y0, e.x1, e.y1) for e in numbers]
        assert len(nums) == len(scen.subareas) and boxes
        for i, a in enumerate(boxes):
            assert not any(_overlaps(a, b) for b in boxes[i + 1:] + nums), (state["step"], i)
        plt.close(fig)


def test_R2301_R2313_gif_frames_draw_crashed_agents_as_crashed(runs, monkeypatch):
    """R2301 in the GIF: the states its frames draw carry ``down`` once the agent has crashed."""
    import io

    from ostlab.traces import render

    drawn = []
    real = render.draw_marks  # each frame draws its state's marks on the shared background (R2313)
    monkeypatch.setattr(render, "draw_marks", lambda ax, s, state, *a, **k: (drawn.append(state),
                                                                           real(ax, s, state, *a, **k))[1])
    with open_trace(runs["crash"]) as reader:
        frames = render.render_gif(reader, io.BytesIO(), every=10)
    assert frames == len(drawn) >= 3
    assert all(st_.get("down", []) == ([1] if st_["step"] >= 12 else []) for st_ in drawn), [s.get("down") for s in drawn]


def test_R2312_gantt_has_one_row_per_agent(runs, monkeypatch):
    """R2312: one row per agent, each the same height: the chart grows by one row per agent."""
    import io

    import matplotlib.figure

    from ostlab.traces.render import render_gantt

    sizes = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda self, *a, **k: (sizes.append((self.get_size_inches()[1], self.axes[0].get_position().height
                                                             * self.get_size_inches()[1], len(self.axes[0].get_yticks()))),
                                               real(self, *a, **k)))
    for name in ("small", "mid"):
        with open_trace(runs[name]) as reader:
            data = build_view_data(reader)
        render_gantt(data, io.BytesIO())
        sizes[-1] = (*sizes[-1], len(data["agents"]))
    (h1, rows1, _, n1), (h2, rows2, _, n2) = sizes
    assert n1 != n2 and rows1 / n1 == pytest.approx(rows2 / n2) and h2 - h1 == pytest.approx(rows2 - rows1)


def test_R2310_the_map_keeps_its_proportions_and_even_margins_of_at_least_a_cell():
    """R2310: the map band follows the area's shape (between 1.6 in and 3/4 of the width), above the
    legend band; the view has the same margin, at least one cell, on opposite sides."""
    import matplotlib.pyplot as plt

    from ostlab.spec.scenario import generate_scenario
    from ostlab.spec.world import Area
    from ostlab.traces.render import _figure, draw_state

    for (w, h), band in (((9, 3), 10 * 7 / 13), ((60, 2), 1.6), ((10, 40), 7.5)):
        s = generate_scenario(2, 1, 0, area=Area(w, h))
        _, fig, ax = _figure(s, ["SEARCHING"], 10, 50)
        try:
            assert fig.get_size_inches()[1] == pytest.approx(band + 0.9 + 0.4), (w, h)
            state = {"step": 0, "agents": [], "objects": [], "down": []}
            draw_state(ax, s, state)
            (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
            assert -0.5 - x0 == pytest.approx(x1 - (w - 0.5)) and -0.5 - x0 >= 1.0
            assert -0.5 - y0 == pytest.approx(y1 - (h - 0.5)) and -0.5 - y0 >= 1.0
        finally:
            plt.close(fig)
