"""SPEC.md chapter 25: the Python API (R2501-R2510)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import ostlab
from ostlab import api
from ostlab.spec.errors import InputError

SMALL = {"format": "ostlab-scenario/1", "agents": 4, "area": {"width": 30, "height": 12},
         "objects": [{"location": [3, 9], "destination": [25, 2], "agents_needed": 2},
                     {"location": [20, 4], "destination": [4, 10], "agents_needed": 1},
                     {"location": [27, 10], "destination": [12, 1], "agents_needed": 3}]}
PROTOCOL_CASES = [("ccp", {}), ("ccp-coordinator", {}), ("ccp-batch", {"batch_size": 2}),
                  ("hcp", {"deadlock": "priority"}), ("hcp", {"deadlock": "timeout", "timeout": 15, "backoff": 3})]


def _flags(options: dict) -> list[str]:
    return [x for k, v in options.items() for x in ("--" + k.replace("_", "-"), str(v))]


@pytest.mark.parametrize("protocol,options", PROTOCOL_CASES)
def test_R2501_R2509_run_gives_the_cli_summary(protocol, options, tmp_path, cli):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(SMALL))
    r = ostlab.run(str(path), protocol, **options)
    done = cli("run", str(path), "--protocol", protocol, *_flags(options), "--json", "--no-trace")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == r.summary
    assert r.request.engine == "fast" and r.verdict == "finished"


@pytest.mark.parametrize("protocol,options", PROTOCOL_CASES)
def test_R2501_both_engines_give_the_same_summary_and_events(protocol, options):
    fast = ostlab.run(SMALL, protocol, events=True, **options)
    step = ostlab.run(SMALL, protocol, engine="step", events=True, **options)
    assert step.request.engine == "step"
    assert fast.summary == step.summary and fast.events == step.events
    assert fast.schedule == step.schedule and fast.agents == step.agents


def test_R2501_faults_and_layers_reach_the_run(tmp_path):
    faults = {"format": "ostlab-faults/1", "random": {"seed": 3, "loss": 0.2, "duplicate": 0.0, "delay_max": 1,
                                                      "reorder": 0.0}}
    path = tmp_path / "f.json"
    path.write_text(json.dumps(faults))
    plain = ostlab.run(SMALL, faults=str(path))
    layered = ostlab.run(SMALL, faults=faults, reliable=True)
    assert plain.summary["faults"]["injected"] and layered.summary["faults"]["reliable"]
    assert layered.verdict == "finished"
    assert ostlab.run(SMALL, faults={"format": "ostlab-faults/1"}).request.options.faults is None  # empty: none


def test_R2502_scenario_forms(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(SMALL))
    from_dict = ostlab.run(SMALL)
    assert ostlab.run(path).summary == from_dict.summary == ostlab.run(ostlab.load_scenario(str(path))).summary
    assert ostlab.run().scenario == ostlab.get_default_scenario()
    generated = ostlab.generate_scenario(agents=3, objects=2, seed=5)
    assert ostlab.run(generated).scenario is generated
    with pytest.raises(InputError, match="^scenario: must be None, a Scenario, a dict or a file path, not int"):
        ostlab.run(7)
    with pytest.raises(InputError, match="^<scenario>: area"):
        ostlab.run({**SMALL, "area": {"width": 0, "height": 3}})


@pytest.mark.parametrize("kwargs,message", [
    ({"protocol": "cpp"}, "protocol: unknown protocol 'cpp'; known: ccp, ccp-batch, ccp-coordinator, hcp"),
    ({"engine": "turbo"}, "engine: unknown engine 'turbo'; known: fast, step"),
    ({"batch_size": 3}, "batch_size: applies only to --protocol ccp-batch, not ccp"),
    ({"protocol": "hcp", "deadlock": "maybe"}, "deadlock: must be one of none, priority, timeout"),
    ({"protocol": "hcp", "timeout": 5}, "timeout: applies only with --deadlock timeout, not priority"),
    ({"colour": "red"}, "colour: is not a known protocol option; known: backoff, batch_size, deadlock, timeout"),
    ({"heartbeat": 5}, "heartbeat: applies only with recover=True"),
    ({"protocol": "hcp", "reliable": True}, "protocol: reliable and recover are defined for ccp only, not hcp"),
    ({"keyframe_interval": 0}, "keyframe_interval: must be an integer >= 1, got 0"),
    ({"budget": 2.5}, "budget: must be an integer >= 1, got 2.5"),
    ({"faults": {"format": "ostlab-faults/1", "crash": [{"agent": 9, "step": 1}]}}, "faults: crash"),
    ({"faults": 3}, "faults: must be None, a dict, a FaultSchedule or a file path, not int"),
])
def test_R2503_impossible_arguments_raise_before_any_run(kwargs, message, monkeypatch):
    from ostlab import runner

    def never(*a, **k):
        raise AssertionError("a run started")

    monkeypatch.setattr(runner, "execute_run", never)
    with pytest.raises(InputError) as err:
        ostlab.run(SMALL, **kwargs)
    assert str(err.value).startswith(message)
    assert isinstance(err.value, ValueError)


def test_R2509_cli_errors_name_flags_not_keywords(cli):
    done = cli("run", "--heartbeat", "5", "--no-trace")
    assert done.returncode == 2 and done.stderr.strip() == "ostlab: error: --heartbeat: applies only with --recover"
    from ostlab.commands.core import as_flag_error

    err = as_flag_error(InputError("applies only with recover=True", field="heartbeat"))
    assert err.one_line() == "--heartbeat: applies only with --recover"
    kept = InputError("bad", source="f.json", field="crash[0]")
    assert as_flag_error(kept) is kept  # a file's own field stays as it is


def test_R2504_R2507_agent_records_are_flat_and_from_the_summary():
    r = ostlab.run(SMALL, "hcp")
    assert [a["agent"] for a in r.agents] == list(range(SMALL["agents"]))
    for rec, a in zip(r.agents, r.summary["agents"]):
        assert rec == {"agent": a["id"], "cost": a["cost"], "state": a["state"], "search_end": a["search_end"],
                       "tasks": len(a["objects"])}
    _check_flat(r.agents)


def _check_flat(records: list[dict]) -> None:
    """R2507: every value a scalar, every record the same keys in the same order."""
    assert records
    keys = list(records[0])
    for rec in records:
        assert list(rec) == keys
        assert all(v is None or isinstance(v, (int, str, bool, float)) for v in rec.values()), rec


def test_R2507_negative_control_a_nested_record_is_caught():
    with pytest.raises(AssertionError):
        _check_flat([{"agent": 0, "objects": [1, 2]}])
    with pytest.raises(AssertionError):
        _check_flat([{"agent": 0, "cost": 1}, {"cost": 1, "agent": 1}])


def test_R2507_records_make_a_dataframe():
    pd = pytest.importorskip("pandas")
    r = ostlab.run(SMALL, "ccp-batch", batch_size=2)
    frame = pd.DataFrame(r.schedule)
    assert list(frame.columns) == list(r.schedule[0]) and len(frame) == len(r.schedule)
    assert pd.DataFrame(r.agents)["cost"].max() == r.makespan


@pytest.mark.parametrize("protocol,options", PROTOCOL_CASES)
def test_R2505_schedule_records_follow_the_events(protocol, options):
    r = ostlab.run(SMALL, protocol, events=True, **options)
    _check_flat(r.schedule)
    objects = {o.id: o for o in r.scenario.objects}
    events = [(e["topic"], e) for e in r.events]
    by_object: dict[int, list[dict]] = {}
    for rec in r.schedule:
        by_object.setdefault(rec["object"], []).append(rec)
    assert sorted(by_object) == sorted(objects)
    for o, recs in by_object.items():
        assert [x["agent"] for x in recs] == sorted(x["agent"] for x in recs)
        obj_events = [e for t, e in events if t == "object" and e["object"] == o]
        delivered = [e for e in obj_events if e["event"] == "delivered"]
        assert {x["agent"] for x in recs} == set(delivered[0]["agents"])
        assert all(x["delivered"] == delivered[0]["step"] for x in recs)
        assert all(x["pickup"] == next(e["step"] for e in obj_events if e["event"] == "pickup") for x in recs)
        assert all(x["found"] == next(e["step"] for e in obj_events if e["event"] == "found") for x in recs)
        assert all(x["agents_needed"] == objects[o].agents_needed for x in recs)
        plans = [entry for t, e in events if t == "schedule" for entry in e["schedule"] if entry["object"] == o]
        if plans:
            assert all((x["planned_start"], x["planned_finish"]) == (plans[-1]["start"], plans[-1]["finish"])
                       for x in recs)
        else:
            assert protocol == "hcp" and all(x["planned_start"] is None for x in recs)


def test_R2505_a_run_without_events_computes_the_same_schedule_once(monkeypatch):
    with_events = ostlab.run(SMALL, "ccp", events=True)
    plain = ostlab.run(SMALL, "ccp")
    from ostlab import runner

    calls = []
    real = runner.execute_run
    monkeypatch.setattr(runner, "execute_run", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert plain.schedule == with_events.schedule and plain.schedule == with_events.schedule
    assert len(calls) == 1  # run once more, the first time only
    assert plain.summary == with_events.summary


def test_R2505_stranded_and_unplanned_objects():
    r = ostlab.run(_deadlock_scenario(), "hcp", deadlock="none")
    assert r.verdict == "deadlock"
    assert all(rec["delivered"] is None for rec in r.schedule)
    assert {rec["object"] for rec in r.schedule} == {0, 1}
    events = ostlab.run(_deadlock_scenario(), "hcp", deadlock="none", events=True).events
    picked = {e["object"] for e in events if e["topic"] == "object" and e["event"] == "pickup"}
    for rec in r.schedule:
        if rec["object"] not in picked:
            assert rec["agent"] is None and rec["pickup"] is None


def _deadlock_scenario() -> dict:
    from ostlab.paths import get_examples_dir

    return json.loads((get_examples_dir() / "hcp-deadlock.json").read_text())


def test_R2506_events_only_when_asked():
    r = ostlab.run(SMALL)
    with pytest.raises(InputError, match="^events: this run kept no events; run it with events=True"):
        r.events
    kept = ostlab.run(SMALL, events=True)
    from ostlab.refimpl.fast.engine import run_scenario_fast
    from ostlab.spec.events import ListSink

    sink = ListSink()
    run_scenario_fast(kept.scenario, kept.request.options, sink)
    assert kept.events == [{"topic": t, "step": s, **rec} for t, s, rec in sink.events]
    assert kept.events[-1]["topic"] == "summary" and kept.events[-1]["verdict"] == kept.verdict


def test_R2508_trace_records_states_and_drawing(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = tmp_path / "t.mcap"
    r = ostlab.run(SMALL, "ccp", trace=path, events=True)
    assert r.trace == str(path)
    with ostlab.open_trace(path) as t:
        assert t.scenario == r.scenario and t.summary == r.summary
        assert t.schedule == r.schedule and t.agents == r.agents
        assert t.get_events() == r.events
        assert t.get_events(["object"]) == [e for e in r.events if e["topic"] == "object"]
        assert t.last_step == r.summary["steps"]
        from ostlab.traces import get_state_at

        assert t.state(40) == get_state_at(t.reader, 40)
        fig, ax = plt.subplots()
        assert t.draw(40, ax=ax) is ax
        assert ax.get_title().startswith("ccp: step 40")
        marks = len(ax.lines)
        t.draw(t.last_step, ax=ax)  # redrawn on the same axes, not added to it
        assert len(ax.lines) <= marks + 2 * len(SMALL["objects"])
        plt.close(fig)
        own = t.draw(0)
        assert own.figure is not fig
        plt.close(own.figure)
        with pytest.raises(InputError, match="step: must be >= 0"):
            t.draw(-1)


def test_R2508_the_trace_scenario_is_parsed_once(tmp_path, monkeypatch):
    path = tmp_path / "t.mcap"
    ostlab.run(SMALL, trace=path)
    t = ostlab.open_trace(path)
    from ostlab.spec import scenario as scenario_module

    monkeypatch.setattr(scenario_module, "parse_scenario", lambda *a, **k: pytest.fail("parsed again"))
    import matplotlib

    matplotlib.use("Agg")
    ax = t.draw(10)
    t.schedule
    t.close()
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


def test_R2508_a_file_that_is_not_a_trace(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_text("hello")
    with pytest.raises(InputError, match="is not an MCAP file"):
        ostlab.open_trace(path)


def test_R2501_trace_refuses_a_users_file(tmp_path):
    path = tmp_path / "mine.mcap"
    path.write_text("mine")
    with pytest.raises(InputError, match="was not written by ostlab"):
        ostlab.run(SMALL, trace=path)
    assert path.read_text() == "mine"
    assert ostlab.run(SMALL, trace=path, force=True).trace == str(path)


def test_R2510_import_ostlab_loads_no_engine():
    code = ("import sys, ostlab; ostlab.run; ostlab.Run; ostlab.open_trace; "
            "print(sorted(m for m in ('numpy', 'matplotlib', 'ostlab.refimpl.engine', 'ostlab.traces.reader', "
            "'networkx') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
    assert {"run", "Run", "Trace", "open_trace", "generate_scenario", "load_scenario"} <= set(ostlab.__all__)
    assert api.run is ostlab.run
