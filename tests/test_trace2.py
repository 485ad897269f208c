"""ostlab-trace/2 (spec/TRACE.md R1266-R1272): events only, pictures on demand, /1 traces first-class.

``tests/data/trace1/`` holds two ``ostlab-trace/1`` traces written before the change (the vectors
``run/001-two-agents`` and ``run/006-hcp-deadlock-none`` as they were): every command that reads a
trace must go on reading them.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.recording import record_run, request_from_trace
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import FastEngine, run_scenario_fast
from ostlab.runner import RunRequest, execute_run
from ostlab.spec.events import TOPICS, ListSink
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area
from ostlab.traces import TraceWriter, diff_traces, open_trace
from ostlab.traces.format import FOXGLOVE_TOPICS

TRACE1 = Path(__file__).resolve().parent / "data" / "trace1"
OLD = sorted(TRACE1.glob("*.mcap"))


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(autouse=True)
def _state(tmp_path, monkeypatch):
    monkeypatch.setenv("OSTLAB_STATE_DIR", str(tmp_path / ".state"))


def _raw(path):
    """Every message (topic, log time, data) of a trace, pictures included, in file order."""
    with open_trace(str(path)) as r:
        return list(r._iter_raw())


def test_the_kept_traces_are_version_1():
    assert len(OLD) == 2
    for p in OLD:
        with open_trace(str(p)) as r:
            assert r.format == "ostlab-trace/1" and r.version == 1 and r.complete
            assert set(FOXGLOVE_TOPICS) <= set(r.channel_counts())


@pytest.mark.parametrize("old", OLD, ids=lambda p: p.stem)
def test_R1271_the_version_1_writer_gives_the_bytes_of_before(old):
    """R1271: re-recording a /1 trace of before with ``version=1`` gives its bytes exactly (and /2 does not)."""
    with open_trace(str(old)) as r:
        request = request_from_trace(r)
        cfg, scen, kf = r.run_config, r.scenario_json, r.keyframe_interval
    for version in (1, 2):
        buf = io.BytesIO()
        w = TraceWriter("x", run_config=cfg, scenario_json=scen, keyframe_interval=kf, stream=buf, version=version)
        execute_run(request, w)
        w.close()
        assert (buf.getvalue() == old.read_bytes()) == (version == 1)


@pytest.mark.parametrize("old", OLD, ids=lambda p: p.stem)
def test_R1269_a_version_1_trace_replays_verifies_diffs_views_and_is_checked(old, tmp_path):
    """R1269: every command that reads a trace reads a /1 trace of before; a /2 recording of the same run
    is equivalent to it (ostlab diff, exit 0)."""
    path = tmp_path / old.name
    shutil.copy(old, path)
    info = invoke("replay", path, "--json")
    assert info.exit_code == 0 and json.loads(info.output)["format"] == "ostlab-trace/1"
    assert invoke("replay", path, "--verify").exit_code == 0
    at = invoke("replay", path, "--at", "3", "--json")
    assert at.exit_code == 0 and json.loads(at.output)["step"] == 3
    assert invoke("replay", path, "--render", "3", "--out", tmp_path / "m.png").exit_code == 0
    assert invoke("replay", path, "--gantt", tmp_path / "g.svg").exit_code == 0
    assert invoke("view", path, "--out", tmp_path / "v.html").exit_code == 0
    assert invoke("check-trace", path).exit_code in (0, 1)  # judged, not refused (006 deadlocks by design)
    with open_trace(str(path)) as r:
        request = request_from_trace(r)
    new = tmp_path / "new.mcap"
    record_run(request, str(new))
    assert open_trace(str(new)).format == "ostlab-trace/2"
    d = invoke("diff", path, new)
    assert d.exit_code == 0 and "equivalent" in d.output
    # negative control: a /2 trace of another run is not equivalent to it
    other = tmp_path / "other.mcap"
    record_run(RunRequest(request.scenario, RunOptions(protocol=request.options.protocol, keyframe_interval=7),
                          request.engine), str(other))
    assert invoke("diff", path, other).exit_code == 1


def test_R1269_a_cut_version_1_trace_reads_as_its_prefix(tmp_path):
    """R1269, R1212: a /1 trace cut midway is read, replayed and verified on its readable prefix."""
    data = OLD[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 2 // 3])
    with open_trace(str(cut)) as r:
        assert not r.complete and r.truncated_after is not None and r.truncated_after >= 0
    v = invoke("replay", cut, "--verify")
    assert v.exit_code == 0 and "truncated" in v.output + (v.stderr if hasattr(v, "stderr") else "")


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("t2")
    request = RunRequest(generate_scenario(4, 8, 5, area=Area(30, 12)), RunOptions(keyframe_interval=10))
    path, fox = tmp / "plain.mcap", tmp / "fox.mcap"
    record_run(request, str(path))
    record_run(request, str(fox), foxglove=True)
    return request, path, fox


def test_R1266_a_version_2_trace_has_the_event_channels_only(plain):
    """R1266: /2 without pictures: profile, library and run configuration say /2; only the event channels."""
    _, path, fox = plain
    with open_trace(str(path)) as r:
        assert r.format == r.library == r.run_config["format"] == "ostlab-trace/2"
        assert {t for t, _, _ in r._iter_raw()} <= set(TOPICS)
        assert set(r.channel_counts()) <= set(TOPICS)
    assert path.stat().st_size * 2 < fox.stat().st_size


def test_R1270_export_foxglove_is_the_run_foxglove_file(plain, tmp_path):
    """R1270: ``export foxglove`` of the plain trace is byte-identical to ``run --foxglove``; its events are
    the trace's; the default output name; it refuses to replace its input."""
    _, path, fox = plain
    src = tmp_path / "plain.mcap"
    shutil.copy(path, src)
    r = invoke("export", "foxglove", src)
    assert r.exit_code == 0, r.output
    out = tmp_path / "plain-foxglove.mcap"
    assert out.read_bytes() == fox.read_bytes()
    assert diff_traces(str(src), str(out)).equivalent
    assert invoke("export", "foxglove", src).exit_code == 0  # ostlab's own output may be replaced (R2201)
    theirs = tmp_path / "theirs.mcap"
    theirs.write_bytes(b"not ostlab's")
    assert invoke("export", "foxglove", src, "--out", theirs).exit_code == 2  # R2201: not ostlab's file
    assert theirs.read_bytes() == b"not ostlab's"
    assert invoke("export", "foxglove", src, "--out", theirs, "--force").exit_code == 0
    assert invoke("export", "foxglove", src, "--out", src).exit_code == 2
    assert invoke("export", "foxglove", tmp_path / "missing.mcap").exit_code == 2


