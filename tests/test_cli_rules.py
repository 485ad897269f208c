"""The command line's rules (SPEC.md chapter 22, R2206-R2217): regression tests of issue 12's findings."""

from __future__ import annotations

import json
import os

import pytest
from click.testing import CliRunner

from ostlab.cli import cli

R1333 = {"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
         "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                     {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]}
SMALL = ["scenario", "generate", "-n", "2", "-m", "2", "-s", "1", "--width", "8", "--height", "4"]


def invoke(*args, input=None):
    return CliRunner().invoke(cli, list(args), input=input, prog_name="ostlab")


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r1333.json").write_text(json.dumps(R1333))
    assert invoke(*SMALL, "--out", "s.json").exit_code == 0
    return tmp_path


def test_R2206_a_run_that_does_not_finish_exits_1(here):
    r = invoke("run", "r1333.json", "--protocol", "hcp", "--deadlock", "none", "--no-trace")
    assert r.exit_code == 1 and "verdict       deadlock" in r.stdout
    j = invoke("run", "r1333.json", "--protocol", "hcp", "--deadlock", "none", "--no-trace", "--json")
    assert j.exit_code == 1 and json.loads(j.stdout)["verdict"] == "deadlock"
    ok = invoke("run", "s.json", "--no-trace")
    assert ok.exit_code == 0 and "finished" in ok.stdout
    readme = open(os.path.join(os.path.dirname(__file__), "..", "README.md"), encoding="utf-8").read()
    assert "`stranded`, `deadlock`, `did_not_terminate`" in readme  # README and the commands agree


@pytest.mark.parametrize("group", [[], ["scenario"], ["vectors"], ["spec"]])
def test_R2206_a_group_without_a_command_prints_its_help_and_exits_0(group):
    """R2206: ``ostlab`` (or a group) alone prints the same help as ``--help``, many lines, exit 0."""
    r = invoke(*group)
    assert r.exit_code == 0, r.output
    assert r.stdout == invoke(*group, "--help").stdout
    assert r.stdout.startswith("Usage: ostlab") and r.stdout.count("\n") > 5 and "error" not in r.stdout


@pytest.mark.parametrize("args, both", [
    (["run", "s.json", "--no-trace", "--trace", "x.mcap"], ("--no-trace", "--trace")),
    (["replay", "t.mcap", "--verify", "--at", "5"], ("--verify", "--at")),
    (["replay", "t.mcap", "--verify", "--render", "3", "--out", "x.png"], ("--verify", "--render")),
    (["replay", "t.mcap", "--verify", "--gif", "x.gif"], ("--verify", "--gif")),
])
def test_R2207_conflicting_options_are_refused_naming_both(here, args, both):
    assert invoke("run", "s.json", "--trace", "t.mcap").exit_code == 0
    r = invoke(*args)
    assert r.exit_code == 2 and all(flag in r.stderr for flag in both), r.stderr
    assert not os.path.exists("x.mcap") and not os.path.exists("x.png") and not os.path.exists("x.gif")


def test_R2208_run_dash_reads_standard_input(here):
    text = open("s.json", encoding="utf-8").read()
    a = invoke("run", "-", "--no-trace", "--json", input=text)
    b = invoke("run", "s.json", "--no-trace", "--json")
    assert a.exit_code == 0 and a.stdout == b.stdout
    t = invoke("run", "-", input=text)
    assert t.exit_code == 0 and os.path.exists(os.path.join("ostlab-runs", "stdin-ccp.mcap"))


def test_R2209_each_hcp_scheme_has_its_own_default_trace(here):
    names = set()
    for scheme in ("none", "priority", "timeout"):
        r = invoke("run", "r1333.json", "--protocol", "hcp", "--deadlock", scheme, "--engine", "fast")
        assert r.exit_code in (0, 1)
        names.add(r.stderr.split("trace written to ")[1].split()[0])
    assert names == {os.path.join("ostlab-runs", f"r1333-hcp-{s}.mcap") for s in ("none", "priority", "timeout")}
    from ostlab.recording import default_trace_path

    assert default_trace_path("a/b.json", "ccp-batch", (("batch_size", 4),)) == "ostlab-runs/b-ccp-batch-batchsize4.mcap"


@pytest.mark.parametrize("args, target", [
    (["run", "s.json", "--trace", "theirs.mcap"], "theirs.mcap"),
    ([*SMALL, "--out", "theirs.json"], "theirs.json"),
    (["spec", "draw", "--out", "d"], os.path.join("d", "ccp-comm.png")),
    (["check", "--protocol", "hcp", "--deadlock", "none", "--scenario", "r1333.json", "--counterexample", "theirs.mcap"],
     "theirs.mcap"),
])
def test_R2210_no_command_overwrites_a_file_it_did_not_write(here, args, target):
    os.makedirs(os.path.dirname(target) or ".", exist_ok=True)
    with open(target, "wb") as fh:
        fh.write(b"the user's own file\n")
    r = invoke(*args)
    assert r.exit_code == 2 and target in r.stderr and "--force" in r.stderr
    assert open(target, "rb").read() == b"the user's own file\n"
    assert not [n for n in os.listdir(os.path.dirname(target) or ".") if n.endswith(".ostlab-tmp")]
    forced = invoke(*args, "--force")
    assert forced.exit_code in (0, 10), forced.output
    assert open(target, "rb").read() != b"the user's own file\n"
    again = invoke(*args)  # ostlab's own file now: replaced without --force
    assert again.exit_code in (0, 10), again.output


@pytest.mark.parametrize("args", [
    ["run", "s.json", "--trace", "/dev/full"],
    [*SMALL, "--out", "/dev/full"],
    ["spec", "draw", "--out", "/proc/ostlab-no/such"],
    ["run", "s.json", "--trace", "/proc/ostlab-no/such.mcap"],
])
def test_R2204_unwritable_outputs_are_one_line_exit_2(here, args):
    r = invoke(*args)
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1 and "cannot" in r.stderr, r.stderr
    assert "wrote" not in r.stderr and "written" not in r.stderr


def test_R2211_nan_and_infinity_are_refused_naming_the_option(here):
    for args in (["conform", "--timeout", "nan", "--", "true"], ["conform", "--timeout", "inf", "--", "true"],
                 ["run", "s.json", "--no-trace", "--loss", "nan", "--fault-seed", "1"],
                 ["experiment", "paper", "--jobs", str(10 ** 30)]):
        r = invoke(*args)
        assert r.exit_code == 2, (args, r.output)
        assert any(flag in r.stderr for flag in ("--timeout", "loss", "--jobs")), r.stderr


def test_R2212_serve_refuses_a_trace_path_it_did_not_write(here):
    (here / "KEEP.json").write_bytes(b"mine\n")
    req = {"id": 1, "type": "run", "scenario": R1333, "options": {"protocol": "ccp", "keyframe_interval": 10},
           "trace": str(here / "KEEP.json")}
    bad = dict(req, id=2, options={"protocol": "ccp", "keyframe_interval": -1}, trace=str(here / "new.mcap"))
    r = invoke("serve", input=json.dumps(req) + "\n" + json.dumps(bad) + "\n")
    replies = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["type"] for x in replies] == ["error", "error"] and "--force" in replies[0]["message"]
    assert "keyframe_interval" in replies[1]["message"]
    assert (here / "KEEP.json").read_bytes() == b"mine\n" and not (here / "new.mcap").exists()


