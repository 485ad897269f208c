"""R1501-R1506: the fast coordination algorithm equals the spec's ``compute_schedule`` exactly."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl.fast.coord import _compute_schedule, compute_schedule_fast
from ostlab.spec.coordination import (
    CoordinationState,
    Problem,
    ProblemAgent,
    ProblemObject,
    compute_schedule,
    compute_selection,
    compute_threshold,
    get_reach_cost,
    process_assignment,
    problem_to_json,
    schedule_to_json,
)


@st.composite
def problems(draw, min_objects=0, max_objects=14, min_agents=1, max_agents=6, max_side=6, max_cost=5, max_need=None):
    """Coordination problems on a small grid (small grids and costs make ties common)."""
    if min_objects > max_objects or min_agents < 1 or min_agents > max_agents or max_side < 1:
        raise ValueError("impossible problems() arguments")
    side = draw(st.integers(1, max_side))
    cells = st.tuples(st.integers(0, side - 1), st.integers(0, side - 1))
    n = draw(st.integers(min_agents, max_agents))
    top = n if max_need is None else min(n, max_need)
    agents = [ProblemAgent(j * 3 + 1, draw(cells), draw(st.integers(0, max_cost))) for j in range(n)]
    m = draw(st.integers(min_objects, max_objects))
    objects = [ProblemObject(i * 2 + 5, draw(cells), draw(cells), draw(st.integers(1, top))) for i in range(m)]
    return Problem.build(objects, agents)


def random_problem(rng, m, n, side, max_cost, shared_cell=False):
    cell = lambda: (int(rng.integers(side)), int(rng.integers(side)))  # noqa: E731
    here = cell()
    objects = [ProblemObject(i, here if shared_cell else cell(), cell(), int(rng.integers(1, n + 1))) for i in range(m)]
    agents = [ProblemAgent(j, cell(), int(rng.integers(max_cost + 1))) for j in range(n)]
    return Problem.build(objects, agents)


@given(problems())
def test_fast_schedule_equals_spec_R1506(problem):
    """R1504, R1506: same order, agents, start, finish, makespan and costs as compute_schedule."""
    assert compute_schedule_fast(problem) == compute_schedule(problem)


@given(problems(min_objects=5, max_objects=30, max_agents=10, max_side=3, max_cost=0))
def test_fast_schedule_on_tie_heavy_problems_R1506(problem):
    """R1506, R1501: a 3 x 3 grid and equal costs make distances and thresholds tie all the time."""
    assert compute_schedule_fast(problem) == compute_schedule(problem)


def test_fast_schedule_identical_locations_R1501():
    """R1501: all agents on one cell, all objects on one cell: every tie is broken by id."""
    rng = np.random.Generator(np.random.PCG64(7))
    for _ in range(40):
        m, n = int(rng.integers(1, 20)), int(rng.integers(1, 8))
        p = random_problem(rng, m, n, side=4, max_cost=0, shared_cell=True)
        p = Problem.build(p.objects, [ProblemAgent(a.id, (1, 1), 0) for a in p.agents])
        assert compute_schedule_fast(p) == compute_schedule(p)


def test_fast_schedule_larger_random_problems_R1506():
    """R1504, R1505, R1506: medium problems, where groups, prefix refills and the lazy heap all come into play."""
    rng = np.random.Generator(np.random.PCG64(11))
    for m, n, side in [(120, 12, 30), (200, 25, 12), (80, 40, 5), (150, 3, 50)]:
        p = random_problem(rng, m, n, side, max_cost=20)
        assert compute_schedule_fast(p) == compute_schedule(p)


def test_fast_schedule_without_objects_R1506():
    p = Problem.build([], [ProblemAgent(0, (0, 0), 4), ProblemAgent(2, (1, 1), 9)])
    assert compute_schedule_fast(p) == compute_schedule(p)
    assert compute_schedule_fast(p).makespan == 9


def test_negative_control_stale_thresholds_are_caught_R1503():
    """R1503: trusting cached thresholds after their top set moved gives a different schedule.

    The differential check above would catch this wrong variant on ordinary problems.
    """
    rng = np.random.Generator(np.random.PCG64(3))
    problems_ = [random_problem(rng, 30, 6, 10, 5) for _ in range(20)]
    differs = sum(_compute_schedule(p, check_cache=False) != compute_schedule(p) for p in problems_)
    assert differs > 0
    assert all(_compute_schedule(p, check_cache=True) == compute_schedule(p) for p in problems_)


@given(problems(min_objects=1))
def test_selection_is_nearest_object_R1501(problem):
    """R1501: the spec's selection (smallest (C_ij, i)) is the nearest object by (distance, id)."""
    state = CoordinationState.from_problem(problem)
    for a in problem.agents:
        nearest = min(state.unscheduled, key=lambda i: (max(abs(a.location[0] - state.objects[i].location[0]),
                                                            abs(a.location[1] - state.objects[i].location[1])), i))
        assert compute_selection(state, a.id) == nearest


@given(problems(min_objects=1))
def test_reach_costs_and_thresholds_never_decrease_R1502(problem):
    """R1502: every C_ij, hence every M_i, is at least its value in the previous round."""
    state = CoordinationState.from_problem(problem)
    while state.unscheduled:
        before = {(i, j): get_reach_cost(state, i, j) for i in state.unscheduled for j in state.cost}
        thresholds = {i: compute_threshold(state, i) for i in state.unscheduled}
        sel = [compute_selection(state, j) for j in state.agent_ids]
        from ostlab.spec.coordination import compute_opt

        process_assignment(state, compute_opt(state, sel))
        for i in state.unscheduled:
            assert compute_threshold(state, i) >= thresholds[i]
            for j in state.cost:
                assert get_reach_cost(state, i, j) >= before[(i, j)]


def test_schedule_command_uses_fast_algorithm_R1506(cli, tmp_path):
    """R1506: ``ostlab schedule`` prints the spec's schedule (computed by the fast algorithm)."""
    rng = np.random.Generator(np.random.PCG64(5))
    p = random_problem(rng, 40, 7, 20, 3)
    # parse_problem rejects duplicate attribute tuples; make them distinct
    objs = [ProblemObject(o.id, o.location, (o.id + 100, o.id), o.agents_needed) for o in p.objects]
    p = Problem.build(objs, p.agents)
    f = tmp_path / "p.json"
    f.write_text(json.dumps(problem_to_json(p)))
    r = cli("schedule", str(f), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == schedule_to_json(compute_schedule(p))
