"""The recording fast path (TRACE.md R1222-R1224): templates, the events the deriver sees, untouched records."""

from __future__ import annotations

import copy

import orjson
import pytest
from hypothesis import given
from hypothesis import strategies as st

import ostlab.traces.foxglove as foxglove_mod
import ostlab.traces.writer as writer_mod
from ostlab.recording import build_run_config
from ostlab.refimpl.engine import RunOptions
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.runner import RunRequest
from ostlab.spec.events import TOPICS, ListSink
from ostlab.spec.faults import parse_fault_schedule
from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import TraceWriter
from ostlab.traces.foxglove import STATE_COLORS, STEP_NS, SceneDeriver, _Template

SCEN = generate_scenario(4, 12, 7, area=Area(30, 16))
DERIVER = SceneDeriver(SCEN)
_SORTED = orjson.OPT_SORT_KEYS


def _ts(step: int) -> tuple[int, int]:
    return divmod(step * STEP_NS, 1_000_000_000)


cells = st.tuples(st.integers(min_value=0, max_value=10_000), st.integers(min_value=0, max_value=10_000))
steps = st.integers(min_value=0, max_value=10**9)


@given(st.integers(min_value=0, max_value=999), cells, st.sampled_from(sorted(STATE_COLORS) + ["ODD_STATE"]),
       st.booleans(), st.one_of(st.none(), st.integers(min_value=0, max_value=10**6)), steps)
def test_R1222_an_agent_template_gives_the_bytes_of_encoding_the_agent(ident, cell, state, down, target, step):
    """R1222: an agent entity filled from its template is the canonical JSON of the entity."""
    a = {"id": ident, "position": list(cell), "state": state, "target": target}
    sec, nsec = _ts(step)
    want = orjson.dumps(DERIVER._agent(step, a, down, {"sec": sec, "nsec": nsec}), option=_SORTED)
    assert DERIVER._agent_bytes(step, a, down, sec, nsec) == want


@given(st.sampled_from([o.id for o in SCEN.objects] + [10**6]), cells,
       st.sampled_from(["waiting", "carried", "delivered"]), steps)
def test_R1222_an_object_template_gives_the_bytes_of_encoding_the_object(ident, cell, status, step):
    """R1222: an object entity (agents needed, destination shown unless delivered) from its template."""
    o = {"id": ident, "position": list(cell), "status": status}
    sec, nsec = _ts(step)
    want = orjson.dumps(DERIVER._object(step, o, {"sec": sec, "nsec": nsec}), option=_SORTED)
    assert DERIVER._object_bytes(step, o, sec, nsec) == want


@given(steps)
def test_R1222_area_and_picture_head_templates(step):
    """R1222: the area entity and a whole picture (R1260's deletion first) from templates."""
    assert DERIVER._area_bytes(step) == orjson.dumps(DERIVER._area(step), option=_SORTED)
    entities = [b'{"a":1}', b'{"b":2}']
    topic, at, data = SceneDeriver._picture("/foxglove/agents", step, entities)
    assert (topic, at) == ("/foxglove/agents", step)
    want = {"deletions": [foxglove_mod._deletion(step)], "entities": [{"a": 1}, {"b": 2}]}
    assert data == orjson.dumps(want, option=_SORTED)


def test_R1222_a_float_cell_is_encoded_the_slow_way():
    """R1222: a value of another type than the template's (a float cell) gives the slow encoding."""
    a = {"id": 1, "position": [2.5, 3], "state": "SEARCHING", "target": None}
    want = orjson.dumps(DERIVER._agent(7, a, False, {"sec": 0, "nsec": 700_000_000}), option=_SORTED)
    assert DERIVER._agent_bytes(7, a, False, 0, 700_000_000) == want
    assert b"2.5" in want


def test_R1222_negative_control_a_template_with_swapped_slots_is_caught():
    """Negative control: a template whose builder swaps the cell's coordinates fills different bytes."""
    good = _Template(lambda x, y: {"position": {"x": x, "y": y}}, "dd")
    bad = _Template(lambda x, y: {"position": {"x": y, "y": x}}, "dd")
    assert good.fill((3, 4)) == orjson.dumps({"position": {"x": 3, "y": 4}}, option=_SORTED)
    assert bad.fill((3, 4)) != good.fill((3, 4))