def test_R2213_bench_help_and_one_line_errors():
    h = invoke("bench", "engines", "--help")
    assert h.exit_code == 0 and "--faults" in h.stdout and "--repeat" in h.stdout
    for args in (["bench", "engines", "--bogus"], ["bench", "engines", "--repeat", "0"],
                 ["bench", "engines", "--agents", "x"]):
        r = invoke(*args)
        assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1 and "usage" not in r.stderr, r.stderr
    assert "Usage: ostlab bench" in invoke("bench", "--help").stdout


def test_R2214_missing_values_print_as_a_dash(here):
    from ostlab.commands.traces import _dash

    assert _dash(None) == "-" and _dash(0) == "0"
    invoke("run", "r1333.json", "--protocol", "hcp", "--deadlock", "none", "--trace", "d.mcap")
    r = invoke("replay", "d.mcap")
    assert "makespan -" in r.stdout and "None" not in r.stdout


def test_R2215_progress_goes_to_stderr_and_changes_no_output(here):
    a = invoke("run", "s.json", "--engine", "step", "--no-trace", "--progress", "--json")
    b = invoke("run", "s.json", "--engine", "step", "--no-trace", "--no-progress", "--json")
    assert a.exit_code == b.exit_code == 0 and a.stdout == b.stdout
    assert "step engine" in a.stderr and "step engine" not in b.stderr
    c = invoke("check", "-n", "2", "-m", "1", "--progress")
    assert c.exit_code == 0 and "distinct states" in c.stderr
    with open("p.json", "w", encoding="utf-8") as fh:
        json.dump({"objects": [{"id": i, "location": [i, 1], "destination": [5, 5], "agents_needed": 1}
                               for i in range(4)], "agents": [{"id": 0, "location": [0, 0], "cost": 0}]}, fh)
    g = invoke("solve", "p.json", "--method", "ga", "--generations", "3", "--progress", "--json")
    g0 = invoke("solve", "p.json", "--method", "ga", "--generations", "3", "--json")
    assert "generation" in g.stderr and g.stdout == g0.stdout and "generation" not in g0.stderr


