"""The trace writer's message path (TRACE.md R1221, R1267): the mcap library's bytes, every chunk size."""

from __future__ import annotations

import io

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.writer import Writer

import ostlab.traces.writer as writer_mod
from ostlab.recording import build_run_config
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.runner import RunRequest
from ostlab.spec.events import ListSink, get_delivered_emitter, get_fsa_emitter
from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import STEP_NS, TraceWriter, open_trace
from ostlab.traces.writer import encode_json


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

    def add_messages_at(self, channel, log_time, datas):  # R1280: what our packed records must equal
        for data in datas:
            self.add_message(channel, log_time, data)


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


def _record(path, scenario, request, chunk_size, foxglove=False, engine=run_scenario_fast):
    with TraceWriter(str(path), run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                     keyframe_interval=10, chunk_size=chunk_size, foxglove=foxglove) as w:
        engine(scenario, request.options, w)
    return path.read_bytes()


def _counted(monkeypatch, name):
    calls = []
    original = getattr(TraceWriter, name)

    def counted(self, *args):
        calls.append(args)
        return original(self, *args)
    monkeypatch.setattr(TraceWriter, name, counted)
    return calls


@pytest.mark.parametrize("protocol", ["ccp", "ccp-batch", "ccp-coordinator", "hcp"])
@pytest.mark.parametrize("chunk_size", [64, 1000, 4096, 256 * 1024])
def test_R1280_R1281_records_in_one_call_give_the_bytes_of_each(tmp_path, monkeypatch, chunk_size, protocol):
    """R1280, R1281: the fast engine hands a trace without pictures each message's delivered records and each
    fsa record's fields in one call; the file is the one of emitting every record (as a ListSink sees them)
    one by one, and the mcap library's; the step engine's (every record by emit) is the same too."""
    s = generate_scenario(4, 12, 3, area=Area(30, 16))
    request = RunRequest(s, RunOptions(protocol=protocol, keyframe_interval=10), "fast")
    sink = ListSink()
    run_scenario_fast(s, request.options, sink)
    delivered, fsa = _counted(monkeypatch, "_emit_delivered"), _counted(monkeypatch, "_emit_fsa")
    ours = _record(tmp_path / "ours.mcap", s, request, chunk_size)
    assert len(delivered) == len({e[2]["id"] for e in sink.events if e[0] == "message_delivered"}) > 0
    assert len(fsa) == sum(e[0] == "fsa" for e in sink.events) > 0
    assert {a[2] for a in fsa} == {"search", "comm", "motion", "agent"}
    assert ours == _write(tmp_path / "each.mcap", sink.events, s, request, chunk_size)
    assert ours == _record(tmp_path / "step.mcap", s, request, chunk_size, engine=run_scenario)
    monkeypatch.setattr(writer_mod, "McapWriter", _LibraryWriter)
    assert ours == _record(tmp_path / "library.mcap", s, request, chunk_size)
    assert get_delivered_emitter(ListSink()) is None and get_fsa_emitter(ListSink()) is None  # every record by emit


texts = st.text(max_size=8)  # quotes, backslashes, control and non-ASCII characters too


@given(st.sampled_from(["search", "comm", "motion", "agent"]), texts, texts, texts,
       st.integers(min_value=0, max_value=10**6), st.integers(min_value=0, max_value=10**9),
       st.one_of(st.none(), st.integers(min_value=0, max_value=10**6)))
def test_R1281_an_fsa_record_from_its_rows_bytes_is_its_canonical_json(module, source, event, to, agent, step,
                                                                        target):
    """R1281: the bytes of a record made from its row's parts are those of encoding the record (R1204)."""
    w = TraceWriter("x", run_config={}, scenario_json=scenario_to_json(generate_scenario(2, 1, 0, area=Area(8, 4))),
                    keyframe_interval=10, stream=io.BytesIO())
    got = []
    w._add = lambda channel, log_time, data: got.append((channel, log_time, data))
    for _ in range(2):  # the row's parts made, then reused
        w.emit_fsa(step, agent, module, source, event, to, target)
    record = {"step": step, "agent": agent, "module": module, "from": source, "event": event, "to": to}
    if module == "motion":
        record["target"] = target
    assert got == [(w._channels["fsa"], step * STEP_NS, encode_json(record))] * 2


def test_R1281_negative_control_motion_records_losing_their_target_are_caught(tmp_path, monkeypatch, run_events):
    """Negative control: motion records written with a null target give other bytes."""
    s, request, events = run_events
    good = _record(tmp_path / "good.mcap", s, request, 4096)
    original = TraceWriter._emit_fsa
    monkeypatch.setattr(TraceWriter, "_emit_fsa", lambda self, step, agent, module, source, event, to, target:
                        original(self, step, agent, module, source, event, to, None))
    assert _record(tmp_path / "bad.mcap", s, request, 4096) != good


def test_R1280_negative_control_delivered_records_in_another_order_are_caught(tmp_path, monkeypatch, run_events):
    """Negative control: the copies' records in reverse recipient order give other bytes."""
    s, request, events = run_events
    good = _record(tmp_path / "good.mcap", s, request, 4096)
    original = TraceWriter._emit_delivered
    monkeypatch.setattr(TraceWriter, "_emit_delivered",
                        lambda self, step, i, kind, sender, to: original(self, step, i, kind, sender, to[::-1]))
    assert _record(tmp_path / "bad.mcap", s, request, 4096) != good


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


entries = st.fixed_dictionaries({"id": st.integers(0, 300), "position": st.lists(st.integers(0, 99), min_size=2,
                                                                                  max_size=2),
                                 "status": st.sampled_from(["waiting", "carried", "delivered", 'q"\\é'])})


@given(st.lists(entries, min_size=1, max_size=12),
       st.lists(st.tuples(st.lists(st.tuples(st.integers(0, 11), entries), max_size=8), st.integers(0, 3),
                          st.booleans()), min_size=1, max_size=8))
def test_R1282_keyframes_keep_the_bytes_of_shared_entries_and_equal_their_canonical_json(first, changes):
    """R1282: every keyframe's bytes are its canonical JSON, whatever entries it shares with the last one
    (a few or most replaced, another length, another record shape)."""
    w = TraceWriter("x", run_config={}, scenario_json=scenario_to_json(generate_scenario(2, 1, 0, area=Area(8, 4))),
                    keyframe_interval=10, stream=io.BytesIO())
    objects = list(first)
    for step, (replaced, grow, odd) in enumerate(changes):
        objects = list(objects)  # a new list, most entries the same dicts (R1272)
        for i, entry in replaced:
            objects[i % len(objects)] = entry
        objects += [dict(first[0], id=1000 + k) for k in range(grow if step % 3 == 2 else 0)]
        record = {"step": step, "agents": [{"id": 0, "position": [step, 1], "state": "S"}], "objects": objects}
        if odd and step % 4 == 3:
            record["extra"] = 1  # another shape: encoded in one call
        assert w._encode_keyframe(record) == encode_json(record)


def test_R1282_negative_control_a_replaced_entry_keeping_old_bytes_is_caught(tmp_path, monkeypatch, run_events):
    """Negative control: entries never seen as replaced keep stale bytes, and the fast engine's trace is no
    longer the step engine's."""
    s, request, events = run_events
    monkeypatch.setattr(writer_mod, "is_not", lambda a, b: False)
    fast = _record(tmp_path / "fast.mcap", s, request, 4096)
    assert fast != _record(tmp_path / "step.mcap", s, request, 4096, engine=run_scenario)
