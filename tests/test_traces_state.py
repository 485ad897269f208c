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
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area
from ostlab.traces import get_state_at, iter_states, open_trace
from ostlab.traces import state as state_mod

SCENARIOS = [
    generate_scenario(4, 6, 3, area=Area(40, 20)),
    generate_scenario(3, 5, 11, nmax=3, area=Area(30, 12)),
    generate_scenario(6, 9, 7, area=Area(36, 24)),
]


@pytest.fixture(scope="module", params=range(len(SCENARIOS)))
def pair(request, tmp_path_factory):
    s = SCENARIOS[request.param]
    d = tmp_path_factory.mktemp("st")
    every, sparse = str(d / "k1.mcap"), str(d / "k29.mcap")
    record_run(RunRequest(s, RunOptions(keyframe_interval=1)), every)
    record_run(RunRequest(s, RunOptions(keyframe_interval=29)), sparse, chunk_size=4096)
    truth = {step: rec for _, step, rec in open_trace(every).events(("keyframe",))}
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
    assert final["step"] == end and all(a["state"] == "FINISH" for a in final["agents"])
    assert all(o["status"] == "delivered" for o in final["objects"])
    with pytest.raises(InputError, match="beyond the end"):
        get_state_at(r, end + 1)
    with pytest.raises(InputError, match="negative"):
        get_state_at(r, -1)
