"""The fast engine's shortcuts of issue 14: closed-form executions, skipped and one-pass rounds, fewer
agents run (R1964-R1969, R1926-R1927).

Without a sink nothing but the summary and the final configuration is observable, so the fast
engine may compute whole phases at once (R1964, R1965).  A differential Hypothesis test runs the
fast engine without a sink and the step engine on generated scenarios (every protocol, latency,
sensor range, partition, budget) and compares the summaries and the final configurations; the
shortcuts that hold with a sink too (R1966-R1969) are compared event for event.  Each rule has a
direct test that it is used, and a negative control shows the comparison catches a wrong shortcut.
"""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import given, settings

sys.path.insert(0, os.path.dirname(__file__))  # the run-case strategy and the stream comparison, reused
from test_fastengine import first_difference, get_stream, run_cases  # noqa: E402

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import FastEngine, run_scenario_fast
from ostlab.refimpl.fast import engine as fast_engine
from ostlab.refimpl.fast import logics as fastlogics
from ostlab.refimpl.fast.variants import FastBatchLogic, FastCoordinatorLogic
from ostlab.spec.errors import InterpreterBug
from ostlab.spec.events import TOPIC_DECISION, ListSink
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




def _streams_equal(scenario, options) -> bool:
    return first_difference(get_stream(run_scenario, scenario, options),
                            get_stream(run_scenario_fast, scenario, options)) is None


def _caught(scenario, options) -> bool:
    """Whether a (deliberately wrong) fast engine is caught: a different stream or its own consistency check."""
    try:
        return not _streams_equal(scenario, options)
    except InterpreterBug:
        return True


_BATCH_CASES = [(generate_scenario(4, 20, seed, area=Area(30, 12), latency=latency),
                 RunOptions(protocol="ccp-batch", extra=extra))
                for seed in (0, 1) for extra in ((("batch_size", 2),), ()) for latency in (1, 2)]


@pytest.mark.parametrize("case", range(len(_BATCH_CASES)))
def test_batch_rounds_in_one_pass_R1966(monkeypatch, case):
    """R1966: ccp-batch's quiet round steps take one pass, with and without a sink; the streams are the step engine's."""
    scenario, options = _BATCH_CASES[case]
    calls = _count_calls(monkeypatch, FastBatchLogic, "process_round_step")
    assert _streams_equal(scenario, options)
    assert calls.count(True) >= 3
    calls.clear()
    monkeypatch.setattr(FastBatchLogic, "skip_batch_rounds", False)  # without a sink R1926 would skip them
    assert get_outcome(run_scenario_fast(scenario, options)) == get_outcome(run_scenario(scenario, options))
    assert calls.count(True) >= 3


def test_negative_control_batch_round_steps_that_ignore_other_rows_are_caught_R1966(monkeypatch):
    """Negative control: one-pass round steps taken although an agent senses or arrives in the step are caught."""
    monkeypatch.setattr(FastBatchLogic, "is_quiet_at", lambda self, a, s: True)
    assert any(_caught(sc, o) for sc, o in _BATCH_CASES)


@pytest.mark.parametrize("case", range(len(_BATCH_CASES)))
def test_batch_rounds_skipped_without_a_sink_R1926(monkeypatch, case):
    """R1926: without a sink a batch's rounds are not stepped (no selection is sent); the outcome is the
    step engine's, no one-pass round step is needed, and with a sink nothing is skipped."""
    scenario, options = _BATCH_CASES[case]
    skips = _count_calls(monkeypatch, FastBatchLogic, "process_batch_skip")
    rounds = _count_calls(monkeypatch, FastBatchLogic, "process_round_step")
    assert run_scenario_fast(scenario, options, ListSink()).summary == run_scenario(scenario, options).summary
    assert not skips and rounds.count(True) >= 3
    rounds.clear()
    assert get_outcome(run_scenario_fast(scenario, options)) == get_outcome(run_scenario(scenario, options))
    assert skips.count(True) >= 2 and not rounds.count(True)


def _batch_windows(scenario, options) -> list[tuple[int, int]]:
    """The (start step, end step) of every batch of m >= 2 objects, from the step engine's decisions."""
    sink = ListSink()
    run_scenario(scenario, options, sink)
    spans: dict[int, list[int]] = {}
    for record in sink.of(TOPIC_DECISION):
        if record["agent"] == 0:
            spans.setdefault(record["batch"]["index"], [record["batch"]["start"], len(record["batch"]["objects"])])
    lat = scenario.latency
    return [(b, b + m * lat) for b, m in spans.values() if m >= 2]


