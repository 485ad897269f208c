"""Chapter 20.1: the fault schedule format, its validation, the run configuration, the CLI."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.faults import (
    FAULT_LIMITS,
    FaultSchedule,
    check_fault_schedule,
    fault_schedule_to_json,
    parse_fault_schedule,
)
from ostlab.spec.scenario import dump_scenario, generate_scenario
from ostlab.spec.world import Area

F = "ostlab-faults/1"


def parse(**fields):
    return parse_fault_schedule({"format": F, **fields})


def owners_of(s):
    return [next(j for j, r in enumerate(s.subareas) if r.contains(o.location))
            for o in sorted(s.objects, key=lambda o: o.id)]


# -- R2002: the format --------------------------------------------------------------------------
def test_R2002_canonical_form_round_trips_and_leaves_out_empty_lists():
    s = parse(drop=[{"message": 3}, {"kind": "select", "from": 1, "to": 2, "nth": 0}],
              delay=[{"kind": "found", "by": 2}], duplicate=[{"to": 1}], reorder=[{"step": 5}],
              crash=[{"agent": 0, "step": 9}], miss=[{"agent": 1, "object": 2}],
              random={"seed": 4, "loss": 0.5})
    j = fault_schedule_to_json(s)
    assert parse_fault_schedule(j) == s
    assert j["duplicate"] == [{"to": 1, "copies": 1, "after": 0}]  # defaults written out
    assert j["random"] == {"seed": 4, "loss": 0.5, "duplicate": 0.0, "delay_max": 0, "reorder": 0.0}
    assert fault_schedule_to_json(parse()) == {"format": F}
    assert parse().is_empty and FaultSchedule().is_empty
    assert parse(random={"seed": 1}).is_empty  # no non-zero rate: no fault (R2001)


@pytest.mark.parametrize("doc, field, words", [
    ({}, "format", "is missing"),
    ({"format": "ostlab-faults/2"}, "format", "unknown format version"),
    ({"format": "nope"}, "format", "must be"),
    ({"format": F, "drops": []}, "drops", "not a known field"),
    ({"format": F, "drop": {}}, "drop", "must be an array"),
    ({"format": F, "drop": [{}]}, "drop[0]", "selects nothing"),
    ({"format": F, "drop": [{"message": 1, "kind": "select"}]}, "drop[0].message", "cannot be combined"),
    ({"format": F, "drop": [{"kind": "Select!"}]}, "drop[0].kind", "message kind"),
    ({"format": F, "drop": [{"nth": -1}]}, "drop[0].nth", ">= 0"),
    ({"format": F, "drop": [{"from": True}]}, "drop[0].from", "integer"),
    ({"format": F, "delay": [{"kind": "found"}]}, "delay[0].by", "is missing"),
    ({"format": F, "delay": [{"kind": "found", "by": 0}]}, "delay[0].by", ">= 1"),
    ({"format": F, "duplicate": [{"to": 1, "copies": 17}]}, "duplicate[0].copies", "<= 16"),
    ({"format": F, "duplicate": [{"to": 1, "after": 1.5}]}, "duplicate[0].after", "integer"),
    ({"format": F, "reorder": [{"to": 1}]}, "reorder[0].step", "is missing"),
    ({"format": F, "crash": [{"agent": 1}]}, "crash[0].step", "is missing"),
    ({"format": F, "crash": [{"agent": 1, "step": 2}, {"agent": 1, "step": 3}]}, "crash[1].agent", "already"),
    ({"format": F, "miss": [{"agent": 1, "object": 2, "when": 3}]}, "miss[0].when", "not a known field"),
    ({"format": F, "random": {"loss": 0.1}}, "random.seed", "is missing"),
    ({"format": F, "random": {"seed": 1, "loss": 1.5}}, "random.loss", "in [0, 1]"),
    ({"format": F, "random": {"seed": 1, "loss": float("nan")}}, "random.loss", "number"),
    ({"format": F, "random": {"seed": 1, "dup": 0.1}}, "random.dup", "not a known field"),
    ({"format": F, "random": {"seed": 1, "delay_max": 1001}}, "random.delay_max", "<= 1000"),
    ({"format": F, "random": {"seed": -1}}, "random.seed", ">= 0"),
])
def test_R2002_R2004_R2005_R2009_bad_schedules_name_the_field(doc, field, words):
    with pytest.raises(InputError) as err:
        parse_fault_schedule(doc, source="f.json")
    assert err.value.field == field and words in err.value.reason
    assert err.value.one_line().startswith(f"f.json: {field}: ") and "\n" not in err.value.one_line()


@pytest.mark.parametrize("field", ["from", "to"])
def test_R2004_selector_agent_below_zero_is_refused_by_the_parser(field):
    """R2004: ``from`` and ``to`` are agents (ids >= 0): a negative one is refused naming the field."""
    with pytest.raises(InputError) as err:
        parse(drop=[{field: -1}])
    assert err.value.field == f"drop[0].{field}" and ">= 0" in err.value.reason
    assert fault_schedule_to_json(parse(drop=[{field: 0}]))["drop"] == [{field: 0}]  # agent 0 is one


def test_R2009_entry_limit():
    with pytest.raises(InputError) as err:
        parse(drop=[{"message": 0}] * (FAULT_LIMITS["entries"] + 1))
    assert err.value.field == "drop" and "limit" in err.value.reason


@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda c: st.lists(c, max_size=3) | st.dictionaries(
                        st.sampled_from(["drop", "delay", "kind", "by", "to", "from", "nth", "step", "agent",
                                         "random", "seed", "loss", "crash", "x"]), c, max_size=3),
                    max_leaves=12))
def test_R2002_any_json_is_a_schedule_or_one_input_error(body):
    doc = {"format": F, **body} if isinstance(body, dict) else body
    try:
        s = parse_fault_schedule(doc)
    except InputError as err:
        assert "\n" not in err.one_line()
    else:
        assert parse_fault_schedule(fault_schedule_to_json(s)) == s


# -- R2012: the schedule fits the scenario ------------------------------------------------------
def test_R2012_schedule_checked_against_scenario_and_protocol():
    s = generate_scenario(3, 4, 5, area=Area(30, 10))
    owners = owners_of(s)
    other = (owners[0] + 1) % 3
    cases = [
        (parse(crash=[{"agent": 3, "step": 1}]), "crash[0].agent", "does not exist"),
        (parse(drop=[{"to": 7}]), "drop[0].to", "does not exist"),
        (parse(drop=[{"from": 1, "to": 1}]), "drop[0].to", "itself"),
        (parse(delay=[{"kind": "help", "by": 1}]), "delay[0].kind", "sends no 'help'"),
        (parse(miss=[{"agent": 0, "object": 4}]), "miss[0].object", "does not exist"),
        (parse(miss=[{"agent": other, "object": 0}]), "miss[0].object", "subarea"),
        (parse(random={"seed": 1, "loss": 0.1, "kinds": ["selects"]}), "random.kinds[0]", "sends no"),
    ]
    for schedule, field, words in cases:
        with pytest.raises(InputError) as err:
            check_fault_schedule(schedule, 3, owners, "ccp", source="f.json")
        assert err.value.field == field and words in err.value.reason, (field, err.value)
    check_fault_schedule(parse(miss=[{"agent": owners[0], "object": 0}], drop=[{"kind": "ack"}]), 3, owners, "ccp")
    # the engine checks too: a run never starts with a schedule that does not fit
    with pytest.raises(InputError):
        run_scenario(s, RunOptions(faults=parse(crash=[{"agent": 5, "step": 1}])))


# -- R2001, R2017: the fault-free run, the run configuration ------------------------------------
def test_R2001_empty_schedule_is_the_fault_free_run_byte_for_byte():
    s = generate_scenario(4, 5, 11, area=Area(30, 12))
    runs = []
    for options in (RunOptions(), RunOptions(faults=FaultSchedule()), RunOptions(faults=parse(random={"seed": 3}))):
        sink = ListSink()
        run_scenario(s, options, sink)
        runs.append(json.dumps(sink.events, sort_keys=True))
    assert runs[0] == runs[1] == runs[2]
    assert "faults" not in RunOptions().to_json()  # the fault-free configuration is unchanged


def test_R2017_run_options_record_the_schedule_and_the_summary_counts_faults():
    sched = parse(duplicate=[{"kind": "found"}], crash=[{"agent": 1, "step": 30}])
    options = RunOptions(faults=sched, extra=(("recover", True),))
    j = options.to_json()
    assert j["faults"] == fault_schedule_to_json(sched) and j["options"] == {"recover": True}
    assert parse_fault_schedule(j["faults"]) == sched
    s = generate_scenario(3, 3, 2, area=Area(20, 10))
    r = run_scenario(s, options)
    f = r.summary["faults"]
    assert f["crashed"] == [1] and f["injected"]["crash"] == 1 and f["injected"]["duplicate"] == 3 * 2
    assert set(f["recovery"]) == {"epochs", "unrecoverable", "unassignable"}


# -- R2018: the CLI -----------------------------------------------------------------------------
def test_R2018_run_with_fault_options(cli, tmp_path):
    path = tmp_path / "f.json"
    path.write_text(json.dumps({"format": F, "crash": [{"agent": 2, "step": 60}]}))
    scenario = tmp_path / "s.json"
    scenario.write_text(dump_scenario(generate_scenario(5, 6, 1, area=Area(40, 20))))
    r = cli("run", str(scenario), "--no-trace", "--json", "--faults", str(path), "--crash", "3@70", "--recover",
            "--loss", "0", "--dup", "0.5", "--fault-seed", "9")
    summary = json.loads(r.stdout)
    assert r.returncode == (0 if summary["verdict"] == "finished" else 1), r.stderr  # R2206
    assert summary["faults"]["crashed"] == [2, 3]
    assert summary["faults"]["injected"]["duplicate"] > 0
    assert summary["verdict"] in ("finished", "stranded")
    beats = cli("run", str(scenario), "--no-trace", "--json", "--recover", "--heartbeat", "7", "--crash", "1@60")
    assert beats.returncode == (0 if json.loads(beats.stdout)["verdict"] == "finished" else 1), beats.stderr
    assert json.loads(beats.stdout)["faults"]["crashed"] == [1]
    plain = cli("run", str(scenario), "--no-trace", "--reliable")
    assert plain.returncode == 0 and "faults" in plain.stdout and "finished" in plain.stdout


@pytest.mark.parametrize("args, words", [
    (["--loss", "0.1"], "--fault-seed: random faults need a seed"),
    (["--fault-seed", "3"], "--fault-seed: --fault-seed needs a rate"),
    (["--crash", "2"], "--crash: must be AGENT@STEP"),
    (["--crash", "20@5"], "crash[0].agent: agent 20 does not exist"),
    (["--miss", "1-2"], "--miss: must be AGENT:OBJECT"),
    (["--loss", "2", "--fault-seed", "1"], "--loss"),
    (["--faults", "/nonexistent/f.json"], "cannot read"),
    (["--heartbeat", "5"], "--heartbeat: applies only with --recover"),
    (["--heartbeat", "0", "--recover"], "--heartbeat"),
])
def test_R2018_bad_fault_options_exit_2_with_one_line(cli, args, words):
    r = cli("run", "--no-trace", *args)
    assert r.returncode == 2, r.stdout
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_R2018_bad_fault_file_names_file_and_field(cli, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"format": F, "drop": [{"kind": "selct"}]}))
    r = cli("run", "--no-trace", "--faults", str(path))
    assert r.returncode == 2
    assert f"{path}: drop[0].kind: ccp sends no 'selct' messages" in r.stderr
    path.write_text(json.dumps({"format": F, "random": {"seed": 1, "loss": 0.1}}))
    r = cli("run", "--no-trace", "--faults", str(path), "--loss", "0.2", "--fault-seed", "1")
    assert r.returncode == 2 and "already has a random section" in r.stderr