def test_R2215_bench_progress_follows_ostlab_progress(monkeypatch):
    monkeypatch.setenv("OSTLAB_PROGRESS", "1")
    r = invoke("bench", "engines", "--agents", "2", "--objects", "2", "--repeat", "1", "--protocol", "ccp")
    assert r.exit_code == 0 and "timed runs" in r.stderr, r.output
    monkeypatch.setenv("OSTLAB_PROGRESS", "0")
    q = invoke("bench", "engines", "--agents", "2", "--objects", "2", "--repeat", "1", "--protocol", "ccp")
    assert q.exit_code == 0 and "timed runs" not in q.stderr


def test_R2216_bench_fault_cases_fit_the_scenario():
    from ostlab.bench.engines import get_fault_cases

    for n in (1, 2, 5, 10):
        for label, doc, _ in get_fault_cases("ccp", n):
            assert all(0 <= c["agent"] < n for c in doc.get("crash", [])), (n, label)
    assert [c["agent"] for c in get_fault_cases("ccp", 10)[1][1]["crash"]] == [3, 7]
    assert not any("crash" in doc for _, doc, _ in get_fault_cases("hcp", 1))
    r = invoke("bench", "engines", "--faults", "--agents", "5", "--objects", "5", "--repeat", "1", "--protocol", "hcp")
    assert r.exit_code == 0 and "does not exist" not in r.output and "crashes" in r.stdout, r.output


def test_R2217_the_ga_has_a_stated_size_budget(here):
    from ostlab.bench.schedule import generate_problem
    from ostlab.spec.coordination import problem_to_json

    with open("p.json", "w", encoding="utf-8") as fh:
        json.dump(problem_to_json(generate_problem(3000, 10, seed=1)), fh)
    r = invoke("solve", "p.json", "--method", "ga")
    assert r.exit_code == 2 and "--max-work" in r.stderr and "115,200,000" in r.stderr
    assert "--max-work" in invoke("solve", "--help").stdout
    small = invoke("solve", "p.json", "--method", "ga", "--generations", "0", "--population", "2", "--json")
    assert small.exit_code == 0 and json.loads(small.stdout)["ga"]["generations"] == 0
    other = invoke("solve", "p.json", "--method", "ccp", "--max-work", "5")
    assert other.exit_code == 2 and "--max-work" in other.stderr


def test_R2210_experiment_paper_reports_with_path_join(here, monkeypatch):
    """The report line joins paths (no 'report//REPORT.md') and the report files are checked first."""
    import ostlab.experiments.paper as paper

    os.makedirs("report", exist_ok=True)
    (here / "report" / "REPORT.md").write_text("my notes\n")
    monkeypatch.setattr(paper, "run_sweep", lambda *a, **k: pytest.fail("the sweep ran before the refusal"))
    r = invoke("experiment", "paper", "--quick", "--out", "report/", "--jobs", "1")
    assert r.exit_code == 2 and "REPORT.md" in r.stderr and "//" not in r.stderr
    assert (here / "report" / "REPORT.md").read_text() == "my notes\n"
    h = invoke("experiment", "--help")
    assert "optimality gaps" in h.stdout


