"""Fuzzing every input boundary: scenarios, problems, JSON, CLI arguments, trace files, fault
schedules and replies of an implementation under test (issue 8; R001, R002, R1212, R2002, R1807).

Hypothesis feeds arbitrary JSON values, mutated valid documents, raw bytes and CLI argument
lists; the parsers must either accept the input or raise :class:`InputError`.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from contextlib import redirect_stderr, redirect_stdout

from hypothesis import given
from hypothesis import strategies as st

from pathlib import Path

from hypothesis import settings

from ostlab.cli import cli
from ostlab.harness.wire import WireError, check_reply
from ostlab.spec.faults import parse_fault_schedule
from ostlab.traces import open_trace
from ostlab.spec.coordination import parse_problem
from ostlab.spec.errors import InputError
from ostlab.spec.scenario import load_json, parse_scenario

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**12, 10**12) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=12), kids, max_size=4),
    max_leaves=20,
)

VALID_SCENARIO = {
    "format": "ostlab-scenario/1", "agents": 3, "area": {"width": 20, "height": 10}, "base": [0, 0],
    "sensor_range": 1, "latency": 1,
    "objects": [{"location": [1, 1], "destination": [5, 5], "agents_needed": 2},
                {"location": [0, 9], "destination": [19, 0], "agents_needed": 1}],
}
VALID_PROBLEM = {
    "objects": [{"id": 0, "location": [1, 1], "destination": [5, 5], "agents_needed": 2}],
    "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [3, 3], "cost": 7}],
}


def _paths(doc, prefix=()):
    """Every path to a value inside a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k in sorted(doc):
            yield from _paths(doc[k], prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


def _replace(doc, path, value):
    doc = json.loads(json.dumps(doc))
    if not path:
        return value
    cur = doc
    for p in path[:-1]:
        cur = cur[p]
    cur[path[-1]] = value
    return doc


def _only_input_errors(parse, data):
    try:
        parse(data, source="fuzz.json")
    except InputError as e:
        line = e.one_line()
        assert line.startswith("fuzz.json") and "\n" not in line


@given(json_values)
def test_R001_scenario_parser_on_arbitrary_json(value):
    _only_input_errors(parse_scenario, value)


@given(st.sampled_from(list(_paths(VALID_SCENARIO))), json_values)
def test_R001_scenario_parser_on_mutated_scenarios(path, value):
    _only_input_errors(parse_scenario, _replace(VALID_SCENARIO, path, value))


@given(json_values)
def test_R001_problem_parser_on_arbitrary_json(value):
    _only_input_errors(parse_problem, value)


@given(st.sampled_from(list(_paths(VALID_PROBLEM))), json_values)
def test_R001_problem_parser_on_mutated_problems(path, value):
    _only_input_errors(parse_problem, _replace(VALID_PROBLEM, path, value))


@given(st.binary(max_size=200))
def test_R001_json_loader_on_arbitrary_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "x.json"
    path.write_bytes(data)
    try:
        load_json(path)
    except InputError as e:
        assert e.one_line().startswith(str(path)) and "\n" not in e.one_line()


def test_R001_deeply_nested_json_is_a_one_line_error(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    try:
        load_json(path)
    except InputError as e:
        assert "nested" in e.one_line() and "deep" in e.one_line()


WORDS = ["run", "schedule", "scenario", "generate", "spec", "draw", "bench", "--json", "--protocol", "ccp",
         "--budget", "--keyframe-interval", "--agents", "--objects", "--seed", "--nmax", "--width", "--height",
         "-n", "-m", "-s", "0", "1", "-1", "3", "x", "--", "--help", "nonexistent.json", "--engine", "warp"]


@given(st.lists(st.sampled_from(WORDS), max_size=6))
def test_R002_cli_arguments_never_crash(args):
    if "run" in args and not any(w in args for w in ("--help", "--budget")):
        args = args + ["--budget", "3"]  # keep any accidental real run short
    if "bench" in args:
        args = [a for a in args if a != "bench"]
    if "draw" in args:
        args = [a for a in args if a != "draw"]
    out, err = io.StringIO(), io.StringIO()
    code = 0
    here = os.getcwd()
    os.chdir(tempfile.mkdtemp(prefix="ostlab-fuzz-"))  # a run may record a trace in ostlab-runs/
    with redirect_stdout(out), redirect_stderr(err):
        try:
            cli.main(args=args, prog_name="ostlab")
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        finally:
            os.chdir(here)
    assert code in (0, 1, 2), (args, err.getvalue())
    assert "Traceback" not in err.getvalue()
    if code == 2:
        assert len(err.getvalue().strip().splitlines()) == 1, err.getvalue()


# -- trace files, fault schedules, replies ------------------------------------------------------
ROOT = Path(__file__).resolve().parent.parent
TRACE = (ROOT / "vectors" / "run" / "001-two-agents.mcap").read_bytes()

@st.composite
def damaged_traces(draw):
    """A real trace with bit flips, a cut, or inserted junk."""
    data = bytearray(TRACE)
    for _ in range(draw(st.integers(0, 6))):
        at = draw(st.integers(0, len(data) - 1))
        data[at] ^= 1 << draw(st.integers(0, 7))
    if draw(st.booleans()):
        at = draw(st.integers(0, len(data)))
        data[at:at] = draw(st.binary(min_size=1, max_size=16))
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


@settings(max_examples=max(60, settings().max_examples))
@given(damaged_traces())
def test_R1212_damaged_traces_read_or_fail_with_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "t.mcap"
    path.write_bytes(data)
    try:
        reader = open_trace(str(path))
        events = list(reader.events())
        _ = reader.summary, reader.run_config, reader.truncated_after
        assert all(isinstance(topic, str) and isinstance(step, int) for topic, step, _ in events)
    except InputError as e:
        assert "\n" not in e.one_line() and str(path) in e.one_line()


def test_R1212_undamaged_trace_reads_back():
    """Control: the fuzz input itself is a readable trace with events."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "t.mcap"
        path.write_bytes(TRACE)
        reader = open_trace(str(path))
        assert reader.truncated_after is None and len(list(reader.events())) > 10


VALID_FAULTS = {"format": "ostlab-faults/1", "drop": [{"kind": "select", "from": 0, "nth": 1}],
                "crash": [{"agent": 1, "step": 40}], "random": {"seed": 3, "loss": 0.1}}


@given(st.sampled_from(list(_paths(VALID_FAULTS))), json_values)
def test_R2002_fault_schedule_parser_on_mutated_documents(path, value):
    try:
        parse_fault_schedule(_replace(VALID_FAULTS, path, value), source="f.json")
    except InputError as e:
        assert e.one_line().startswith("f.json") and "\n" not in e.one_line()


def test_R2002_valid_fault_schedule_control():
    assert parse_fault_schedule(VALID_FAULTS) is not None


REPLY_TYPES = ["error", "init_ok", "schedule_ok", "run_ok", "agent_start_ok", "agent_step_ok", "agent_settle_ok",
               "agent_end_ok", "shutdown_ok", "nonsense"]


@given(json_values)
def test_R1807_arbitrary_replies_are_explained_wire_errors(value):
    try:
        check_reply(value, 1, "schedule_ok")
    except WireError as e:
        assert e.kind in ("schema", "wrong_reply") and "\n" not in e.explain()


@given(st.sampled_from(REPLY_TYPES), st.integers(-2, 3), st.dictionaries(st.text(max_size=10), json_values, max_size=4))
def test_R1807_replies_with_random_bodies(kind, rid, body):
    reply = {**body, "type": kind, "in_reply_to": rid}
    try:
        out = check_reply(reply, 1, "schedule_ok")
        assert out["in_reply_to"] == 1 and out["type"] in ("schedule_ok", "error")
    except WireError as e:
        assert "\n" not in e.explain()
