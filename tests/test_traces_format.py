"""The trace format: what the writer puts in the file (spec/TRACE.md R1201-R1209, R1216, R1266-R1271)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from ostlab.recording import build_run_config, record_run
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.runner import RunRequest, execute_run
from ostlab.spec import SPEC_VERSION
from ostlab.spec.events import TOPICS, ListSink
from ostlab.spec.scenario import generate_scenario, parse_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import STEP_NS, TRACE_FORMAT, TraceWriter, open_trace
from ostlab.traces.format import (
    ALL_TOPICS,
    LIBRARY,
    AGENTS_TOPIC,
    AREA_TOPIC,
    LOG_TOPIC,
    OBJECTS_TOPIC,
    PROGRESS_TOPIC,
    SCENE_TOPICS,
    SCHEMA_DIR,
    get_schema_bytes,
    get_schema_name,
)

ROOT = Path(__file__).resolve().parent.parent
FOXGLOVE = Path(__file__).resolve().parent / "data" / "foxglove"


def small_scenario(seed: int = 3):
    return generate_scenario(4, 6, seed, area=Area(40, 20))


def _recorded(folder, foxglove: bool):
    """A small run recorded with small chunks (many chunks), and the events the engine reported."""
    path = str(folder / ("small-foxglove.mcap" if foxglove else "small.mcap"))
    request = RunRequest(small_scenario(), RunOptions(keyframe_interval=10))
    sink = ListSink()
    execute_run(request, sink)
    record_run(request, path, chunk_size=2048, foxglove=foxglove)
    return path, request, sink


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    """The run as ostlab-trace/2 records it (events only)."""
    return _recorded(tmp_path_factory.mktemp("fmt"), False)


@pytest.fixture(scope="module")
def foxtrace(tmp_path_factory):
    """R1270: the same run recorded with the picture channels (``ostlab run --foxglove``)."""
    return _recorded(tmp_path_factory.mktemp("fox"), True)


def _chunks(path):
    """Every chunk record of the file, read linearly (a plain /2 trace has no chunk index, R1268)."""
    from mcap.records import Chunk

    with open(path, "rb") as fh:
        return [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]


def _messages(path):
    with open(path, "rb") as fh:
        r = make_reader(fh)
        return [(c.topic, s.name, m.log_time, m.data) for s, c, m in r.iter_messages(log_time_order=False)]


def test_R1201_R1202_header_profile_and_fixed_library(trace):
    path, _, _ = trace
    with open(path, "rb") as fh:
        header = make_reader(fh).get_header()
    assert header.profile == TRACE_FORMAT == "ostlab-trace/2"
    assert header.library == LIBRARY and not any(ch.isdigit() for ch in LIBRARY.replace("/2", ""))
    assert open_trace(path).format == TRACE_FORMAT


def test_R1203_log_time_is_step_times_100ms(trace):
    path, _, sink = trace
    events = [(t, s) for t, s, _ in sink.events]
    msgs = [(topic, lt) for topic, _, lt, _ in _messages(path) if topic in TOPICS]
    assert STEP_NS == 100_000_000
    assert [(t, s * 100_000_000) for t, s in events] == msgs


def test_R1204_one_message_per_event_canonical_json_on_its_own_channel(trace):
    path, _, sink = trace
    msgs = [(topic, name, data) for topic, name, _, data in _messages(path) if topic in TOPICS]
    assert len(msgs) == len(sink.events)
    for (topic, name, data), (etopic, _, record) in zip(msgs, sink.events):
        assert topic == etopic and name == f"ostlab.{topic}"
        # canonical JSON, exactly as json.dumps(sort_keys, compact) gives (independent of orjson)
        assert data == json.dumps(json.loads(json.dumps(record)), sort_keys=True, separators=(",", ":")).encode()


@pytest.mark.parametrize("which", ["trace", "foxtrace"])
def test_R1204_schemas_are_the_spec_files_and_every_message_validates(which, request):
    """R1204, R1266, R1270: a /2 trace registers the event channels only; with pictures, then those of R1208."""
    path, _, sink = request.getfixturevalue(which)
    topics = list(TOPICS) if which == "trace" else list(ALL_TOPICS)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert list(by_topic) == topics  # registration order, ids 1..
    assert [c.id for c in summary.channels.values()] == list(range(1, len(topics) + 1))
    validators = {}
    for topic, schema in by_topic.items():
        assert schema.encoding == "jsonschema" and schema.name == get_schema_name(topic)
        assert schema.data == get_schema_bytes(topic)
        doc = json.loads(schema.data)
        jsonschema.Draft202012Validator.check_schema(doc)
        validators[topic] = jsonschema.Draft202012Validator(doc)
    for c in summary.channels.values():
        assert c.message_encoding == "json"
    seen = set()
    for topic, _, _, data in _messages(path):
        validators[topic].validate(json.loads(data))
        seen.add(topic)
    assert {t for t, _, _ in sink.events} <= seen and len(seen) >= 8  # every topic the run emitted


def test_R1204_schema_validation_catches_a_bad_record():
    """Negative control for the validation above: a record missing a field is rejected."""
    v = jsonschema.Draft202012Validator(json.loads(get_schema_bytes("fsa")))
    with pytest.raises(jsonschema.ValidationError):
        v.validate({"step": 1, "agent": 0, "module": "search", "from": "A", "event": "e"})


def test_R1205_run_config_and_scenario_are_enough_to_rerun(trace):
    path, request, _ = trace
    r = open_trace(path)
    cfg = r.run_config
    assert cfg == json.loads(json.dumps(build_run_config(request)))
    assert cfg["spec_version"] == SPEC_VERSION and cfg["engine"] == "step" and cfg["protocol"] == "ccp"
    assert cfg["options"] == request.options.to_json() and cfg["seed"] == request.scenario.seed
    assert parse_scenario(r.scenario_json) == request.scenario
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        att = [(a.name, a.media_type, a.log_time, a.create_time) for a in reader.iter_attachments()]
    assert meta["ostlab.run"]["format"] == TRACE_FORMAT
    assert json.loads(meta["ostlab.run"]["run_config"]) == cfg
    assert att == [("scenario.json", "application/json", 0, 0)]
    assert set(cfg) == {"format", "scenario", "protocol", "options", "engine", "seed", "spec_version",
                        "ostlab_version"}  # and no path, clock or host
    assert cfg["scenario"] == "scenario.json"


def test_R1206_chunked_zstd_with_crcs(trace):
    import zlib

    import zstandard

    path, _, _ = trace
    chunks = _chunks(path)
    assert len(chunks) > 5
    assert {c.compression for c in chunks} == {"zstd"}
    for c in chunks:
        raw = zstandard.decompress(c.data, max_output_size=c.uncompressed_size)
        assert len(raw) == c.uncompressed_size and zlib.crc32(raw) == c.uncompressed_crc
    biggest = max(len(d) + 31 for _, _, _, d in _messages(path))
    # a chunk closes once it passes the size (the first also holds the schemas and channels)
    assert all(c.uncompressed_size <= 2048 + biggest for c in chunks[1:])


def test_R1268_a_plain_trace_has_no_message_or_chunk_index_and_an_export_has_both(trace, foxtrace):
    """R1268: /2 without pictures: no message index records and no chunk indexes; with pictures, both
    (one message index per channel of each chunk), so Foxglove can seek."""
    from mcap.records import ChunkIndex, MessageIndex

    for (path, _, _), indexed in ((trace, False), (foxtrace, True)):
        with open(path, "rb") as fh:
            records = list(StreamReader(fh).records)
        n_chunks = sum(1 for c in _chunks(path))
        assert any(isinstance(r, MessageIndex) for r in records) == indexed
        assert sum(1 for r in records if isinstance(r, ChunkIndex)) == (n_chunks if indexed else 0)


def test_R1207_official_mcap_reader_reads_summary_index_and_all_messages(trace):
    """The official Python reader, with its summary and index, agrees with ours."""
    path, _, sink = trace
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
        indexed = sum(1 for _ in reader.iter_messages(log_time_order=True))
    ours = open_trace(path).channel_counts()
    assert counts == ours
    assert indexed == stats.message_count == sum(ours.values())
    events = {t: 0 for t in TOPICS}
    for t, _, _ in sink.events:
        events[t] += 1
    assert {t: ours.get(t, 0) for t in TOPICS} == events
    assert open_trace(path).summary == json.loads(json.dumps(sink.of("summary")[0]))


def test_R1208_foxglove_messages_validate_against_foxglove_published_schemas(foxtrace):
    """R1208, R1260: every message of every Foxglove channel validates against @foxglove/schemas."""
    path, _, _ = foxtrace
    scene = json.loads((FOXGLOVE / "foxglove.SceneUpdate.json").read_text())
    official = {t: scene for t in SCENE_TOPICS}
    official[LOG_TOPIC] = json.loads((FOXGLOVE / "foxglove.Log.json").read_text())
    check = {t: (jsonschema.Draft202012Validator(official[t]),
                 jsonschema.Draft202012Validator(json.loads(get_schema_bytes(t)))) for t in official}
    n = {t: 0 for t in official}
    for topic, name, _, data in _messages(path):
        if topic in official:
            msg = json.loads(data)
            for v in check[topic]:
                v.validate(msg)
            assert name == official[topic]["title"]
            n[topic] += 1
    assert all(n[t] >= 2 for t in SCENE_TOPICS) and n[LOG_TOPIC] >= 5
    with pytest.raises(jsonschema.ValidationError):  # negative control: a broken log fails Foxglove's schema
        jsonschema.validate({"timestamp": {"sec": 0, "nsec": 0}, "level": 9, "message": "x", "name": "n",
                             "file": "f", "line": 0}, official[LOG_TOPIC])


def _latest_per_topic(msgs, t):
    """What Foxglove shows after seeking to log time ``t``: the latest message of each topic at or before t."""
    out = {}
    for topic, _, lt, data in msgs:
        if lt <= t:
            out[topic] = (lt, json.loads(data))
    return out


def test_R1260_whatever_a_viewer_seeks_to_it_shows_the_whole_scene(foxtrace):
    """R1260-R1262 (R1262: the writer's live state): after a seek to any step, the latest message of each scene topic together show the
    area, every agent and every object, each where the trace says it is at that message's step."""
    from ostlab.traces.state import iter_states

    path, request, _ = foxtrace
    msgs = sorted(_messages(path), key=lambda m: m[2])  # by log time, file order within
    with open_trace(path) as reader:
        last = reader.summary["steps"]
        states = {s["step"]: s for s in iter_states(reader, list(range(last + 1)), with_down=True)}
    agents = {f"agent/{j}" for j in range(request.scenario.agents)}
    objects = {f"object/{o.id}" for o in request.scenario.objects}
    for k in list(range(0, last + 1, 7)) + [last]:
        seen = _latest_per_topic(msgs, k * STEP_NS)
        assert set(SCENE_TOPICS) <= set(seen)
        ids = {e["id"] for t in SCENE_TOPICS for e in seen[t][1]["entities"]}
        assert ids == {"area"} | agents | objects
        for t in (AGENTS_TOPIC, OBJECTS_TOPIC):
            lt, msg = seen[t]
            assert msg["deletions"] and msg["deletions"][0]["type"] == 1  # a whole picture replaces the last
            # R1261: agents (and carried objects) are at most MOTION_STRIDE steps old; the objects topic
            # holds only objects at rest, so its latest message is the state at k itself
            at = states[lt // STEP_NS] if t == AGENTS_TOPIC else states[k]
            if t == AGENTS_TOPIC:
                assert k - lt // STEP_NS <= 10
            where = {f"agent/{a['id']}": a["position"] for a in at["agents"]}
            where.update({f"object/{o['id']}": o["position"] for o in at["objects"]})
            status = {f"object/{o['id']}": o["status"] for o in at["objects"]}
            for e in msg["entities"]:
                p = (e["spheres"] or e["cubes"])[0]["pose"]["position"]
                assert [p["x"], p["y"]] == where[e["id"]], (k, e["id"])
                if e["id"] in status:
                    assert dict((m["key"], m["value"]) for m in e["metadata"])["status"] == status[e["id"]]
                    assert (status[e["id"]] == "carried") == (t == AGENTS_TOPIC)


def test_R1261_scene_updates_follow_changes_not_only_keyframes(foxtrace):
    """R1261: agents are redrawn between keyframes while they move, at most every MOTION_STRIDE steps,
    and at once on a change of state; the number of updates is bounded by steps / stride + changes."""
    from ostlab.traces.foxglove import MOTION_STRIDE

    path, request, sink = foxtrace
    steps = [lt // STEP_NS for topic, _, lt, _ in _messages(path) if topic == AGENTS_TOPIC]
    keyframes = {s for t, s, _ in sink.events if t == "keyframe"}
    assert any(s not in keyframes for s in steps)
    changes = sum(1 for t, _, r in sink.events if t == "fsa" and r["module"] == "agent")
    last = sink.of("summary")[0]["steps"]
    assert len(steps) <= last // MOTION_STRIDE + len(keyframes) + changes + 2
    # negative control: the old scheme (keyframes only) would leave agents up to 10 steps behind here
    assert max(b - a for a, b in zip(steps, steps[1:])) <= MOTION_STRIDE


def test_R1263_progress_counts_objects_over_time(foxtrace):
    """R1263: /ostlab/progress holds waiting/carried/delivered counts, ending with every object delivered."""
    path, request, sink = foxtrace
    rows = [json.loads(d) for t, _, _, d in _messages(path) if t == PROGRESS_TOPIC]
    assert rows[0]["waiting"] == len(request.scenario.objects) and rows[0]["delivered"] == 0
    assert all(r["waiting"] + r["carried"] + r["delivered"] == r["objects"] for r in rows)
    assert rows[-1]["delivered"] == sink.of("summary")[0]["delivered"]
    assert [r["delivered"] for r in rows] == sorted(r["delivered"] for r in rows)


def test_R1264_a_trace_with_the_earlier_scene_topic_still_reads(tmp_path):
    """R1264: a trace written with the single /foxglove/scene topic of earlier versions is still read."""
    from mcap.writer import Writer as McapWriter

    from ostlab.traces.format import LEGACY_SCENE_TOPIC, RUN_METADATA, SCENARIO_ATTACHMENT
    from ostlab.traces.writer import encode_json, encode_run_metadata

    s = scenario_to_json(small_scenario())
    path = tmp_path / "old.mcap"
    with open(path, "wb") as fh:
        w = McapWriter(fh)
        w.start(profile=TRACE_FORMAT, library=LIBRARY)
        w.add_metadata(RUN_METADATA, encode_run_metadata({"protocol": "ccp"}, 10))
        w.add_attachment(create_time=0, log_time=0, name=SCENARIO_ATTACHMENT, media_type="application/json",
                         data=encode_json(s))
        sid = w.register_schema("foxglove.SceneUpdate", "jsonschema", get_schema_bytes(AREA_TOPIC))
        cid = w.register_channel(LEGACY_SCENE_TOPIC, "json", sid)
        fsid = w.register_schema("ostlab.fsa", "jsonschema", get_schema_bytes("fsa"))
        fcid = w.register_channel("fsa", "json", fsid)
        w.add_message(cid, 0, b'{"deletions":[],"entities":[]}', 0)
        w.add_message(fcid, 0, encode_json({"step": 0, "agent": 0, "module": "search", "from": "A", "event": "e",
                                            "to": "B"}), 0)
        w.finish()
    with open_trace(str(path)) as reader:
        assert [t for t, _, _ in reader.events()] == ["fsa"]


def test_R1209_byte_identical_across_processes_and_hash_seeds(tmp_path):
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps(scenario_to_json(small_scenario(5))))
    outs = []
    for seed in ("0", "4242"):
        out = tmp_path / f"t{seed}.mcap"
        env = dict(os.environ, PYTHONHASHSEED=seed)
        env.pop("OSTLAB_DEBUG", None)
        p = subprocess.run([sys.executable, "-m", "ostlab", "run", str(scen), "--trace", str(out), "--json"],
                           capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and len(outs[0]) > 1000


def _mcap_calls(w, ours: bool) -> None:
    """The same records through our writer (``ours``) or the mcap library's public Writer."""
    w.start(profile="p", library="l")
    w.add_metadata("ostlab.run", {"a": "1", "b": "x"})
    if ours:
        w.add_attachment(name="s.json", media_type="application/json", data=b"{}")
    else:
        w.add_attachment(create_time=0, log_time=0, name="s.json", media_type="application/json", data=b"{}")
    c1 = w.register_channel("t1", "json", w.register_schema("a", "jsonschema", b"{}"), {})
    c2 = w.register_channel("t2", "json", w.register_schema("b", "jsonschema", b"{}"), {})
    for i in range(3000):
        t, data = (i // 7) * 100, (b'{"x":%d}' % i) * (1 + i % 5)
        if ours:
            w.add_message(c1 if i % 3 else c2, t, data)
        else:
            w.add_message(c1 if i % 3 else c2, t, data, t, i)
    w.flush()
    w.add_metadata("ostlab.summary", {"s": "{}"})
    w.finish()


@pytest.mark.parametrize("indexes", [True, False])
def test_R1267_our_mcap_writer_writes_the_library_bytes(indexes):
    """R1267: our MCAP writer gives exactly the bytes of the mcap library's public ``Writer`` for the same
    records (with every index, as /1 and exports; without message and chunk indexes, as /2)."""
    import io

    from mcap.writer import CompressionType, IndexType, Writer

    from ostlab.traces.mcapio import McapWriter

    ours, theirs = io.BytesIO(), io.BytesIO()
    _mcap_calls(McapWriter(ours, chunk_size=2048, indexes=indexes), True)
    types = IndexType.ALL if indexes else IndexType.ATTACHMENT | IndexType.METADATA
    _mcap_calls(Writer(theirs, chunk_size=2048, compression=CompressionType.ZSTD, index_types=types,
                       enable_crcs=True, enable_data_crcs=True), False)
    assert len(ours.getvalue()) > 10_000 and ours.getvalue() == theirs.getvalue()
    # negative control: the other index choice gives other bytes
    other = io.BytesIO()
    _mcap_calls(McapWriter(other, chunk_size=2048, indexes=not indexes), True)
    assert other.getvalue() != theirs.getvalue()


def test_R1267_the_writer_refuses_decreasing_log_times():
    """R1267, R1210: log times never decrease in a trace; the writer refuses a message that would."""
    import io

    from ostlab.traces.mcapio import McapWriter

    w = McapWriter(io.BytesIO(), chunk_size=2048, indexes=False)
    w.start(profile="p", library="l")
    w.add_message(w.register_channel("t", "json", w.register_schema("a", "jsonschema", b"{}")), 200, b"{}")
    with pytest.raises(ValueError):
        w.add_message(1, 100, b"{}")


def test_R1267_traces_and_ostlab_use_no_private_part_of_mcap():
    """R1267 (issue 22's check): nothing in traces/ or ostlab/ uses mcap's private modules or fields."""
    import re

    pattern = re.compile(r"mcap\._|_Writer__")
    hits = [f"{p}:{n}" for d in ("traces", "ostlab") for p in sorted((ROOT / d).rglob("*.py"))
            for n, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []
    assert pattern.search("from mcap._chunk_builder import ChunkBuilder")  # negative control


def test_R1216_recording_does_not_change_the_run(trace):
    path, request, sink = trace
    plain = run_scenario(request.scenario, request.options)
    with_trace = record_run(request, path + ".again.mcap")
    assert plain.summary == with_trace.summary
    decoded = list(open_trace(path).events())
    assert decoded == [(t, s, json.loads(json.dumps(r))) for t, s, r in sink.events]


def test_schema_files_are_valid_json_schemas():
    for f in sorted(SCHEMA_DIR.glob("*.json")):
        jsonschema.Draft202012Validator.check_schema(json.loads(f.read_text()))


def test_R1204_fault_messages_validate_against_their_schema(tmp_path):
    from ostlab.spec.faults import parse_fault_schedule

    faults = parse_fault_schedule({"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": 40}]})
    path = str(tmp_path / "faulty.mcap")
    record_run(RunRequest(small_scenario(), RunOptions(faults=faults)), path)
    v = jsonschema.Draft202012Validator(json.loads(get_schema_bytes("fault")))
    found = [rec for topic, _, rec in open_trace(path).events(("fault",))]
    assert found and found[0]["fault"] == "crash"
    for rec in found:
        v.validate(rec)
    assert open_trace(path).run_config["options"]["faults"]["crash"] == [{"agent": 1, "step": 40}]