def test_R1957_mcap_floor_recompresses_the_trace_bytes(tmp_path):
    from mcap.writer import CompressionType, Writer

    from ostlab.bench.engines import measure_trace_floor, writer_factory
    from ostlab.refimpl.configuration import RunOptions
    from ostlab.refimpl.fast.engine import run_scenario_fast
    from ostlab.spec.scenario import generate_scenario

    s = generate_scenario(3, 6, 0)
    o = RunOptions()
    w = writer_factory(s, o, str(tmp_path))()
    run_scenario_fast(s, o, w)
    w.close()
    f = measure_trace_floor(w.path, repeat=1)
    assert f["identical"] and f["chunks"] >= 1 and f["best"] > 0
    assert 0 < f["compressed_bytes"] < f["raw_bytes"]
    # negative control: chunks stored uncompressed are not what a zstd writer produces
    plain = tmp_path / "plain.mcap"
    with open(plain, "wb") as fh:
        mw = Writer(fh, compression=CompressionType.NONE)
        mw.start()
        mw.register_channel("/t", "json", mw.register_schema("s", "jsonschema", b"{}"))
        mw.add_message(1, 0, b"{}" * 100, 0)
        mw.finish()
    assert not measure_trace_floor(str(plain), repeat=1)["identical"]


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_R1958_rows_tried_are_counted_without_changing_the_run(protocol):
    from ostlab.bench.engines import count_rows_tried
    from ostlab.refimpl.configuration import RunOptions
    from ostlab.refimpl.engine import run_scenario
    from ostlab.spec.events import ListSink
    from ostlab.spec.scenario import generate_scenario

    s = generate_scenario(3, 6, 1)
    o = RunOptions(protocol=protocol)
    tried = count_rows_tried(s, o)
    plain = run_scenario(s, o).summary
    assert tried["step_summary"] == tried["fast_summary"] == plain
    # every step, each module with rows in its state tries at least one row: at least one try per step
    assert tried["step"] >= plain["steps"] > 0
    assert 0 < tried["fast"] < tried["step"]
    # each row that fired had its event tried first (ccp's one-pass round steps, R1907, fire rows untried)
    sink = ListSink()
    run_scenario(s, o, sink)
    fired = sum(1 for topic, _, r in sink.events if topic == "fsa" and r["module"] != "agent")
    assert tried["step"] >= fired > 0
    if protocol == "hcp":
        assert tried["fast"] >= fired


def test_bench_engines_calls_row_takes_the_calls_a_trace_takes(tmp_path):
    """The ``calls`` row's sink is reported to exactly as a TraceWriter is (the same methods, the same
    arguments, in order), so its seconds are what the engine pays before any record is encoded."""
    from ostlab.bench.engines import CallSink, DropSink, writer_factory
    from ostlab.refimpl.configuration import RunOptions
    from ostlab.refimpl.fast.engine import run_scenario_fast
    from ostlab.spec.scenario import generate_scenario

    def logged(sink, log):
        for name in ("emit", "emit_fsa", "emit_delivered"):
            method = getattr(sink, name, None)
            if method is not None:
                def wrapper(*args, _m=method, _n=name):
                    log.append((_n, args))
                    return _m(*args)
                setattr(sink, name, wrapper)
        return sink

    s = generate_scenario(3, 6, 0)
    for protocol in ("ccp", "hcp"):
        o = RunOptions(protocol=protocol)
        calls, traced, dropped = [], [], []
        run_scenario_fast(s, o, logged(CallSink(), calls))
        w = logged(writer_factory(s, o, str(tmp_path))(), traced)
        run_scenario_fast(s, o, w)
        w.close()
        assert calls == traced and {n for n, _ in calls} == {"emit", "emit_fsa", "emit_delivered"}
        # negative control: a sink without the one-call forms is reported to otherwise
        run_scenario_fast(s, o, logged(DropSink(), dropped))
        assert dropped != calls and {n for n, _ in dropped} == {"emit"}
