"""Counterexample traces are valid traces and re-checkable (SPEC.md R1710-R1713); cut traces (TRACE.md R1230-R1233)."""

from __future__ import annotations

import json

import jsonschema
import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.traces import open_trace
from ostlab.traces.format import get_schema_bytes

R1333 = {"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
         "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                     {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]}


def invoke(*args):
    return CliRunner().invoke(cli, list(args), prog_name="ostlab")


@pytest.fixture(scope="module")
def counterexample(tmp_path_factory):
    d = tmp_path_factory.mktemp("cx")
    (d / "s.json").write_text(json.dumps(R1333))
    cx = d / "cx.mcap"
    r = invoke("check", "--protocol", "hcp", "--deadlock", "none", "--scenario", str(d / "s.json"),
               "--counterexample", str(cx))
    assert r.exit_code == 10, r.output
    return cx


def test_R1710_every_event_matches_its_embedded_schema(counterexample):
    with open_trace(str(counterexample)) as reader:
        events = list(reader.events())
    validators = {}
    for topic, _, record in events:
        if topic not in validators:
            validators[topic] = jsonschema.Draft202012Validator(json.loads(get_schema_bytes(topic)))
        validators[topic].validate(record)
    sent = [r for t, _, r in events if t == "message_sent"]
    assert sent and all(isinstance(r["deliver_at"], int) and r["deliver_at"] > r["step"] for r in sent)


def test_R1710_R1713_a_consistency_counterexample_is_valid_and_rechecks(tmp_path):
    """L = 1 < D = 2 (R1709): CCP's consistency violation, verdict did_not_terminate, re-checked by --verify."""
    cx = tmp_path / "c.mcap"
    r = invoke("check", "-n", "2", "-m", "2", "--max-delay", "2", "--latency", "1", "--counterexample", str(cx))
    assert r.exit_code == 12, r.output
    with open_trace(str(cx)) as reader:
        events = list(reader.events())
        assert reader.summary["verdict"] == "did_not_terminate"
        assert reader.summary["detail"]["kind"] == "consistency"
    for topic, _, record in events:
        jsonschema.Draft202012Validator(json.loads(get_schema_bytes(topic))).validate(record)
    v = invoke("replay", str(cx), "--verify")
    assert v.exit_code == 0 and "re-checked" in v.stdout, v.output


def test_R1711_summary_has_messages_and_a_verdict(counterexample):
    with open_trace(str(counterexample)) as reader:
        events = list(reader.events())
        summary = reader.summary
    assert summary["verdict"] == "deadlock" and summary["makespan"] is None
    assert summary["messages"] == {"sent": sum(t == "message_sent" for t, _, _ in events),
                                   "delivered": sum(t == "message_delivered" for t, _, _ in events)}


def test_R1711_other_violations_are_did_not_terminate():
    from ostlab.properties import MODELS, replay_path
    from ostlab.properties._model import ModelViolation
    from ostlab.spec.scenario import parse_scenario

    model = MODELS["hcp"](parse_scenario(R1333), max_delay=1, deadlock="none")
    events = replay_path(model, [], ModelViolation("safety", "test", (0,)))
    summary = events[-1][2]
    assert summary["verdict"] == "did_not_terminate" and summary["detail"]["kind"] == "safety"


def test_R1712_run_config_and_info_have_no_python_none(counterexample):
    r = invoke("replay", str(counterexample))
    assert r.exit_code == 0 and "None" not in r.stdout
    assert "makespan -" in r.stdout and "58 actions to a deadlock violation" in r.stdout
    with open_trace(str(counterexample)) as reader:
        cfg = reader.run_config
    assert cfg["engine"] == "model-checker" and cfg["spec_version"] and cfg["ostlab_version"]
    assert cfg["violation"] == "deadlock" and len(cfg["path"]) == 58 and cfg["options"] == {"deadlock": "none"}


def test_R1713_replay_verify_rechecks_through_the_model(counterexample):
    r = invoke("replay", str(counterexample), "--verify")
    assert r.exit_code == 0, r.output
    assert "replaying its 58-action path through the hcp model" in r.stderr
    assert "re-checked" in r.stdout


def test_R1713_negative_control_a_tampered_path_diverges(counterexample, tmp_path):
    """A counterexample whose path no longer replays is caught (exit 1), not reported identical."""
    from ostlab.commands.properties import write_events
    from ostlab.spec.scenario import parse_scenario

    with open_trace(str(counterexample)) as reader:
        cfg, events = dict(reader.run_config), list(reader.events())
    cfg["path"] = cfg["path"][:-1] + [["turn", 7]]
    bad = tmp_path / "bad.mcap"
    write_events(str(bad), parse_scenario(R1333), cfg, events)
    r = invoke("replay", str(bad), "--verify")
    assert r.exit_code == 1 and "is not enabled" in r.stdout
    cfg["path"] = cfg["path"][:-1]
    write_events(str(bad), parse_scenario(R1333), cfg, events, force=True)
    r = invoke("replay", str(bad), "--verify")
    assert r.exit_code == 1 and "DIVERGED" in r.stdout


@pytest.fixture(scope="module")
def cut(tmp_path_factory):
    d = tmp_path_factory.mktemp("cut")
    full = d / "full.mcap"
    assert invoke("run", "--engine", "fast", "--trace", str(full)).exit_code == 0
    data = full.read_bytes()
    (d / "half.mcap").write_bytes(data[: len(data) // 2])
    (d / "tiny.mcap").write_bytes(data[:3000])
    return d


def test_R1230_check_trace_reports_a_cut_trace_as_cut(cut):
    r = invoke("check-trace", str(cut / "half.mcap"))
    assert "CUT" in r.stdout and "never reached FINISH" not in r.stdout
    assert "termination            not judged" in r.stdout and "schedule-consistency   not judged" in r.stdout


def test_R1231_deadlock_freedom_judges_the_prefix(cut):
    from ostlab.commands.properties import load_events
    from ostlab.properties import check_all, check_deadlock_freedom

    scenario, events, truncated, options = load_events(str(cut / "half.mcap"))
    assert truncated is not None and not any(t == "summary" for t, _, _ in events)
    assert check_deadlock_freedom(events, scenario, complete=False) == []
    out = check_all(events, scenario, complete=False)
    assert "termination" not in out and "deadlock-freedom" in out
    # negative control: judged as if complete, the prefix looks like a failed run
    assert check_all(events, scenario)["termination"]


def test_R1232_exit_4_when_the_prefix_holds(cut):
    r = invoke("check-trace", str(cut / "half.mcap"), "--json")
    assert r.exit_code == 4
    doc = json.loads(r.stdout)
    assert doc["cut"] and doc["not_judged"] == ["termination", "schedule-consistency", "valid"] and not doc["holds"]  # R1839
    full = invoke("check-trace", str(cut / "full.mcap"))
    assert full.exit_code == 0


def test_R1233_no_complete_step_is_refused_by_check_trace_and_verify(cut):
    for args in (["check-trace", str(cut / "tiny.mcap")], ["replay", str(cut / "tiny.mcap"), "--verify"]):
        r = invoke(*args)
        assert r.exit_code == 2 and "before the end of its first step" in r.stderr
        assert "identical" not in r.stdout
