"""Chapter 7: the coordination algorithm (R701-R712)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.spec.coordination import (
    CoordinationState,
    Problem,
    ProblemAgent,
    ProblemObject,
    compute_assigned_agents,
    compute_opt,
    compute_schedule,
    compute_selection,
    compute_threshold,
    get_reach_cost,
    parse_problem,
    problem_to_json,
    process_assignment,
    schedule_to_json,
)
from ostlab.spec.errors import InputError
from ostlab.spec.world import get_distance


@st.composite
def problems(draw, max_agents=6, max_objects=8, side=12):
    n = draw(st.integers(1, max_agents))
    m = draw(st.integers(0, max_objects))
    cell = st.tuples(st.integers(0, side), st.integers(0, side))
    agents = [ProblemAgent(j, draw(cell), draw(st.integers(0, 20))) for j in range(n)]
    objs, seen = [], set()
    for i in range(m):
        key = (draw(cell), draw(cell), draw(st.integers(1, n)))
        if key in seen:
            continue
        seen.add(key)
        objs.append(ProblemObject(len(objs), *key))
    return Problem.build(objs, agents)


def _state():
    p = Problem.build(
        [ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1), ProblemObject(2, (8, 8), (0, 0), 1)],
        [ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (6, 0), 3), ProblemAgent(2, (8, 7), 10)],
    )
    return p, CoordinationState.from_problem(p)


def test_R701_problem_holds_objects_and_agents_with_costs():
    p, s = _state()
    assert s.cost == {0: 0, 1: 3, 2: 10} and s.location[2] == (8, 7) and s.unscheduled == [0, 1, 2]


def test_R703_reach_cost_is_accumulated_cost_plus_distance():
    _, s = _state()
    assert get_reach_cost(s, 0, 1) == 3 + 1
    assert get_reach_cost(s, 2, 0) == 0 + 8


def test_R704_selection_threshold_and_opt():
    _, s = _state()
    assert compute_selection(s, 0) == 1  # C = 1 for object 1, 5 for object 0
    assert compute_selection(s, 1) == 0
    assert compute_selection(s, 2) == 2
    assert compute_threshold(s, 0) == 5  # C_0j = 5, 4, 12 -> 2nd smallest 5
    assert compute_threshold(s, 2) == 8  # n = 1: C_2j = 8, 11, 11
    assert compute_opt(s, [0, 1, 2]) == 1


def test_R704_ties_go_to_the_smaller_id():
    p = Problem.build([ProblemObject(0, (2, 0), (3, 0), 1), ProblemObject(1, (0, 2), (0, 3), 1)],
                      [ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (1, 1), 0)])
    s = CoordinationState.from_problem(p)
    assert compute_selection(s, 0) == 0  # both at distance 2
    assert compute_opt(s, [1, 0]) == 0  # equal thresholds
    assert compute_assigned_agents(s, 0) == (1,)  # agent 1 closer
    p2 = Problem.build([ProblemObject(0, (2, 2), (3, 3), 1)], [ProblemAgent(4, (0, 2), 0), ProblemAgent(3, (2, 0), 0)])
    assert compute_assigned_agents(CoordinationState.from_problem(p2), 0) == (3,)


def test_R705_assignment_updates_cost_and_location():
    _, s = _state()
    a = process_assignment(s, 0)
    assert (a.object, a.agents, a.start, a.finish) == (0, (0, 1), 5, 9)
    assert s.cost[0] == s.cost[1] == 9 and s.location[0] == s.location[1] == (9, 0)
    assert s.unscheduled == [1, 2] and s.cost[2] == 10


@given(problems())
def test_R705_every_object_gets_exactly_its_number_of_distinct_agents(p):
    sched = compute_schedule(p)
    assert sorted(a.object for a in sched.assignments) == [o.id for o in p.objects]
    need = {o.id: o.agents_needed for o in p.objects}
    for a in sched.assignments:
        assert len(set(a.agents)) == len(a.agents) == need[a.object]
        assert list(a.agents) == sorted(a.agents)


@given(problems())
def test_R705_assigned_agents_are_the_cheapest_and_times_follow_the_cost_model(p):
    """Replay the schedule against an independent cost bookkeeping."""
    cost = {a.id: a.cost for a in p.agents}
    loc = {a.id: a.location for a in p.agents}
    objs = {o.id: o for o in p.objects}
    sched = compute_schedule(p)
    for a in sched.assignments:
        o = objs[a.object]
        ranked = sorted((cost[j] + get_distance(loc[j], o.location), j) for j in cost)
        assert a.agents == tuple(sorted(j for _, j in ranked[: o.agents_needed]))
        assert a.start == ranked[o.agents_needed - 1][0]
        assert a.finish == a.start + get_distance(o.location, o.destination)
        for j in a.agents:
            cost[j], loc[j] = a.finish, o.destination
    assert sched.makespan == max(cost.values())
    assert dict(sched.costs) == cost


@given(problems())
def test_R706_each_agent_objects_follow_one_global_order(p):
    sched = compute_schedule(p)
    position = {a.object: k for k, a in enumerate(sched.assignments)}
    for j in (a.id for a in p.agents):
        mine = [a for a in sched.assignments if j in a.agents]
        assert [position[a.object] for a in mine] == sorted(position[a.object] for a in mine)
        assert all(x.finish <= y.start for x, y in zip(mine, mine[1:]))  # no overlap in time


@given(problems(), st.randoms(use_true_random=False))
def test_R707_result_is_independent_of_listing_order(p, rnd):
    objs, agents = list(p.objects), list(p.agents)
    rnd.shuffle(objs)
    rnd.shuffle(agents)
    assert compute_schedule(Problem.build(objs, agents)) == compute_schedule(p)
    data = problem_to_json(p)
    data["objects"].reverse()
    data["agents"].reverse()
    assert compute_schedule(parse_problem(data)) == compute_schedule(p)


def test_R711_problem_validation_messages():
    good = {"objects": [{"id": 0, "location": [1, 1], "destination": [2, 2], "agents_needed": 1}],
            "agents": [{"id": 0, "location": [0, 0], "cost": 0}]}
    assert parse_problem(good).agents[0].id == 0
    cases = [
        ({"objects": [], "agents": []}, "agents: must list at least one agent"),
        ({**good, "extra": 1}, "extra: is not a known field"),
        ({"objects": good["objects"] * 2, "agents": good["agents"]}, r"objects\[1\].id: id 0 repeats objects\[0\]"),
        ({"objects": [{**good["objects"][0], "agents_needed": 2}], "agents": good["agents"]},
         r"objects\[0\].agents_needed: needs 2 agents but the problem has only 1"),
        ({"objects": good["objects"], "agents": [{"id": 0, "location": [0, -3], "cost": 0}]},
         r"agents\[0\].location\[1\]: must be >= 0"),
        ({"objects": good["objects"], "agents": [{"id": 0, "location": [0, 0], "cost": "x"}]},
         r"agents\[0\].cost: must be an integer"),
        ({"objects": [good["objects"][0], {**good["objects"][0], "id": 1}], "agents": good["agents"]},
         r"objects\[1\]: duplicates objects\[0\]"),
    ]
    for data, msg in cases:
        with pytest.raises(InputError, match=msg):
            parse_problem(data, source="p.json")


def test_R712_output_shape():
    p, _ = _state()
    out = schedule_to_json(compute_schedule(p))
    assert set(out) == {"schedule", "makespan"}
    assert all(set(e) == {"object", "agents", "start", "finish"} for e in out["schedule"])
    assert [e["object"] for e in out["schedule"]] == [1, 0, 2]
