"""The fast engine without a sink: closed-form executions and skipped rounds give the step engine's result
(R1964-R1969).

Without a sink nothing but the summary and the final configuration is observable, so the fast
engine may compute whole phases at once.  A differential Hypothesis test runs the fast engine
without a sink and the step engine on generated scenarios (every protocol, latency, sensor range,
partition, budget) and compares the summaries and the final configurations.  Each rule has a
direct test that it is used, and a negative control shows the comparison catches a wrong shortcut.
"""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import given, settings

sys.path.insert(0, os.path.dirname(__file__))  # the run-case strategy, reused
from test_fastengine import run_cases  # noqa: E402

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fastengine import FastEngine, run_scenario_fast
from ostlab.refimpl import fastlogics
from ostlab.refimpl.fastvariants import FastBatchLogic, FastCoordinatorLogic
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area, get_distance


def get_outcome(result) -> tuple:
    """What a run without a sink shows: its summary and its final configuration."""
    e = result.engine
    agents = [(a.id, a.position, dict(a.modules), a.finish_step, a.target) for a in e.agents]
    objects = [(o.id, o.position, o.delivered) for o in e.objects]
    return result.summary, agents, objects


def _same_as_step(run_fast, scenario, options) -> bool:
    return get_outcome(run_fast(scenario, options, None)) == get_outcome(run_scenario(scenario, options))


@settings(max_examples=60)
@given(run_cases())
def test_no_sink_outcome_equals_the_step_engine_on_small_scenarios_R1964_R1965(case):
    """R1964, R1965: without a sink, the summary and the final configuration are the step engine's."""
    scenario, options = case
    assert _same_as_step(run_scenario_fast, scenario, options)


@settings(max_examples=8)
@given(run_cases(min_side=80, max_side=200, max_agents=12, max_objects=40))
def test_no_sink_outcome_equals_the_step_engine_on_medium_scenarios_R1964_R1965(case):
    """R1964, R1965: the same on medium maps (many rounds, long executions)."""
    scenario, options = case
    assert _same_as_step(run_scenario_fast, scenario, options)


def _count_calls(monkeypatch, cls, name) -> list:
    calls: list = []
    real = getattr(cls, name)

    def counted(self, *args):
        done = real(self, *args)
        calls.append(done)
        return done

    monkeypatch.setattr(cls, name, counted)
    return calls


@pytest.mark.parametrize("protocol", ["ccp", "ccp-coordinator"])
@pytest.mark.parametrize("moves", [8, 4])
def test_execution_in_closed_form_without_a_sink_R1964(monkeypatch, protocol, moves):
    """R1964: without a sink the execution is computed at once, after the step everyone adopted the schedule."""
    s = generate_scenario(6, 30, 2, area=Area(60, 30), moves=moves)
    o = RunOptions(protocol=protocol)
    reference = get_outcome(run_scenario(s, o))
    sunk = []
    real_step = FastEngine.sparse_step
    monkeypatch.setattr(FastEngine, "sparse_step", lambda self, due: sunk.append(self.step_no) or real_step(self, due))
    assert run_scenario_fast(s, o, ListSink()).summary == reference[0]
    with_sink = len(sunk)
    sunk.clear()
    assert get_outcome(run_scenario_fast(s, o)) == reference
    adopted = reference[0]["coordination_end"]
    assert max(sunk) == adopted and with_sink > len(sunk) + 30  # no step after the adoption is executed


def test_execution_with_a_budget_inside_it_is_stepped_R1964():
    """R1964: a budget that ends the run during the execution ends it at the same step, same summary."""
    s = generate_scenario(4, 20, 5, area=Area(40, 16))
    full = run_scenario(s, RunOptions()).summary
    for budget in (full["coordination_end"] + 1, (full["coordination_end"] + full["makespan"]) // 2,
                   full["makespan"] - 1, full["makespan"]):
        o = RunOptions(budget=budget)
        reference = get_outcome(run_scenario(s, o))
        assert reference[0]["verdict"] == ("finished" if budget == full["makespan"] else "did_not_terminate")
        assert get_outcome(run_scenario_fast(s, o)) == reference


def _execution_without_waiting(schedule, free, loc, moves=8, arrival=None):
    """Wrong on purpose: each object is lifted when its *first* carrier arrives (R803 broken)."""
    arrival = dict(arrival or {})
    for key, who, _, _ in schedule:
        cell, dest = (key[0], key[1]), (key[2], key[3])
        first = min(arrival.pop(j)[1] if j in arrival else free[j] + get_distance(loc[j], cell, moves) for j in who)
        for j in who:
            free[j], loc[j] = first + get_distance(cell, dest, moves), dest


def test_negative_control_a_closed_form_without_waiting_is_caught_R1964(monkeypatch):
    """Negative control: a closed form that does not wait for the last carrier changes the outcome."""
    s = generate_scenario(6, 30, 2, area=Area(60, 30))
    o = RunOptions()
    assert _same_as_step(run_scenario_fast, s, o)
    monkeypatch.setattr(fastlogics, "compute_execution", _execution_without_waiting)
    assert not _same_as_step(run_scenario_fast, s, o)


@pytest.mark.parametrize("latency", [1, 3])
def test_coordinator_rounds_are_skipped_without_a_sink_R1965(monkeypatch, latency):
    """R1965: without a sink the coordinator's lockstep rounds are jumped over in one call."""
    s = generate_scenario(5, 40, 3, area=Area(40, 20), latency=latency)
    o = RunOptions(protocol="ccp-coordinator")
    reference = get_outcome(run_scenario(s, o))
    calls = _count_calls(monkeypatch, FastCoordinatorLogic, "skip_quiet_rounds")
    assert run_scenario_fast(s, o, ListSink()).summary == reference[0]
    assert not calls  # with a sink every round is stepped
    assert get_outcome(run_scenario_fast(s, o)) == reference
    assert calls.count(True) == 1


def test_coordinator_budget_inside_the_skipped_rounds_R1965():
    """R1965: a budget that ends the run during the coordinator's rounds ends it at the same step."""
    s = generate_scenario(4, 30, 5, area=Area(30, 12))
    o = RunOptions(protocol="ccp-coordinator")
    start = run_scenario(s, o).summary["coordination_start"]
    for budget in (start + 3, start + 60 + 7, start + 60 + 58, start + 60 + 59):
        ob = RunOptions(protocol="ccp-coordinator", budget=budget)
        reference = get_outcome(run_scenario(s, ob))
        assert reference[0]["verdict"] == "did_not_terminate"
        assert get_outcome(run_scenario_fast(s, ob)) == reference


def test_negative_control_a_wrong_coordinator_skip_is_caught_R1965(monkeypatch):
    """Negative control: a skip that forgets the skipped rounds' results changes the summary."""
    s = generate_scenario(4, 20, 1, area=Area(30, 12))
    o = RunOptions(protocol="ccp-coordinator")
    reference = run_scenario(s, o).summary
    real = FastCoordinatorLogic.skip_quiet_rounds

    def forgetful(self, due):
        before = self.engine.messages_sent
        done = real(self, due)
        if done:
            self.engine.messages_sent = before + self.n - 1  # only round r2's selections counted
        return done

    monkeypatch.setattr(FastCoordinatorLogic, "skip_quiet_rounds", forgetful)
    assert run_scenario_fast(s, o).summary != reference


