"""The trace writer's message path (TRACE.md R1221, R1267): the mcap library's bytes, every chunk size."""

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


def _write(path, events, scenario, request, chunk_size, foxglove=False):
    with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                     keyframe_interval=10, chunk_size=chunk_size, foxglove=foxglove) as w:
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


class _LibraryWriter:
    """The mcap library's public ``Writer`` behind our McapWriter's calls (one message at a time)."""

    def __init__(self, stream, *, chunk_size, indexes, reverse_sequence=False):
        from mcap.writer import CompressionType, IndexType

        types = IndexType.ALL if indexes else IndexType.ATTACHMENT | IndexType.METADATA
        self.w = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=types,
                        enable_crcs=True, enable_data_crcs=True)
        self.messages = 0
        self.sign = -1 if reverse_sequence else 1

    def __getattr__(self, name):
        return getattr(self.w, name)

    def add_attachment(self, *, name, media_type, data):
        self.w.add_attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)

    def add_message(self, channel, log_time, data):
        self.w.add_message(channel, log_time, data, log_time, (self.sign * self.messages) & 0xFFFFFFFF)
        self.messages += 1


@pytest.mark.parametrize("foxglove", [False, True])
@pytest.mark.parametrize("chunk_size", [64, 1000, 4096, 256 * 1024])
def test_the_writer_writes_the_library_bytes_R1221(tmp_path, monkeypatch, run_events, chunk_size, foxglove):
    """R1221, R1267: each message goes to the open chunk when it is emitted; the file is exactly the one the
    mcap library's public Writer makes of the same messages, at every chunk size, with and without pictures."""
    s, request, events = run_events
    ours = _write(tmp_path / "ours.mcap", events, s, request, chunk_size, foxglove)
    monkeypatch.setattr(writer_mod, "McapWriter", _LibraryWriter)
    library = _write(tmp_path / "library.mcap", events, s, request, chunk_size, foxglove)
    assert ours == library


def test_negative_control_other_sequence_numbers_are_caught_R1221(tmp_path, monkeypatch, run_events):
    """Negative control: messages numbered otherwise (R1203's sequence) give other bytes."""
    s, request, events = run_events
    good = _write(tmp_path / "good.mcap", events, s, request, 4096)
    monkeypatch.setattr(writer_mod, "McapWriter", lambda *a, **k: _LibraryWriter(*a, reverse_sequence=True, **k))
    assert _write(tmp_path / "bad.mcap", events, s, request, 4096) != good


def _abort(path, events, scenario, request) -> bytes:
    with pytest.raises(RuntimeError):
        with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                         keyframe_interval=10) as w:
            for e in events:
                w.emit(*e)
            raise RuntimeError("killed")
    return path.read_bytes()


def test_aborted_trace_keeps_every_emitted_event_R1221(tmp_path, monkeypatch, run_events):
    """R1221: an aborted recording closes its open chunk: the same readable prefix as the library's."""
    s, request, events = run_events
    ours = _abort(tmp_path / "ours.mcap", events[:100], s, request)
    monkeypatch.setattr(writer_mod, "McapWriter", _LibraryWriter)
    assert ours == _abort(tmp_path / "library.mcap", events[:100], s, request)
    with open_trace(tmp_path / "ours.mcap") as reader:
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