@pytest.mark.parametrize("old", OLD, ids=lambda p: p.stem)
def test_R1270_exporting_a_version_1_trace_gives_its_pictures(old, tmp_path):
    """R1270: the export of a /1 trace has exactly its picture messages (and its events)."""
    out = tmp_path / "x.mcap"
    assert invoke("export", "foxglove", old, "--out", out).exit_code == 0
    assert [m for m in _raw(out) if m[0].startswith("/")] == [m for m in _raw(old) if m[0].startswith("/")]
    assert diff_traces(str(old), str(out)).equivalent
    with open_trace(str(out)) as r:
        assert r.format == "ostlab-trace/2" and r._chunk_indexes  # R1268: indexed, so Foxglove seeks


def test_R1270_a_cut_trace_exports_its_prefix(plain, tmp_path):
    request, _, _ = plain
    path = tmp_path / "small-chunks.mcap"
    record_run(request, str(path), chunk_size=2048)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    out = tmp_path / "cut-x.mcap"
    r = invoke("export", "foxglove", cut, "--out", out)
    assert r.exit_code == 0
    with open_trace(str(cut)) as a, open_trace(str(out)) as b:
        assert a.truncated_after > 0 and a.summary is None
        assert list(b.events()) == list(a.events()) and b.summary is None