@pytest.mark.parametrize("latency", [1, 2])
def test_batch_skip_with_a_budget_inside_the_batch_R1926(latency):
    """R1926: a budget that ends the run inside a batch's rounds ends it at the same step, same summary."""
    scenario = generate_scenario(4, 20, 0, area=Area(30, 12), latency=latency)
    options = RunOptions(protocol="ccp-batch", extra=(("batch_size", 3),))
    windows = _batch_windows(scenario, options)
    assert windows
    for start, end in windows[:3]:
        for budget in (start, start + 1, end - 1, end):
            o = RunOptions(protocol="ccp-batch", extra=(("batch_size", 3),), budget=budget)
            reference = get_outcome(run_scenario(scenario, o))
            assert reference[0]["verdict"] == "did_not_terminate"
            assert get_outcome(run_scenario_fast(scenario, o)) == reference


def test_negative_control_a_batch_skip_past_the_budget_is_caught_R1926(monkeypatch):
    """Negative control: a skip taken although the batch ends after the budget counts selections that are never
    delivered (and one that counts one selection per batch instead of m is caught on any run)."""
    scenario = generate_scenario(4, 20, 0, area=Area(30, 12))
    options = RunOptions(protocol="ccp-batch", extra=(("batch_size", 3),))
    start, _ = _batch_windows(scenario, options)[0]
    o = RunOptions(protocol="ccp-batch", extra=(("batch_size", 3),), budget=start)
    assert _same_as_step(run_scenario_fast, scenario, o)
    real = FastBatchLogic.process_batch_skip

    def past_the_budget(self, a):
        e = self.engine
        budget, e.budget = e.budget, 10 ** 9
        try:
            return real(self, a)
        finally:
            e.budget = budget

    monkeypatch.setattr(FastBatchLogic, "process_batch_skip", past_the_budget)
    assert not _same_as_step(run_scenario_fast, scenario, o)

    def forgetful(self, a):
        e = self.engine
        sent, delivered = e.messages_sent, e.messages_delivered
        done = real(self, a)
        if done:
            e.messages_sent, e.messages_delivered = sent + 1, delivered
        return done

    monkeypatch.setattr(FastBatchLogic, "process_batch_skip", forgetful)
    assert not _same_as_step(run_scenario_fast, scenario, options)


@pytest.mark.parametrize("case", range(len(_BATCH_CASES)))
def test_sender_runs_from_its_found_delivery_without_a_sink_R1927(monkeypatch, case):
    """R1927: without a sink no announcement timer is set; the sender is run from its found's delivery when a
    batch is then due for it, and the outcome is the step engine's (with a sink the timers stay)."""
    scenario, options = _BATCH_CASES[case]
    woken = []
    real = FastBatchLogic.process_sender_announcement

    def counted(self, msg, hot):
        had = msg.sender in hot
        real(self, msg, hot)
        woken.append(not had and msg.sender in hot)

    monkeypatch.setattr(FastBatchLogic, "process_sender_announcement", counted)
    engine = FastEngine(scenario, options)
    assert get_outcome(engine.run()) == get_outcome(run_scenario(scenario, options))
    assert all(not a.mem["ripe"] for a in engine.agents) and any(woken)
    sunk = FastEngine(scenario, options, ListSink())
    sunk.run()
    assert not sunk.logic.wake_sender_on_delivery


def test_negative_control_a_sender_left_unwoken_is_caught_R1927(monkeypatch):
    """Negative control: dropping the timer without running the sender from its delivery is caught."""
    monkeypatch.setattr(FastBatchLogic, "process_sender_announcement", lambda self, msg, hot: None)

    def differs(scenario, options) -> bool:
        try:
            return not _same_as_step(run_scenario_fast, scenario, options)
        except InterpreterBug:
            return True

    assert any(differs(sc, o) for sc, o in _BATCH_CASES)


_WAITING_CASES = [(generate_scenario(6, 30, 2, area=Area(60, 30)), RunOptions(protocol=p))
                  for p in ("ccp", "ccp-batch", "hcp")]


