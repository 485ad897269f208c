"""Reconstructing the world state at a step from keyframes and events (spec/TRACE.md R1215).

The ground truth is independent of the reconstruction: the same run recorded with a keyframe at
every step (the engine's own configuration), compared with states rebuilt from a trace whose
keyframes are far apart.
"""

from __future__ import annotations

import pytest

from ostlab.recording import record_run
from ostlab.refimpl.engine import RunOptions
from ostlab.runner import RunRequest
from ostlab.spec.errors import InputError
from ostlab.spec.faults import parse_fault_schedule
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area
from ostlab.spec.machines import PROTOCOLS
from ostlab.traces import get_state_at, iter_states, open_trace
from ostlab.traces import state as state_mod
from ostlab.traces.state import get_view

SCENARIOS = [
    generate_scenario(4, 6, 3, area=Area(40, 20)),
    generate_scenario(3, 5, 11, nmax=3, area=Area(30, 12)),
    generate_scenario(6, 9, 7, area=Area(36, 24)),
]


CASES = [(p, k) for p in sorted(PROTOCOLS) for k in range(len(SCENARIOS))]


@pytest.fixture(scope="module", params=CASES, ids=[f"{p}-{k}" for p, k in CASES])
def pair(request, tmp_path_factory):
    protocol, k = request.param
    s = SCENARIOS[k]
    d = tmp_path_factory.mktemp("st")
    every, sparse = str(d / "k1.mcap"), str(d / "k29.mcap")
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=1)), every)
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=29)), sparse, chunk_size=4096)
    truth = {step: get_view(rec) for _, step, rec in open_trace(every).events(("keyframe",))}
    return truth, sparse


def test_R1215_every_step_reconstructed_equals_the_engine_configuration(pair):
    truth, sparse = pair
    steps = sorted(truth)
    assert len(steps) > 60
    got = list(iter_states(open_trace(sparse), steps))
    assert len(got) == len(steps)
    for st, state in zip(steps, got):
        assert state == truth[st], f"step {st}"


def test_R1215_single_steps_from_the_nearest_keyframe(pair):
    truth, sparse = pair
    r = open_trace(sparse)
    last = max(truth)
    for st in (0, 1, 28, 29, 30, 57, last // 2, last):
        assert get_state_at(r, st) == truth[st]


def test_R1215_R1262_sparse_steps_take_empty_steps_in_one_go_exactly(pair, monkeypatch):
    """R1215, R1262: asked for every 7th step, the reconstruction takes the steps without events between
    in one go and still equals the engine's configuration; a jump that moves one step only is caught."""
    truth, sparse = pair
    steps = sorted(set(sorted(truth)[::7]) | {max(truth)})
    got = list(iter_states(open_trace(sparse), steps))
    assert [st for st, g in zip(steps, got) if g != truth[st]] == []
    monkeypatch.setattr(state_mod, "process_move_phases", lambda state, ctx, n: state_mod.process_move_phase(state, ctx))
    got = list(iter_states(open_trace(sparse), steps))
    assert any(g != truth[st] for st, g in zip(steps, got))


def test_R1215_negative_control_without_the_move_phase_it_is_wrong(pair, monkeypatch):
    """A reconstruction that skips the move phase (R606 d) is caught by the comparison."""
    truth, sparse = pair
    monkeypatch.setattr(state_mod, "process_move_phase", lambda state, ctx: None)
    steps = sorted(truth)[:60]
    got = list(iter_states(open_trace(sparse), steps))
    assert any(state != truth[st] for st, state in zip(steps, got))


def test_R1215_negative_control_ignoring_targets_is_wrong(pair, monkeypatch):
    """Without the motion target of R1215 the carried objects and helpers go astray."""
    truth, sparse = pair
    original = state_mod.process_step_events

    def without_targets(state, events, ctx):
        original(state, [(t, {k: v for k, v in r.items() if k != "target"}) for t, r in events], ctx)

    monkeypatch.setattr(state_mod, "process_step_events", without_targets)
    try:
        got = list(iter_states(open_trace(sparse), sorted(truth)))
        wrong = any(state != truth[st] for st, state in zip(sorted(truth), got))
    except InputError as err:  # an agent helping without a known target cannot be moved
        wrong = "without a known target" in str(err)
    assert wrong


def test_R1215_steps_outside_the_trace_are_input_errors(pair):
    truth, sparse = pair
    r = open_trace(sparse)
    end = r.summary["steps"]  # the final configuration, after the last step, is defined
    final = get_state_at(r, end)
    if r.summary["verdict"] == "finished":
        assert final["step"] == end and all(a["state"] == "FINISH" for a in final["agents"])
        assert all(o["status"] == "delivered" for o in final["objects"])
    with pytest.raises(InputError, match="beyond the end"):
        get_state_at(r, end + 1)
    with pytest.raises(InputError, match="negative"):
        get_state_at(r, -1)


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
@pytest.mark.parametrize("crash_step", [30, 100, 150])
def test_R1215_crashed_agents_and_dropped_objects_stand_still(protocol, crash_step, tmp_path):
    """With a crash (R2014) the reconstruction still equals the engine's configuration at every step."""
    faults = parse_fault_schedule({"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": crash_step}]})
    s = generate_scenario(5, 8, 4, area=Area(40, 20))
    every, sparse = str(tmp_path / "k1.mcap"), str(tmp_path / "k23.mcap")
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=1, faults=faults)), every)
    record_run(RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=23, faults=faults)), sparse)
    truth = {st: get_view(r) for _, st, r in open_trace(every).events(("keyframe",))}
    assert max(truth) > crash_step
    got = list(iter_states(open_trace(sparse), sorted(truth)))
    assert [st for st, g in zip(sorted(truth), got) if g != truth[st]] == []
    # and from a keyframe after the crash, with no crash event in sight
    assert get_state_at(open_trace(sparse), max(truth)) == truth[max(truth)]
