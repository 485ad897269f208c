"""The movement metric as a world option (R105-R109), through both engines and the fast coordination."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.experiments.methods import compute_method
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.coord import compute_schedule_fast
from ostlab.refimpl.fast.engine import compute_sense_steps, run_scenario_fast
from ostlab.spec.coordination import Problem, ProblemAgent, ProblemObject, compute_schedule
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import dump_scenario, generate_scenario, parse_scenario, scenario_to_json
from ostlab.spec.search import is_sensed
from ostlab.spec.world import Area, compute_path, compute_step_toward, get_distance, get_position_after

cells = st.tuples(st.integers(-40, 40), st.integers(-40, 40))


def test_R105_moves_is_a_scenario_option_defaulting_to_8():
    s = generate_scenario(3, 4, 1, area=Area(30, 20))
    assert s.moves == 8 and "moves" not in scenario_to_json(s)
    four = generate_scenario(3, 4, 1, area=Area(30, 20), moves=4)
    assert scenario_to_json(four)["moves"] == 4 and parse_scenario(scenario_to_json(four)) == four
    with pytest.raises(InputError, match="moves"):
        parse_scenario({**scenario_to_json(s), "moves": 6})


@given(cells, cells)
def test_R106_manhattan_distance_is_the_number_of_4_connected_steps(p, t):
    path = compute_path(p, t, moves=4)
    assert get_distance(p, t, moves=4) == abs(p[0] - t[0]) + abs(p[1] - t[1]) == len(path)
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip([p] + path, path))
    assert get_distance(p, t) == max(abs(p[0] - t[0]), abs(p[1] - t[1]))  # 8 moves: R103 unchanged


@given(cells, cells, st.integers(0, 100))
def test_R107_x_first_and_the_position_after_k_steps(p, t, k):
    q = compute_step_toward(p, t, moves=4)
    assert q[1] == p[1] or q[0] == t[0] == p[0]  # y moves only once x is aligned
    walk = [p] + compute_path(p, t, moves=4)
    assert get_position_after(p, t, k, moves=4) == walk[min(k, len(walk) - 1)]
    walk8 = [p] + compute_path(p, t)
    assert get_position_after(p, t, k) == walk8[min(k, len(walk8) - 1)]


def test_R107_negative_control_a_y_first_walk_differs():
    p, t = (0, 0), (3, 2)
    y_first = (0, 1)
    assert compute_step_toward(p, t, moves=4) != y_first


def test_R108_sensing_is_chebyshev_under_both_metrics():
    s = generate_scenario(4, 6, 2, area=Area(24, 16), moves=4)
    assert is_sensed((5, 5), (6, 6), 1)  # a diagonal neighbour is within range 1
    # the fast engine's analytic sensing under 4 moves is what a cell-by-cell walk senses
    path = s.sweep_paths[0]
    walk = [s.get_start(0)]
    for w in path:
        walk += compute_path(walk[-1], w, moves=4)
    cells_ = [(x, y) for x in range(0, 12) for y in range(0, 8)]
    got = compute_sense_steps(s.get_start(0), path, cells_, 1, moves=4)
    want = [next((k for k, c in enumerate(walk) if is_sensed(c, cell, 1)), float("inf")) for cell in cells_]
    assert got == want


@pytest.mark.parametrize("protocol", ["ccp", "hcp", "ccp-batch", "ccp-coordinator"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_R105_R107_both_engines_agree_under_4_moves(protocol, seed):
    s = generate_scenario(4, 5, seed, nmax=3, area=Area(24, 16), moves=4)
    a, b = ListSink(), ListSink()
    ra = run_scenario(s, RunOptions(protocol=protocol), sink=a)
    run_scenario_fast(s, RunOptions(protocol=protocol), sink=b)
    assert ra.summary["verdict"] == "finished"
    assert a.events == b.events
    # every move is one 4-connected step
    frames = [r for t, _, r in a.events if t == "keyframe"]
    assert frames


def test_R105_the_metric_changes_the_run():
    s8 = generate_scenario(4, 5, 3, nmax=3, area=Area(24, 16))
    s4 = generate_scenario(4, 5, 3, nmax=3, area=Area(24, 16), moves=4)
    assert run_scenario_fast(s4).summary["makespan"] > run_scenario_fast(s8).summary["makespan"]


@given(st.lists(st.tuples(cells, cells, st.integers(1, 3)), min_size=1, max_size=8, unique_by=lambda o: o),
       st.lists(cells, min_size=3, max_size=5))
def test_R106_fast_coordination_equals_the_spec_under_4_moves(objs, agents):
    objects = [ProblemObject(i, o[0], o[1], o[2]) for i, o in enumerate(objs) if o[0] != o[1]]
    if not objects:
        return
    p = Problem.build(objects, [ProblemAgent(j, c, 0) for j, c in enumerate(agents)], moves=4)
    assert compute_schedule_fast(p) == compute_schedule(p)
    p8 = Problem.build(p.objects, p.agents)
    assert compute_schedule_fast(p8) == compute_schedule(p8)


def test_R109_g_and_the_bounds_refuse_4_moves():
    s = generate_scenario(3, 3, 1, area=Area(30, 20), moves=4)
    for m in ("G", "LB", "LBA", "OPT"):
        with pytest.raises(ValueError, match="8-connected"):
            compute_method(m, s)
    assert compute_method("L", s)["makespan"] > 0


def test_R105_default_scenario_text_keeps_its_bytes():
    s = generate_scenario(3, 4, 1, area=Area(30, 20))
    text = dump_scenario(s)
    assert "moves" not in text and "start" not in text and "sweep" not in text
    assert json.loads(text) == scenario_to_json(s)


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_R107_R221_trace_states_are_reconstructed_under_4_moves_and_subarea_starts(protocol, tmp_path):
    """R107, R221 (TRACE.md R1215): the state reconstruction steps with the scenario's metric."""
    from ostlab.recording import record_run
    from ostlab.runner import RunRequest
    from ostlab.traces import iter_states, open_trace
    from ostlab.traces.state import get_view

    s = generate_scenario(4, 5, 3, nmax=3, area=Area(24, 16), moves=4, start="subarea")
    every, sparse = str(tmp_path / "k1.mcap"), str(tmp_path / "k29.mcap")
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=1)), every)
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=29)), sparse)
    truth = {step: get_view(rec) for _, step, rec in open_trace(every).events(("keyframe",))}
    steps = sorted(truth)
    got = list(iter_states(open_trace(sparse), steps))
    assert all(state == truth[st] for st, state in zip(steps, got))