def test_R1272_keyframes_reuse_unchanged_object_entries_and_equal_the_step_engines():
    """R1272: the fast engine's keyframes equal the step engine's (objects picked up and delivered between
    keyframes included); negative control: without the object-event marks they would not."""
    s = generate_scenario(4, 12, 2, area=Area(20, 10))
    o = RunOptions(keyframe_interval=25)
    ref, fast = ListSink(), ListSink()
    run_scenario(s, o, ref)
    run_scenario_fast(s, o, fast)
    dump = lambda sink: [json.dumps(e, sort_keys=True) for e in sink.events]  # noqa: E731
    assert dump(ref) == dump(fast)
    kfs = [r for t, _, r in fast.events if t == "keyframe"]
    assert any(a is b for a, b in zip(kfs[-2]["objects"], kfs[-1]["objects"]))  # reused entries

    class NoMarks(FastEngine):  # negative control: object events since the last keyframe are not looked at
        def keyframe(self):
            self.keyframe_dirty = set()
            return super().keyframe()

    class NoCarried(FastEngine):  # negative control: objects carried at the last keyframe are not looked at
        def keyframe(self):
            if self.keyframe_carried is not None:
                self.keyframe_carried = set()
            return super().keyframe()
    ref2, fast2 = ListSink(), ListSink()  # keyframes every 2 steps: objects carried across keyframes
    o2 = RunOptions(keyframe_interval=2)
    run_scenario(s, o2, ref2)
    run_scenario_fast(s, o2, fast2)
    assert dump(ref2) == dump(fast2)
    for variant, options, good in ((NoMarks, o, ref), (NoCarried, o2, ref2)):
        bad = ListSink()
        variant(s, options, bad).run()
        assert dump(bad) != dump(good), variant.__name__


@pytest.mark.parametrize("old", OLD, ids=lambda p: p.stem)
def test_R1269_the_regenerated_vector_is_equivalent_to_the_one_of_before(old):
    """R1269: the committed vector trace, regenerated as /2, has the decoded events of the /1 file it replaced."""
    new = Path(__file__).resolve().parent.parent / "vectors" / "run" / old.name
    with open_trace(str(new)) as r:
        assert r.format == "ostlab-trace/2"
    assert new.stat().st_size * 3 < old.stat().st_size
    assert diff_traces(str(old), str(new)).equivalent


def test_R1225_cost_balance_on_a_cut_trace_leaves_the_interrupted_coordination(tmp_path):
    """R1225: a trace cut inside a coordination: cost-balance judges the prefix's whole coordinations only;
    negative controls: judged as complete, the interrupted one gives false violations, and a wrong decision
    of a whole coordination is still caught on the cut trace."""
    from ostlab.properties import check_cost_balance
    from ostlab.spec.scenario import parse_scenario

    full = tmp_path / "full.mcap"
    record_run(RunRequest(generate_scenario(10, 20, 0), RunOptions(), "fast"), str(full))
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    found = None
    for k in range(40, 100):  # a cut whose prefix ends inside some agent's coordination
        cut.write_bytes(data[:len(data) * k // 100])
        with open_trace(str(cut)) as r:
            if r.truncated_after is None or r.truncated_after < 0 or r.summary is not None:
                continue
            events = list(r.events())
            scenario = parse_scenario(r.scenario_json)
        if check_cost_balance(events, scenario):
            found = events
            break
    assert found is not None, "no cut inside a coordination"
    assert check_cost_balance(found, scenario, complete=False) == []
    # a cut after the coordination ended: its decisions are judged; a wrong one is caught
    with open_trace(str(full)) as r:
        whole = list(r.events())
    last_schedule = max(s for t, s, _ in whole if t == "schedule")
    prefix = [e for e in whole if e[1] <= last_schedule + 1]
    assert check_cost_balance(prefix, scenario, complete=False) == []
    first = next(i for i, (t, _, _) in enumerate(prefix) if t == "decision")
    t, s, rec = prefix[first]
    prefix[first] = (t, s, dict(rec, opt=9999))
    assert any(v.rule == "R1641" for v in check_cost_balance(prefix, scenario, complete=False))


def test_R1270_export_tells_its_progress_every_4096_events_and_runs_without(tmp_path):
    """R1270: ``export_foxglove`` tells a progress callback of every 4,096 events written (the bar of
    ``export foxglove --progress``) and writes the same file without one."""
    from ostlab.spec.scenario import get_default_scenario
    from ostlab.traces.export import export_foxglove

    path = tmp_path / "t.mcap"
    record_run(RunRequest(get_default_scenario(), RunOptions()), str(path))  # over 4,096 events
    calls: list[int] = []
    with open_trace(str(path)) as r, open(tmp_path / "a.mcap", "wb") as fh:
        n = export_foxglove(r, fh, progress=calls.append)
    assert n > 4096 and calls == [4096] * (n // 4096)
    with open_trace(str(path)) as r, open(tmp_path / "b.mcap", "wb") as fh:
        assert export_foxglove(r, fh) == n
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
