"""Chapters 2-3: the scenario format, the generator, object identity (R201-R207, R301)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.spec.errors import InputError
from ostlab.spec.scenario import (
    LIMITS,
    compute_object_ids,
    dump_scenario,
    generate_scenario,
    get_default_scenario,
    parse_scenario,
    scenario_to_json,
)
from ostlab.spec.world import Area


def good() -> dict:
    return {
        "format": "ostlab-scenario/1",
        "agents": 3,
        "area": {"width": 20, "height": 10},
        "objects": [
            {"location": [1, 1], "destination": [5, 5], "agents_needed": 2},
            {"location": [0, 9], "destination": [19, 0], "agents_needed": 1},
        ],
    }


def test_R201_format_tag_and_versions():
    assert parse_scenario(good()).agents == 3
    d = good()
    d["format"] = "ostlab-scenario/2"
    with pytest.raises(InputError, match="unknown format version 'ostlab-scenario/2'; this ostlab reads ostlab-scenario/1"):
        parse_scenario(d)
    d["format"] = "something-else"
    with pytest.raises(InputError, match="format"):
        parse_scenario(d)


def test_R202_defaults_and_canonical_form():
    s = parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "objects": []})
    assert (s.area.width, s.area.height, s.base, s.sensor_range, s.latency) == (500, 200, (0, 0), 1, 1)
    text = dump_scenario(parse_scenario(good()))
    again = parse_scenario(json.loads(text))
    assert dump_scenario(again) == text
    assert [o["location"] for o in json.loads(text)["objects"]] == [[0, 9], [1, 1]]  # id order (R301)


BAD = [
    (lambda d: d.update(agents=0), "agents: must be >= 1"),
    (lambda d: d.update(agents=True), "agents: must be an integer"),
    (lambda d: d.update(agents=2.0), "agents: must be an integer"),
    (lambda d: d["objects"][0].update(location=[-1, 0]), r"objects\[0\].location\[0\]: must be >= 0"),
    (lambda d: d["objects"][0].update(location=[20, 0]), r"objects\[0\].location: \[20, 0\] is outside the 20 x 10 area"),
    (lambda d: d["objects"][0].update(destination=[1]), r"objects\[0\].destination: must be \[x, y\]"),
    (lambda d: d["objects"][0].update(agents_needed=0), r"objects\[0\].agents_needed: must be >= 1"),
    (lambda d: d["objects"][0].update(colour="red"), r"objects\[0\].colour: is not a known field"),
    (lambda d: d.pop("objects"), "objects: is missing"),
    (lambda d: d.update(objects={}), "objects: must be an array"),
    (lambda d: d.update(latency=0), "latency: must be >= 1"),
    (lambda d: d.update(base=[25, 0]), "base:"),
    (lambda d: d.update(partition={"cols": 2, "rows": 2}), "partition: cols x rows = 4 must equal"),
    (lambda d: d.update(area={"width": LIMITS["side"] + 1, "height": 3}), "area.width: must be <="),
]


@pytest.mark.parametrize("mutate,message", BAD)
def test_R202_R205_bad_fields_name_the_field(mutate, message):
    d = good()
    mutate(d)
    with pytest.raises(InputError, match=message):
        parse_scenario(d, source="s.json")
    try:
        parse_scenario(d, source="s.json")
    except InputError as e:
        assert "\n" not in e.one_line() and e.one_line().startswith("s.json: ")


def test_R203_object_at_its_destination_is_refused():
    d = good()
    d["objects"][0]["destination"] = d["objects"][0]["location"]
    with pytest.raises(InputError, match=r"objects\[0\]: location equals destination"):
        parse_scenario(d)


def test_R204_object_needing_more_agents_than_exist_is_refused_by_name():
    d = good()
    d["objects"][1]["agents_needed"] = 4
    with pytest.raises(InputError, match=r"objects\[1\].agents_needed: needs 4 agents but the scenario has only 3"):
        parse_scenario(d)


def test_R301_duplicates_are_refused_and_ids_are_ranks():
    d = good()
    d["objects"].append(dict(d["objects"][0]))
    with pytest.raises(InputError, match=r"objects\[2\]: duplicates objects\[0\]"):
        parse_scenario(d)
    keys = [(3, 1, 0, 0, 1), (1, 9, 0, 0, 1), (1, 2, 5, 5, 2), (1, 2, 5, 5, 1)]
    assert compute_object_ids(keys) == [3, 2, 1, 0]


@given(st.permutations(list(range(6))))
def test_R301_ids_do_not_depend_on_listing_order(perm):
    base = generate_scenario(agents=3, objects=6, seed=7, area=Area(30, 10))
    data = scenario_to_json(base)
    data["objects"] = [data["objects"][i] for i in perm]
    assert parse_scenario(data).objects == base.objects


def test_R206_generator_is_seeded_and_valid():
    a = generate_scenario(agents=5, objects=40, seed=11, nmax=4, area=Area(9, 7))
    b = generate_scenario(agents=5, objects=40, seed=11, nmax=4, area=Area(9, 7))
    c = generate_scenario(agents=5, objects=40, seed=12, nmax=4, area=Area(9, 7))
    assert a == b and a != c
    assert len({o.key for o in a.objects}) == 40
    assert all(1 <= o.agents_needed <= 4 and o.location != o.destination for o in a.objects)
    assert parse_scenario(scenario_to_json(a)) == a
    # n is capped at N
    assert max(o.agents_needed for o in generate_scenario(2, 30, 0, nmax=10).objects) <= 2


def test_R206_generator_follows_the_documented_draw_order():
    import numpy as np

    rng = np.random.Generator(np.random.PCG64(5))
    draws = []
    while len(draws) < 3:
        k = tuple(int(rng.integers(lo, hi)) for lo, hi in ((0, 500), (0, 200), (0, 500), (0, 200), (1, 11)))
        if (k[0], k[1]) != (k[2], k[3]) and k not in draws:
            draws.append(k)
    assert sorted(draws) == [o.key for o in generate_scenario(10, 3, 5).objects]


def test_R207_default_scenario():
    s = get_default_scenario()
    assert (s.agents, len(s.objects), s.area, s.seed, s.nmax, s.base) == (10, 20, Area(500, 200), 0, 10, (0, 0))
    assert s == generate_scenario(10, 20, 0, nmax=10)
