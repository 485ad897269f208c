"""Semantic first-divergence diff of traces (spec/TRACE.md R1217-R1220).

Differences are planted by hand in an event stream, so where the first divergence must be is
known independently of the diff.
"""

from __future__ import annotations

import copy
import json

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.recording import build_run_config
from ostlab.refimpl.engine import RunOptions
from ostlab.runner import RunRequest, execute_run
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import TraceWriter, diff_traces
from ostlab.traces.diff import compute_first_difference, parse_field_pattern


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    request = RunRequest(generate_scenario(4, 6, 3, area=Area(40, 20)), RunOptions(keyframe_interval=10))
    sink = ListSink()
    execute_run(request, sink)
    events = [(t, s, json.loads(json.dumps(r))) for t, s, r in sink.events]
    d = tmp_path_factory.mktemp("diff")

    def write(name, evs, chunk_size=4096):
        path = str(d / name)
        with TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                         keyframe_interval=10, chunk_size=chunk_size) as w:
            for e in evs:
                w.emit(*e)
        return path

    return events, write


def test_R1217_identical_runs_are_equivalent(base):
    events, write = base
    a, b = write("a.mcap", events), write("b.mcap", events, chunk_size=1000)  # other chunking, same events
    r = diff_traces(a, b)
    assert r.equivalent and r.first is None
    assert sum(c["a"] for c in r.channels.values()) == len(events)
    assert all(c["differ"] == 0 for c in r.channels.values())


def test_R1217_first_divergence_is_the_planted_change_with_context(base):
    events, write = base
    k = next(i for i, e in enumerate(events) if e[0] == "decision" and i > 10)
    changed = copy.deepcopy(events)
    changed[k][2]["threshold"] += 7
    changed[k + 5][2]["step"] = changed[k + 5][2]["step"]  # unchanged later events stay equal
    r = diff_traces(write("a.mcap", events), write("c.mcap", changed), context=4)
    d = r.first
    assert (d.index, d.step, d.channel, d.agent, d.field) == (k, events[k][1], "decision",
                                                              events[k][2]["agent"], "threshold")
    assert (d.a, d.b) == (events[k][2]["threshold"], events[k][2]["threshold"] + 7)
    assert d.context == events[k - 4:k]
    assert r.channels["decision"]["differ"] == 1 and not r.equivalent
    assert sum(c["differ"] for c in r.channels.values()) == 1


def test_R1217_missing_event_and_nested_field(base):
    events, write = base
    k = next(i for i, e in enumerate(events) if e[0] == "message_sent" and i > 20)
    dropped = events[:k] + events[k + 1:]
    r = diff_traces(write("a.mcap", events), write("d.mcap", dropped))
    assert r.first.index == k and r.first.step == events[k][1]
    assert r.channels["message_sent"]["b"] == r.channels["message_sent"]["a"] - 1
    nested = copy.deepcopy(events)
    j = next(i for i, e in enumerate(events) if e[0] == "keyframe" and e[1] > 0)
    nested[j][2]["agents"][2]["position"][1] += 1
    r = diff_traces(write("a.mcap", events), write("n.mcap", nested))
    assert r.first.field == "agents[2].position[1]" and r.first.channel == "keyframe"


def test_R1218_ignore_channel_and_fields(base):
    events, write = base
    changed = copy.deepcopy(events)
    for t, _, rec in changed:
        if t == "fsa" and rec["module"] == "motion":
            rec["target"] = 0 if rec.get("target") != 0 else 1  # another object of the run (TRACE.md R1236)
    a, c = write("a.mcap", events), write("t.mcap", changed)
    assert not diff_traces(a, c).equivalent
    assert diff_traces(a, c, ignore_fields=["fsa:target"]).equivalent
    assert diff_traces(a, c, ignore_fields=["target"]).equivalent
    assert diff_traces(a, c, ignore_topics=["fsa"]).equivalent
    assert not diff_traces(a, c, ignore_fields=["keyframe:target"]).equivalent  # negative control
    assert parse_field_pattern("keyframe:agents[*].waypoint") == ("keyframe", ("agents", "*", "waypoint"))
    with pytest.raises(InputError):
        parse_field_pattern("nochannel:x")
    with pytest.raises(InputError):
        diff_traces(a, c, ignore_topics=["bogus"])


@pytest.mark.parametrize("bad", ["agents[x]", "agents[1", "agents[-1]", "agents[]", "keyframe:agents[w].x"])
def test_R1218_an_index_in_a_field_path_is_a_number_or_a_star(bad):
    """R1218: ``[...]`` in a field path holds a number or ``*``; anything else is a one-line error."""
    with pytest.raises(InputError, match=r"index must be \[N\] or \[\*\]"):
        parse_field_pattern(bad)
    # negative control: the same paths with a number or a star parse
    good = bad.replace("[x]", "[0]").replace("[1", "[1]").replace("[-1]", "[1]").replace("[]", "[*]") \
        .replace("[w]", "[*]")
    assert parse_field_pattern(good)[1][:2] in (("agents", "0"), ("agents", "1"), ("agents", "*"))