@pytest.mark.parametrize("case", range(len(_WAITING_CASES)))
def test_waiting_agents_run_only_when_the_count_reaches_the_need_R1967(monkeypatch, case):
    """R1967: an agent WAITING for an object is touched only at a count of at least the object's need."""
    scenario, options = _WAITING_CASES[case]
    seen = []
    real = FastEngine.touch

    def touch(self, j):
        a = self.agents[j]
        if a.modules["motion"] == "WAITING":
            seen.append(self.committed[a.target] >= self.object_by_key[a.target].agents_needed)
        real(self, j)

    monkeypatch.setattr(FastEngine, "touch", touch)
    assert _streams_equal(scenario, options)
    assert seen and all(seen)


def test_negative_control_waiting_agents_touched_one_join_late_are_caught_R1967(monkeypatch):
    """Negative control: touching the waiting agents only above the need (one join late) is caught."""
    real = fastlogics.FastCCPLogic._touch_waiting

    def late(self, key):
        e = self.engine
        if e.committed.get(key, 0) > e.object_by_key[key].agents_needed:
            real(self, key)

    monkeypatch.setattr(fastlogics.FastCCPLogic, "_touch_waiting", late)
    assert _caught(*_WAITING_CASES[0])


@pytest.mark.parametrize("protocol", ["ccp", "ccp-batch", "ccp-coordinator", "hcp"])
def test_search_module_skipped_when_quiet_R1968(monkeypatch, protocol):
    """R1968: the search module is skipped when nothing is sensed and the sweep goes on; the streams are equal."""
    scenario = generate_scenario(6, 30, 2, area=Area(60, 30))
    options = RunOptions(protocol=protocol)
    assert FastEngine(scenario, options).search_gate
    quiet = _count_calls(monkeypatch, FastEngine, "is_search_quiet")
    assert _streams_equal(scenario, options)
    assert quiet.count(True) > 0


def test_search_gate_off_for_other_search_events_R1968(monkeypatch):
    """R1968: a search row whose event is not the step logics' sensing or sweep end keeps the module running."""
    monkeypatch.setattr(fastlogics.FastCCPLogic, "event_search_object_found", lambda self, a: bool(a.mem["sensed"]))
    assert not FastEngine(generate_scenario(3, 5, 0), RunOptions()).search_gate


def test_negative_control_a_search_gate_that_ignores_sensing_is_caught_R1968(monkeypatch):
    """Negative control: a gate that skips the search module although something was sensed is caught."""
    monkeypatch.setattr(FastEngine, "is_search_quiet", lambda self, a: a.waypoint < len(a.path))
    assert _caught(generate_scenario(6, 30, 2, area=Area(60, 30)), RunOptions())


def test_realizations_checked_once_still_catch_a_bad_row_R1969(monkeypatch):
    """R1969: the memoised R605 check still refuses a global event the global machine does not allow."""
    scenario = generate_scenario(4, 10, 1, area=Area(30, 12))
    engine = FastEngine(scenario, RunOptions())
    engine.allowed = {x for x in engine.allowed if x[1] != "next_object"}
    with pytest.raises(InterpreterBug, match="does not realize"):
        engine.run()


@pytest.mark.parametrize("protocol", ["ccp", "ccp-batch", "ccp-coordinator", "hcp"])
def test_is_done_from_the_first_unfinished_agent_R1969(monkeypatch, protocol):
    """R1969: the fast engine's "every agent final" equals the channel's at every check."""
    scenario = generate_scenario(5, 20, 3, area=Area(40, 20))
    answers = []
    real = FastEngine.is_done

    def is_done(self):
        mine = real(self)
        answers.append(mine == self.channel.is_done())
        return mine

    monkeypatch.setattr(FastEngine, "is_done", is_done)
    assert FastEngine(scenario, RunOptions(protocol=protocol)).final_absorbing
    assert _streams_equal(scenario, RunOptions(protocol=protocol))
    assert answers and all(answers)


def test_batch_filing_at_once_equals_one_by_one_R1969(monkeypatch):
    """R1969, R1988: without a sink ccp-batch files found and select messages for all recipients at once (the
    fleet's tables hold a broadcast once); the outcome is the one of filing them one by one into each agent's
    own tables (and the step engine's)."""
    scenario, options = _BATCH_CASES[0]
    at_once = get_outcome(run_scenario_fast(scenario, options))
    monkeypatch.setattr(fast_engine, "SharedTables", lambda n: None)  # every agent its own tables, filed one by one
    monkeypatch.setattr(FastBatchLogic, "wake_sender_on_delivery", False)  # R1927 runs the sender from file_broadcast
    assert get_outcome(run_scenario_fast(scenario, options)) == at_once == get_outcome(run_scenario(scenario, options))
