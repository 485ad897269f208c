"""The trace commands: ``run --trace``, ``replay`` and ``diff`` (spec/TRACE.md R1212, R1213, R1215, R1216)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.recording import build_run_config, record_run
from ostlab.refimpl.engine import RunOptions
from ostlab.runner import RunRequest, execute_run
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import dump_scenario, generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import TraceWriter, get_state_at, open_trace


def scenario():
    return generate_scenario(4, 6, 3, area=Area(40, 20))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    path = str(d / "run.mcap")
    request = RunRequest(scenario(), RunOptions(keyframe_interval=10))
    record_run(request, path, chunk_size=2048)
    return path, request


def invoke(*args):
    return CliRunner().invoke(cli, list(args))


def test_R1216_run_records_by_default_and_says_where(tmp_path, monkeypatch):
    scen = tmp_path / "my-map.json"
    scen.write_text(dump_scenario(scenario()))
    monkeypatch.chdir(tmp_path)
    plain = invoke("run", str(scen), "--json", "--no-trace")
    assert plain.exit_code == 0 and not (tmp_path / "ostlab-runs").exists()
    traced = invoke("run", str(scen), "--json")
    assert traced.exit_code == 0
    default = tmp_path / "ostlab-runs" / "my-map-ccp.mcap"
    assert default.is_file() and str(default.relative_to(tmp_path)) in traced.stderr
    assert traced.stdout == plain.stdout  # recording does not change the run
    explicit = invoke("run", str(scen), "--json", "--trace", str(tmp_path / "x" / "t.mcap"))
    assert explicit.exit_code == 0 and (tmp_path / "x" / "t.mcap").read_bytes() == default.read_bytes()
    assert open_trace(str(default)).summary == json.loads(plain.stdout)


def test_R1216_replay_verify_identical_and_diverged(recorded, tmp_path):
    path, request = recorded
    ok = invoke("replay", path, "--verify")
    assert ok.exit_code == 0 and "identical" in ok.stdout
    sink = ListSink()
    execute_run(request, sink)
    forged = str(tmp_path / "forged.mcap")
    with TraceWriter(forged, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                     keyframe_interval=10) as w:
        for topic, step, rec in sink.events:
            if topic == "object" and rec["event"] == "pickup":
                rec = dict(rec, agents=list(reversed(rec["agents"])) + rec["agents"][:1])  # agents of the run (R1236)
            w.emit(topic, step, rec)
    bad = invoke("replay", forged, "--verify")
    assert bad.exit_code == 1 and "DIVERGED" in bad.stdout and "channel object" in bad.stdout
    js = invoke("replay", forged, "--verify", "--json")
    assert js.exit_code == 1 and json.loads(js.stdout)["first_divergence"]["channel"] == "object"


def test_R1215_replay_at_prints_the_reconstructed_state(recorded):
    path, _ = recorded
    out = invoke("replay", path, "--at", "42", "--json")
    assert out.exit_code == 0
    assert json.loads(out.stdout) == get_state_at(open_trace(path), 42)
    text = invoke("replay", path, "--at", "42")
    assert text.exit_code == 0 and "state at the start of step 42" in text.stdout
    beyond = invoke("replay", path, "--at", "999999")
    assert beyond.exit_code == 2 and "beyond the end" in beyond.stderr


def test_replay_render_png_and_gif(recorded, tmp_path):
    path, _ = recorded
    png = tmp_path / "m.png"
    r = invoke("replay", path, "--render", "60", "--out", str(png))
    assert r.exit_code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = tmp_path / "m2.png"
    invoke("replay", path, "--render", "60", "--out", str(again))
    assert again.read_bytes() == png.read_bytes()  # deterministic pictures
    gif = tmp_path / "m.gif"
    r = invoke("replay", path, "--gif", str(gif), "--every", "90")
    assert r.exit_code == 0 and gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert invoke("replay", path, "--render", "60").exit_code == 2  # --out is required


def test_R1212_replay_and_info_on_a_truncated_trace(recorded, tmp_path):
    path, _ = recorded
    data = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    after = open_trace(str(cut)).truncated_after
    info = invoke("replay", str(cut))
    assert info.exit_code == 0 and f"truncated after step {after}" in info.stdout
    at = invoke("replay", str(cut), "--at", str(after))
    assert at.exit_code == 0 and f"truncated after step {after}" in at.stderr
    d = invoke("diff", path, str(cut))
    assert d.exit_code == 1 and f"B is truncated after step {after}" in d.stdout
    v = invoke("replay", str(cut), "--verify")  # R1216: verified on the readable prefix
    assert v.exit_code == 0 and "identical on the readable prefix" in v.stdout


def test_R1213_bad_traces_exit_2_with_one_line(tmp_path, cli):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    for args in (["replay", str(bad)], ["diff", str(bad), str(bad)], ["replay", str(tmp_path / "none.mcap")]):
        p = cli(*args)
        assert p.returncode == 2, p.stderr
        assert p.stderr.count("\n") == 1 and p.stderr.startswith("ostlab: error: ") and "Traceback" not in p.stderr
