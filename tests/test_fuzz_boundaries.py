"""Hypothesis fuzzing of the other input boundaries (issue 8): trace files, fault schedules and
replies of an implementation under test.  Each must give a typed, one-line failure, never a crash
or a hang (R001, R1212, R2002, R1807)."""

from __future__ import annotations

import json
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from ostlab.harness.wire import WireError, check_reply
from ostlab.spec.errors import InputError
from ostlab.spec.faults import parse_fault_schedule
from ostlab.traces import open_trace

ROOT = Path(__file__).resolve().parent.parent
TRACE = (ROOT / "vectors" / "run" / "001-two-agents.mcap").read_bytes()

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=12), kids, max_size=4),
    max_leaves=16,
)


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


def _paths(doc, prefix=()):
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
