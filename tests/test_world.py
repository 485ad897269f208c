"""Chapter 1: the world (R101-R104)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from ostlab.spec.scenario import ScenarioObject, Scenario
from ostlab.spec.world import Area, compute_path, compute_step_toward, get_distance, sign
from ostlab.refimpl.engine import run_scenario

cells = st.tuples(st.integers(-50, 50), st.integers(-50, 50))


def test_R101_area_contains_exactly_its_cells():
    a = Area(5, 3)
    inside = [(x, y) for x in range(-1, 7) for y in range(-1, 5) if a.contains((x, y))]
    assert len(inside) == 15
    assert a.contains((0, 0)) and a.contains((4, 2))
    assert not a.contains((5, 0)) and not a.contains((0, 3)) and not a.contains((-1, 0))


@given(cells, cells)
def test_R102_a_step_moves_each_coordinate_by_its_sign(p, t):
    q = compute_step_toward(p, t)
    assert q == (p[0] + sign(t[0] - p[0]), p[1] + sign(t[1] - p[1]))
    assert max(abs(q[0] - p[0]), abs(q[1] - p[1])) <= 1


@given(cells, cells)
def test_R103_chebyshev_distance_is_the_number_of_steps(p, t):
    assert get_distance(p, t) == max(abs(p[0] - t[0]), abs(p[1] - t[1]))
    path = compute_path(p, t)
    assert len(path) == get_distance(p, t)
    assert not path or path[-1] == t


def test_R104_agents_and_objects_may_share_cells():
    # two objects at the same cell, agents all start on one cell: the run still finishes
    objs = (ScenarioObject(0, (2, 2), (5, 2), 2), ScenarioObject(1, (2, 2), (5, 3), 2))
    s = Scenario(agents=2, objects=objs, area=Area(8, 4))
    r = run_scenario(s)
    assert r.summary["verdict"] == "finished"
    assert r.summary["delivered"] == 2