def _runs():
    """(request, events) of runs covering keyframes, carries, HCP, ccp-batch and a crash (R2014)."""
    s = generate_scenario(5, 20, 3, area=Area(40, 30))
    crash = parse_fault_schedule({"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": 300}]})
    out = []
    for o in (RunOptions(protocol="ccp", keyframe_interval=7), RunOptions(protocol="hcp", keyframe_interval=11),
              RunOptions(protocol="ccp-batch"), RunOptions(protocol="ccp", faults=crash)):
        sink = ListSink()
        run_scenario_fast(s, o, sink)
        out.append((RunRequest(s, o, "fast"), sink.events))
    return out


@pytest.fixture(scope="module")
def runs():
    return _runs()


def _write(path, request, events) -> bytes:
    """The run with its pictures (R1270), which the deriver of R1222-R1224 makes."""
    with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                     keyframe_interval=request.options.keyframe_interval, foxglove=True) as w:
        for e in events:
            w.emit(*e)
    return path.read_bytes()


def test_R1223_the_deriver_sees_what_changes_it_and_the_bytes_are_those_of_every_event(tmp_path, monkeypatch, runs):
    """R1223: handing the deriver only state-changing events (and each new step) writes the bytes of
    handing it every event, and looking at every topic for a log message changes nothing."""
    fast = [_write(tmp_path / f"f{k}.mcap", r, e) for k, (r, e) in enumerate(runs)]
    monkeypatch.setattr(writer_mod, "_SCENE_EVENTS", frozenset(TOPICS))
    monkeypatch.setattr(writer_mod, "_LOGGED", frozenset(TOPICS))
    every = [_write(tmp_path / f"e{k}.mcap", r, e) for k, (r, e) in enumerate(runs)]
    assert fast == every


def test_R1223_negative_control_a_deriver_blind_to_fsa_events_is_caught(tmp_path, monkeypatch, runs):
    """Negative control: a deriver that is not handed fsa events (targets, module states) writes other bytes."""
    request, events = runs[0]
    good = _write(tmp_path / "good.mcap", request, events)
    monkeypatch.setattr(writer_mod, "_SCENE_EVENTS", writer_mod._SCENE_EVENTS - {"fsa"})
    assert _write(tmp_path / "bad.mcap", request, events) != good


def test_R1224_the_writer_never_changes_the_events_it_is_given(tmp_path, runs):
    """R1224: after recording, every event record is as the engine made it (the live state is a copy)."""
    for k, (request, events) in enumerate(runs):
        before = copy.deepcopy(events)
        _write(tmp_path / f"t{k}.mcap", request, events)
        assert events == before


def test_R1224_negative_control_a_live_state_sharing_the_keyframe_is_caught(tmp_path, monkeypatch, runs):
    """Negative control: a live state that shares the keyframe's agent dicts changes the recorded events."""
    request, events = runs[0]
    before = copy.deepcopy(events)
    monkeypatch.setattr(foxglove_mod, "_copy_keyframe", lambda record: dict(record))
    _write(tmp_path / "shared.mcap", request, events)
    assert events != before


def test_R1215_state_functions_take_a_context_of_another_shape(runs):
    """R1215: process_step_events / process_move_phase(s) give the same states with a plain context
    (the run-level validator's: protocol, motion, scenario, paths, objects) as with _Context's memos."""
    from types import SimpleNamespace

    from ostlab.traces.state import _Context, process_move_phase, process_move_phases, process_step_events

    request, events = runs[1]  # HCP
    s = request.scenario
    rich = _Context(run_config=build_run_config(request), scenario_json=scenario_to_json(s))
    plain = SimpleNamespace(protocol=rich.protocol, motion=rich.motion, scenario=s, paths=s.sweep_paths,
                            objects={o.id: o for o in s.objects}, crash_at={})
    first = next(r for t, _, r in events if t == "keyframe")
    states = {id(c): copy.deepcopy(first) for c in (rich, plain)}
    by_step: dict[int, list] = {}
    for t, step, r in events:
        if t != "keyframe":
            by_step.setdefault(step, []).append((t, r))
    for step in range(0, 60):
        for c in (rich, plain):
            process_step_events(states[id(c)], by_step.get(step, []), c)
            process_move_phase(states[id(c)], c)
            process_move_phases(states[id(c)], c, step % 3)
        assert states[id(rich)] == states[id(plain)]
    assert states[id(rich)] != first
