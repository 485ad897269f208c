"""Scenario and base choices (R220-R223): n_i distribution, start cell, sweep pattern, canonical text."""

from __future__ import annotations

import numpy as np
import pytest

from ostlab.experiments.methods import get_base_cell, make_scenario
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario, parse_scenario, scenario_to_json
from ostlab.spec.search import compute_sweep_path
from ostlab.spec.termination import get_search_end
from ostlab.spec.world import Area, Rect


def test_R220_ndist_low_and_high_take_the_min_and_max_of_two_draws():
    s = generate_scenario(10, 1, 7, nmax=10, ndist="low")
    rng = np.random.Generator(np.random.PCG64(7))
    draws = [int(rng.integers(0, 500)), int(rng.integers(0, 200)), int(rng.integers(0, 500)),
             int(rng.integers(0, 200)), int(rng.integers(1, 11)), int(rng.integers(1, 11))]
    o = s.objects[0]
    assert (o.location, o.destination) == ((draws[0], draws[1]), (draws[2], draws[3]))
    assert o.agents_needed == min(draws[4:])
    assert generate_scenario(10, 1, 7, nmax=10, ndist="high").objects[0].agents_needed == max(draws[4:])
    assert generate_scenario(10, 1, 7, nmax=10).objects[0].agents_needed == draws[4]  # R206 unchanged


def test_R220_ndist_shifts_the_mean_and_unknown_is_refused():
    mean = {d: np.mean([o.agents_needed for o in generate_scenario(10, 300, 3, ndist=d).objects])
            for d in ("low", "uniform", "high")}
    assert mean["low"] < mean["uniform"] < mean["high"]
    with pytest.raises(InputError, match="ndist"):
        generate_scenario(10, 3, 3, ndist="skewed")


def test_R221_start_subarea_puts_each_agent_on_its_first_waypoint():
    s = generate_scenario(4, 5, 2, nmax=3, area=Area(40, 20), start="subarea")
    base = generate_scenario(4, 5, 2, nmax=3, area=Area(40, 20))
    for j in range(4):
        assert s.get_start(j) == s.sweep_paths[j][0] and base.get_start(j) == (0, 0)
        assert get_search_end(s, j) <= get_search_end(base, j)
    sink = ListSink()
    run_scenario(s, RunOptions(protocol="ccp"), sink=sink)
    first = next(r for t, _, r in sink.events if t == "keyframe")
    assert [tuple(a["position"]) for a in first["agents"]] == [s.sweep_paths[j][0] for j in range(4)]
    fast = ListSink()
    run_scenario_fast(s, RunOptions(protocol="ccp"), sink=fast)
    assert fast.events == sink.events
    assert parse_scenario(scenario_to_json(s)) == s


def test_R221_base_names_and_the_centre_cell():
    assert get_base_cell("corner", 500, 200) == (0, 0) and get_base_cell("centre", 500, 200) == (249, 99)
    t = {"agents": 10, "objects": 3, "seed": 1, "area": [500, 200]}
    assert make_scenario({**t, "base": "centre"}).base == (249, 99)
    sub = make_scenario({**t, "base": "subarea"})
    assert sub.base == (0, 0) and sub.start == "subarea"
    with pytest.raises(ValueError):
        make_scenario({**t, "base": "attic"})


def test_R222_short_sweep_runs_lanes_along_the_shorter_side():
    r = Rect(0, 0, 9, 5)
    long_, short = compute_sweep_path(r, 1), compute_sweep_path(r, 1, sweep="short")
    assert long_[0][1] == long_[1][1]  # first lane along x
    assert short[0][0] == short[1][0]  # first lane along y
    covered = {(x, y) for x in range(10) for y in range(6)
               if any(max(abs(x - a), abs(y - b)) <= 1 for a, b in _cells(short))}
    assert len(covered) == 60
    s = generate_scenario(4, 5, 2, nmax=3, area=Area(40, 20), sweep="short")
    a, b = ListSink(), ListSink()
    run_scenario(s, RunOptions(protocol="hcp"), sink=a)
    run_scenario_fast(s, RunOptions(protocol="hcp"), sink=b)
    assert a.events == b.events


def _cells(path):
    from ostlab.spec.world import compute_path

    out = [path[0]]
    for w in path[1:]:
        out += compute_path(out[-1], w)
    return out


def test_R223_defaults_are_not_written_and_bad_values_refused():
    s = generate_scenario(3, 4, 1, area=Area(30, 20))
    j = scenario_to_json(s)
    assert not {"moves", "start", "sweep"} & set(j)
    assert scenario_to_json(generate_scenario(3, 4, 1, area=Area(30, 20), sweep="short"))["sweep"] == "short"
    for field, bad in (("start", "home"), ("sweep", "spiral"), ("moves", "4")):
        with pytest.raises(InputError, match=field):
            parse_scenario({**j, field: bad})
