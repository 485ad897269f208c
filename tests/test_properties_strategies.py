"""The Hypothesis strategies (R1604): valid, eagerly checked, shrinking toward small examples."""

from __future__ import annotations

import pytest
from hypothesis import find, given, settings
from hypothesis.errors import InvalidArgument

from ostlab.properties import coordination_problems, objects, scenarios
from ostlab.spec.coordination import compute_schedule, parse_problem, problem_to_json
from ostlab.spec.scenario import parse_scenario, scenario_to_json


@given(scenarios(max_agents=4, max_objects=4))
def test_R1604_scenarios_are_valid_and_round_trip(s):
    assert parse_scenario(scenario_to_json(s)) == s
    assert 1 <= s.agents <= 4 and len(s.objects) <= 4
    assert all(o.agents_needed <= s.agents and o.location != o.destination for o in s.objects)


@given(coordination_problems())
def test_R1604_problems_are_valid_and_schedulable(p):
    assert parse_problem(problem_to_json(p)) == p
    assert len(compute_schedule(p).assignments) == len(p.objects) if p.objects else True


@given(objects(width=3, height=2, max_agents_needed=3))
def test_R1604_objects_stay_in_the_area(o):
    assert 0 <= o.location[0] < 3 and 0 <= o.location[1] < 2 and o.location != o.destination
    assert 1 <= o.agents_needed <= 3


@given(scenarios(min_agents=1, max_agents=1, min_objects=1, max_objects=2, min_width=3, max_width=3,
                 min_height=3, max_height=3))
def test_R1604_scenarios_honour_min_objects_on_a_square_area(s):
    """R1604: a square area (width / height < 2) with room for objects still gets min_objects..max_objects."""
    assert (s.area.width, s.area.height) == (3, 3) and 1 <= len(s.objects) <= 2


def test_R1604_scenarios_shrink_to_a_textbook_example():
    s = find(scenarios(max_agents=4), lambda s: s.agents >= 2 and any(o.agents_needed >= 2 for o in s.objects))
    assert s.agents == 2 and (s.area.width, s.area.height) == (2, 1)
    assert [(o.location, o.destination, o.agents_needed) for o in s.objects] == [((0, 0), (1, 0), 2)]


def test_R1604_problems_shrink_to_few_agents_small_coordinates():
    p = find(coordination_problems(max_agents=3, max_objects=3, max_coordinate=8), lambda p: len(p.objects) >= 2,
             settings=settings(database=None, max_examples=200))
    assert len(p.agents) == 1 and p.agents[0].location == (0, 0) and p.agents[0].cost == 0
    assert max(max(o.location + o.destination) for o in p.objects) <= 2


@pytest.mark.parametrize("build", [
    lambda: scenarios(min_agents=3, max_agents=2),
    lambda: scenarios(min_agents=0),
    lambda: scenarios(min_agents=7, max_agents=7, max_width=2, max_height=3),
    lambda: scenarios(max_width=1, max_height=1, min_objects=1, max_objects=1),
    lambda: scenarios(min_latency=2, max_latency=1),
    lambda: scenarios(max_agents=True),
    lambda: coordination_problems(min_objects=4, max_objects=3),
    lambda: coordination_problems(max_coordinate=0, max_objects=1),
    lambda: objects(width=1, height=1),
    lambda: objects(width=4, height=4, min_agents_needed=3, max_agents_needed=2),
])
def test_R1604_impossible_arguments_raise_at_once(build):
    with pytest.raises(InvalidArgument):
        build()  # at construction, before any example is drawn
