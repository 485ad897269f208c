"""SPEC.md chapter 21: the worked example is the reference run's stream, regenerated (R2101-R2105)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ostlab import worked_example as wx
from ostlab.harness.run_level import compute_events_digest
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import run_scenario_fast
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import parse_scenario


def _spec_text() -> str:
    return resources.files("ostlab.spec").joinpath("SPEC.md").read_text(encoding="utf-8")


def test_R2101_R2105_spec_chapter_21_is_the_fresh_reference_run():
    assert wx.get_spec_section(_spec_text()) == wx.compute_worked_example()
    assert wx.main(["--check"]) == 0


def test_R2105_negative_control_another_run_gives_another_text(monkeypatch):
    changed = {**wx.WORKED_EXAMPLE_SCENARIO, "latency": 2}
    monkeypatch.setattr(wx, "WORKED_EXAMPLE_SCENARIO", changed)
    assert wx.compute_worked_example() != wx.get_spec_section(_spec_text())


def _plain_events(runner):
    sink = ListSink()
    runner(parse_scenario(wx.WORKED_EXAMPLE_SCENARIO), RunOptions(keyframe_interval=wx.KEYFRAME_INTERVAL), sink)
    return sink.events


def test_R2104_digest_in_the_text_is_every_engines_stream():
    step_events = _plain_events(run_scenario)
    digest = compute_events_digest(step_events)
    assert f"is `{digest}`" in wx.get_spec_section(_spec_text())
    assert _plain_events(run_scenario_fast) == step_events  # R2105: the fast engine reports the same records
    assert wx.compute_worked_events()[0] == step_events  # noting phases changes nothing


def test_R2103_phases_are_those_of_R606():
    events, phases = wx.compute_worked_events()
    for (topic, _, rec), phase in zip(events, phases):
        if topic in ("keyframe", "message_delivered"):
            assert phase == "a"
        elif topic == "object" and rec["event"] == "pickup":
            assert phase == "d"
        elif phase == "c":  # the settle phase runs motion modules only (and reports their global transitions)
            assert topic == "fsa" and rec["module"] in ("motion", "agent")
    assert "c" in phases and phases[-1] == "end"


def test_R2102_derived_values_match_the_scenario():
    s = parse_scenario(wx.WORKED_EXAMPLE_SCENARIO)
    text = wx.get_spec_section(_spec_text())
    summary = _plain_events(run_scenario)[-1][2]
    ends = [a["search_end"] for a in summary["agents"]]
    assert f"T = {ends}" in text and f"S = {summary['coordination_start']}" in text
    assert f"partition is {s.partition_shape[0]} x {s.partition_shape[1]}" in text


def test_R2104_the_corpus_vector_is_the_worked_example():
    from ostlab.harness.vectors import load_corpus

    v = next(v for v in load_corpus(Path(__file__).parent.parent / "vectors").vectors
             if v.id == "run/spec-005-worked-example")
    assert v.data["expect"]["digest"] == compute_events_digest(_plain_events(run_scenario))
    assert v.data["request"]["options"]["keyframe_interval"] == wx.KEYFRAME_INTERVAL
