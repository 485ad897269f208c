"""Chapter 4: partition, sweep, sensing, search completion (R401-R405)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl.engine import run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import Scenario, ScenarioObject, generate_scenario
from ostlab.spec.search import (
    compute_partition_shape,
    compute_subareas,
    compute_sweep_path,
    get_owner,
    get_path_length,
)
from ostlab.spec.termination import get_search_end
from ostlab.spec.world import Area, Rect, compute_path, get_distance


def test_R401_paper_map_is_five_by_two():
    assert compute_partition_shape(10, 500, 200) == (5, 2)
    assert compute_partition_shape(1, 500, 200) == (1, 1)
    # 20 agents: 5x4 (cells 100x50) and 10x2 (50x100) are equally far from square: fewer columns
    assert compute_partition_shape(20, 500, 200) == (5, 4)
    assert compute_partition_shape(7, 500, 200) == (7, 1)


@given(st.integers(1, 60), st.integers(1, 80), st.integers(1, 80))
def test_R401_shape_is_a_valid_factorization_closest_to_square(n, w, h):
    try:
        cols, rows = compute_partition_shape(n, w, h)
    except ValueError:
        assert all(n % c or c > w or n // c > h for c in range(1, n + 1))
        return
    assert cols * rows == n and cols <= w and rows <= h

    def elong(c, r):
        a = (w * r) / (h * c)
        return max(a, 1 / a)

    for c in range(1, n + 1):
        if n % c == 0 and c <= w and n // c <= h:
            assert elong(cols, rows) <= elong(c, n // c) + 1e-12


@given(st.integers(1, 12), st.integers(1, 40), st.integers(1, 40))
def test_R402_subareas_tile_the_area_row_major(n, w, h):
    try:
        cols, rows = compute_partition_shape(n, w, h)
    except ValueError:
        return
    area = Area(w, h)
    subs = compute_subareas(area, cols, rows)
    assert len(subs) == n
    for x in range(w):
        for y in range(h):
            owners = [j for j, r in enumerate(subs) if r.contains((x, y))]
            assert owners == [get_owner((x, y), area, cols, rows)]
    # row-major: subarea 1 is to the right of subarea 0 when cols > 1
    if cols > 1:
        assert subs[1].x0 == subs[0].x1 + 1 and subs[1].y0 == subs[0].y0


@given(st.integers(0, 30), st.integers(0, 30), st.integers(1, 40), st.integers(1, 40), st.integers(0, 4))
def test_R403_sweep_covers_every_cell_within_sensor_range(x0, y0, w, h, r):
    rect = Rect(x0, y0, x0 + w - 1, y0 + h - 1)
    path = compute_sweep_path(rect, r)
    assert all(rect.contains(c) for c in path)
    visited = [path[0]]
    for a, b in zip(path, path[1:]):
        visited += compute_path(a, b)
    for x in range(rect.x0, rect.x1 + 1):
        for y in range(rect.y0, rect.y1 + 1):
            assert any(get_distance((x, y), v) <= r for v in visited), (x, y)
    assert all(a != b for a, b in zip(path, path[1:]))


def test_R403_lanes_run_along_the_longer_side():
    wide = compute_sweep_path(Rect(0, 0, 19, 5), 1)
    assert wide[:2] == [(1, 1), (18, 1)]
    tall = compute_sweep_path(Rect(0, 0, 5, 19), 1)
    assert tall[:2] == [(1, 1), (1, 18)]


def test_R404_agents_find_only_objects_of_their_own_subarea_within_range():
    s = generate_scenario(agents=4, objects=12, seed=3, area=Area(40, 20))
    sink = ListSink()
    run_scenario(s, sink=sink)
    found = [e for e in sink.of("object") if e["event"] == "found"]
    assert sorted(e["object"] for e in found) == [o.id for o in s.objects]  # each found exactly once
    cols, rows = s.partition_shape
    for e in found:
        o = s.objects[e["object"]]
        assert e["agents"] == [get_owner(o.location, s.area, cols, rows)]
    # sensing happens from the agent's position at the start of the step: check it in keyframes
    sink2 = ListSink()
    from ostlab.refimpl.engine import RunOptions
    run_scenario(s, RunOptions(keyframe_interval=1), sink2)
    pos = {(k["step"], a["id"]): tuple(a["position"]) for k in sink2.of("keyframe") for a in k["agents"]}
    for e in found:
        o = s.objects[e["object"]]
        assert get_distance(pos[(e["step"], e["agents"][0])], o.location) <= s.sensor_range


def test_R404_default_sensor_range_is_one():
    assert generate_scenario(2, 1, 0).sensor_range == 1


def test_R405_search_ends_at_the_path_length():
    s = generate_scenario(agents=10, objects=5, seed=1)
    sink = ListSink()
    r = run_scenario(s, sink=sink)
    for a in r.summary["agents"]:
        j = a["id"]
        assert a["search_end"] == get_search_end(s, j) == get_path_length(s.base, s.sweep_paths[j])