def test_R1219_truncated_trace_is_compared_on_its_prefix(base, tmp_path):
    events, write = base
    a = write("a.mcap", events, chunk_size=1500)
    data = open(a, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = diff_traces(a, str(cut))
    t = r.truncated["b"]
    assert t is not None and r.truncated["a"] is None and r.compared_through_step == t
    assert r.first is None and not r.equivalent
    assert r.channels["fsa"]["a"] == sum(1 for e in events if e[0] == "fsa" and e[1] <= t)
    assert f"truncated after step {t}" in r.format_text()


def test_R1220_json_report_and_exit_codes(base, tmp_path):
    events, write = base
    changed = copy.deepcopy(events)
    changed[-1][2]["makespan"] = events[-1][2]["makespan"] + 1000  # a valid record (R1234), another value
    a, b, c = write("a.mcap", events), write("b.mcap", events), write("s.mcap", changed)
    runner = CliRunner()
    same = runner.invoke(cli, ["diff", a, b])
    assert same.exit_code == 0 and "equivalent" in same.output
    diff = runner.invoke(cli, ["diff", a, c, "--json"])
    assert diff.exit_code == 1
    rep = json.loads(diff.output)
    assert rep["format"] == "ostlab-diff/1" and rep["equivalent"] is False
    assert rep["first_divergence"]["channel"] == "summary" and rep["first_divergence"]["field"] == "makespan"
    assert rep["first_divergence"]["b"] == events[-1][2]["makespan"] + 1000 and rep["differing_events"] == 1
    assert set(rep) == {"format", "a", "b", "equivalent", "first_divergence", "channels", "truncated",
                        "compared_through_step", "ignored", "differing_events"}
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    broken = runner.invoke(cli, ["diff", a, str(bad)])
    assert broken.exit_code == 2


def test_R1217_first_difference_visits_sorted_keys_then_indexes():
    assert compute_first_difference({"b": 1, "a": [1, 2]}, {"b": 2, "a": [1, 3]}) == ("a[1]", 2, 3)
    assert compute_first_difference({"a": 1}, {"a": 1, "b": 0}) == ("b", "<absent>", 0)
    assert compute_first_difference([1, 2], [1, 2, 3]) == ("[2]", "<absent>", 3)
    assert compute_first_difference({"a": 1}, {"a": True}) == ("a", 1, True)  # types matter


def test_R1219_two_truncated_traces_are_compared_up_to_the_smaller_point(base, tmp_path):
    """Both truncated: only steps up to the smaller ``truncated_after`` are compared (in either
    order); two traces cut at the same point are equivalent, cut at different points they are not."""
    events, write = base
    a = write("a.mcap", events, chunk_size=1500)
    data = open(a, "rb").read()
    short, long_ = tmp_path / "short.mcap", tmp_path / "long.mcap"
    short.write_bytes(data[: len(data) // 3])
    long_.write_bytes(data[: 3 * len(data) // 4])
    r = diff_traces(str(long_), str(short))
    ts, tl = r.truncated["b"], r.truncated["a"]
    assert ts is not None and tl is not None and ts < tl
    assert r.compared_through_step == ts and diff_traces(str(short), str(long_)).compared_through_step == ts
    assert r.first is None and not r.equivalent
    assert r.channels["fsa"]["a"] == r.channels["fsa"]["b"] == sum(1 for e in events if e[0] == "fsa" and e[1] <= ts)
    same = tmp_path / "same.mcap"
    same.write_bytes(data[: len(data) // 3])
    both = diff_traces(str(short), str(same))
    assert both.equivalent and both.truncated == {"a": ts, "b": ts}
    text = both.format_text()
    assert f"A is truncated after step {ts}" in text and f"B is truncated after step {ts}" in text
    assert "the traces are equivalent" in text
    assert "no divergence in the compared steps" in r.format_text()


def test_R1220_the_readable_report_names_what_it_ignored(base):
    """R1218, R1220: the printed report says which channels and fields were left out, when only channels, only
    fields or both were; a comparison that ignores nothing has no such line (the negative control)."""
    events, write = base
    a, b = write("a.mcap", events), write("b.mcap", events)

    def said(**kw):
        return [line.strip() for line in diff_traces(a, b, **kw).format_text().splitlines() if "ignored:" in line]
    assert said(ignore_topics=["fsa"]) == ["ignored: channels fsa; fields -"]
    assert said(ignore_fields=["target"]) == ["ignored: channels -; fields target"]
    assert said(ignore_topics=["fsa"], ignore_fields=["target"]) == ["ignored: channels fsa; fields target"]
    assert said() == []
