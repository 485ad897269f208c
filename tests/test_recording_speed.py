"""The trace writer's batched message path (TRACE.md R1221): the library's bytes, every chunk size."""

from __future__ import annotations

import pytest
from mcap.writer import Writer

import ostlab.traces.writer as writer_mod
from ostlab.recording import build_run_config
from ostlab.refimpl.engine import RunOptions
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.runner import RunRequest
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import TraceWriter, open_trace


def _write(path, events, scenario, request, chunk_size):
    with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                     keyframe_interval=10, chunk_size=chunk_size) as w:
        for e in events:
            w.emit(*e)
    return path.read_bytes()


@pytest.fixture(scope="module")
def run_events():
    s = generate_scenario(4, 30, 3, area=Area(60, 24))
    o = RunOptions(protocol="hcp", keyframe_interval=10)
    sink = ListSink()
    run_scenario_fast(s, o, sink)
    return s, RunRequest(s, o, "fast"), sink.events


@pytest.mark.parametrize("chunk_size", [64, 1000, 4096, 256 * 1024])
def test_batched_writer_writes_the_library_bytes_R1221(tmp_path, monkeypatch, run_events, chunk_size):
    """R1221: batches of queued messages give the bytes of the mcap library's add_message, one by one."""
    s, request, events = run_events
    assert len(events) > 2 * writer_mod._BATCH  # several batches, and chunks closing inside them
    batched = _write(tmp_path / "batched.mcap", events, s, request, chunk_size)
    monkeypatch.setattr(writer_mod._FastWriter, "add_messages_fast",
                        lambda self, batch: [Writer.add_message(self, c, t, d, t, q) for c, t, d, q in batch])
    monkeypatch.setattr(writer_mod, "_FastMessageIndex", writer_mod.MessageIndex)
    library = _write(tmp_path / "library.mcap", events, s, request, chunk_size)
    assert batched == library


def test_negative_control_a_reordered_batch_is_caught_R1221(tmp_path, monkeypatch, run_events):
    """Negative control: a batch handed over out of order (sequence numbers swapped) changes the bytes."""
    s, request, events = run_events
    good = _write(tmp_path / "good.mcap", events, s, request, 4096)
    real = writer_mod._FastWriter.add_messages_fast
    monkeypatch.setattr(writer_mod._FastWriter, "add_messages_fast", lambda self, batch: real(self, batch[::-1]))
    assert _write(tmp_path / "bad.mcap", events, s, request, 4096) != good


def _abort(path, events, scenario, request) -> bytes:
    with pytest.raises(RuntimeError):
        with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                         keyframe_interval=10) as w:
            for e in events:
                w.emit(*e)
            raise RuntimeError("killed")
    return path.read_bytes()


def test_aborted_trace_keeps_the_queued_events_R1221(tmp_path, monkeypatch, run_events):
    """R1221: an aborted recording hands its queue over first: the same readable prefix as one by one."""
    s, request, events = run_events
    batched = _abort(tmp_path / "batched.mcap", events[:100], s, request)
    monkeypatch.setattr(writer_mod._FastWriter, "add_messages_fast",
                        lambda self, batch: [Writer.add_message(self, c, t, d, t, q) for c, t, d, q in batch])
    assert batched == _abort(tmp_path / "library.mcap", events[:100], s, request)
    with open_trace(tmp_path / "batched.mcap") as reader:
        last = events[99][1]
        assert len(list(reader.events())) == sum(1 for e in events[:100] if e[1] < last)  # complete steps (R1212)


def test_runs_pause_the_cyclic_collector_and_resume_it_R1956(monkeypatch):
    """R1956: execute_run pauses gc during the engine call only, restores it after (errors too), same result."""
    import gc

    from ostlab import runner

    states = []

    def probe(engine_fn):
        def run(*args, **kwargs):
            states.append(gc.isenabled())
            return engine_fn(*args, **kwargs)
        return run

    s = generate_scenario(3, 6, 1, area=Area(20, 8))
    monkeypatch.setitem(runner.ENGINES, "fast", probe(runner.ENGINES["fast"]))
    assert gc.isenabled()
    paused = runner.execute_run(RunRequest(s, RunOptions(), "fast")).summary
    assert states == [False] and gc.isenabled()
    gc.disable()
    try:
        runner.execute_run(RunRequest(s, RunOptions(), "fast"))
        assert not gc.isenabled()  # a caller's own choice is kept
    finally:
        gc.enable()
    assert paused == run_scenario_fast(s, RunOptions()).summary

    def broken(*args, **kwargs):
        raise RuntimeError("engine failed")

    monkeypatch.setitem(runner.ENGINES, "fast", broken)
    with pytest.raises(RuntimeError):
        runner.execute_run(RunRequest(s, RunOptions(), "fast"))
    assert gc.isenabled()
