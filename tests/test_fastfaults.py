"""The fast engine runs faulty runs itself, event for event the step engine's (R1913-R1918).

A differential Hypothesis test runs both engines on generated scenarios with generated fault
schedules (every fault kind, random rates) and options (``reliable``, ``recover``, heartbeats,
HCP's deadlock schemes) and compares the serialised streams.  Explicit cases pin every fault kind
and option for ``ccp`` and ``hcp``.  Negative controls show the comparison catches a fast engine
that skips a crash step, wakes a retransmission late, or does not run a suspecting agent.
"""

from __future__ import annotations

import json
import os
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, os.path.dirname(__file__))  # the stream comparison and the fault strategies, reused
from test_fastengine import first_difference, get_stream  # noqa: E402
from test_faults_properties import fault_schedules, small_scenarios  # noqa: E402

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import (
    FAST_LOGICS,
    INF,
    FastEngine,
    FaultyFastEngine,
    is_faulty_fast_supported,
    run_faulty_fast,
    run_scenario_fast,
)
from ostlab.refimpl.fast.faults import FAULTY_MIXINS, FaultyFastCCPRounds, get_faulty_fast_logic
from ostlab.refimpl.faults import CCPRecoveryLogic
from ostlab.spec.errors import InterpreterBug
from ostlab.spec.faults import parse_fault_schedule
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

F = "ostlab-faults/1"


@st.composite
def faulty_runs(draw, max_agents: int = 4, max_objects: int = 5):
    """A small scenario, a fault schedule for it and run options (protocol, layers, budget)."""
    s = draw(small_scenarios(max_agents=max_agents, max_objects=max_objects))
    protocol = draw(st.sampled_from(["ccp", "hcp", "ccp-coordinator", "ccp-batch"]))
    schedule = draw(fault_schedules(s, max_step=120, protocol=protocol))
    extra: dict = {}
    if protocol == "ccp-batch":
        extra["batch_size"] = draw(st.integers(1, 4))
    elif protocol == "ccp":
        extra["reliable"] = draw(st.booleans())
        extra["recover"] = draw(st.booleans())
        if extra["recover"] and draw(st.booleans()):
            extra["heartbeat"] = draw(st.integers(1, 12))
        extra = {k: v for k, v in extra.items() if v}
    elif protocol == "hcp":
        extra["deadlock"] = draw(st.sampled_from(["none", "priority", "timeout"]))
    budget = draw(st.one_of(st.none(), st.integers(1, 400)))
    return s, RunOptions(protocol=protocol, keyframe_interval=draw(st.sampled_from([1, 7, 100])),
                         budget=budget, extra=tuple(sorted(extra.items())), faults=schedule)


def assert_same_stream(s, o, run=run_scenario_fast) -> list[str]:
    """Both engines give the same stream, or both fail alike (the step engine's failure, reproduced)."""
    try:
        step = get_stream(run_scenario, s, o)
    except Exception as err:  # a bug of the step logic under faults: the fast engine must meet it too
        with pytest.raises(type(err)) as caught:
            get_stream(run, s, o)
        assert str(caught.value) == str(err)
        return []
    diff = first_difference(step, get_stream(run, s, o))
    assert diff is None, diff
    return step


@settings(max_examples=120)
@given(faulty_runs())
def test_R1913_R1914_R1915_R1916_R1917_fast_equals_step_on_faulty_runs(case):
    """R1913-R1917: identical streams under generated fault schedules and fault-tolerance options."""
    s, o = case
    assert_same_stream(s, o)


@settings(max_examples=8)
@given(st.integers(0, 2**16), st.sampled_from(["ccp", "hcp"]), st.integers(0, 3))
def test_R1913_R1917_fast_equals_step_on_larger_faulty_runs(seed, protocol, mode):
    """R1913, R1917: identical streams on a larger map with random rates, crashes and the layers."""
    s = generate_scenario(6, 14, seed, area=Area(60, 30), latency=1 + seed % 2)
    doc = {"format": F, "random": {"seed": seed, "loss": 0.05 * (mode % 2), "duplicate": 0.1, "delay_max": 2,
                                   "reorder": 0.3},
           "crash": [{"agent": seed % 6, "step": 40 + seed % 90}]}
    extra = ((("recover", True),), (("reliable", True),), (("recover", True), ("reliable", True)), ())[mode]
    if protocol == "hcp":
        extra = ()
    o = RunOptions(protocol=protocol, keyframe_interval=25, extra=extra, faults=parse_fault_schedule(doc))
    assert_same_stream(s, o)


SCENARIO = dict(agents=4, objects=6, seed=3, area=Area(40, 20))

#: (protocol, schedule entries, options, the fault event the run must show)
CASES = [
    ("ccp", {"drop": [{"kind": "select", "from": 2, "to": 0, "nth": 3}]}, (), "drop"),
    ("ccp", {"delay": [{"kind": "found", "by": 3}]}, (), "delay"),
    ("ccp", {"duplicate": [{"kind": "select", "copies": 2, "after": 1}]}, (), "duplicate"),
    ("ccp", {"reorder": [{"step": k} for k in range(0, 120, 3)]}, (), "reorder"),
    ("ccp", {"crash": [{"agent": 1, "step": 30}]}, (), "crash"),
    ("ccp", {"crash": [{"agent": 1, "step": 60}]}, (), "crash"),
    ("ccp", {"miss": [{"agent": 2, "object": 0}]}, (), "miss"),
    ("ccp", {"random": {"seed": 3, "loss": 0.2, "duplicate": 0.2, "delay_max": 3, "reorder": 0.5}}, (), "drop"),
    ("ccp", {"random": {"seed": 3, "loss": 0.2, "delay_max": 3}}, (("reliable", True),), "drop"),
    ("ccp", {"crash": [{"agent": 1, "step": 60}]}, (("recover", True),), "suspect"),
    ("ccp", {"crash": [{"agent": 2, "step": 5}]}, (("heartbeat", 4), ("recover", True)), "suspect"),
    ("ccp", {"crash": [{"agent": 1, "step": 60}], "random": {"seed": 5, "loss": 0.1}},
     (("recover", True), ("reliable", True)), "suspect"),
    ("ccp", {}, (("reliable", True),), None),
    ("ccp", {}, (("recover", True),), None),
    ("hcp", {"drop": [{"kind": "offer", "nth": 0}]}, (), "drop"),
    ("hcp", {"delay": [{"kind": "help", "by": 4}]}, (), "delay"),
    ("hcp", {"duplicate": [{"kind": "accept", "copies": 1}]}, (), "duplicate"),
    ("hcp", {"reorder": [{"step": k} for k in range(0, 200, 2)]}, (), "reorder"),
    ("hcp", {"crash": [{"agent": 0, "step": 45}]}, (), "crash"),
    ("hcp", {"miss": [{"agent": 2, "object": 0}]}, (), "miss"),
    ("hcp", {"random": {"seed": 9, "loss": 0.1, "duplicate": 0.2, "delay_max": 3, "reorder": 0.5}},
     (("deadlock", "timeout"),), "drop"),
    ("ccp-coordinator", {"delay": [{"kind": "result", "by": 2}]}, (), "delay"),
    ("ccp-coordinator", {"drop": [{"kind": "select", "nth": 1}]}, (), "drop"),
    ("ccp-coordinator", {"crash": [{"agent": 2, "step": 60}]}, (), "crash"),
    ("ccp-batch", {"delay": [{"kind": "found", "by": 3}]}, (("batch_size", 2),), "delay"),
    ("ccp-batch", {"duplicate": [{"kind": "found", "copies": 2}]}, (("batch_size", 2),), "duplicate"),
    ("ccp-batch", {"random": {"seed": 4, "loss": 0.1, "duplicate": 0.2, "delay_max": 3, "reorder": 0.5}},
     (), "drop"),
]


@pytest.mark.parametrize("protocol,entries,extra,fault", CASES)
def test_R1913_R1915_R1916_every_fault_kind_and_option(protocol, entries, extra, fault):
    """R1913, R1915, R1916: each fault kind and each layer, for ccp and hcp, runs natively and equal."""
    s = generate_scenario(**SCENARIO)
    o = RunOptions(protocol=protocol, keyframe_interval=5, extra=extra,
                   faults=parse_fault_schedule({"format": F, **entries}))
    stream = assert_same_stream(s, o)
    if fault is not None:  # the case exercises what it names
        assert any(f'"fault":"{fault}"' in e for e in stream), fault
    engine = FaultyFastEngine(s, o)
    calls = []
    original = engine.sparse_step
    engine.sparse_step = lambda due: (calls.append(1), original(due))
    summary = engine.run().summary
    assert summary == run_scenario(s, o).summary
    assert len(calls) < summary["steps"]  # R1914: quiet steps are skipped under faults too


def test_R1914_layer_steps_are_interesting():
    """R1914: crash steps, heartbeat steps k H, check steps k H + latency, retransmission deadlines."""
    s = generate_scenario(4, 6, 3, area=Area(40, 20), latency=1)
    o = RunOptions(extra=(("heartbeat", 7), ("recover", True)),
                   faults=parse_fault_schedule({"format": F, "crash": [{"agent": 1, "step": 33}]}))
    e = FaultyFastEngine(s, o)
    got = []
    for step in (0, 1, 2, 8, 9, 29, 30, 34):
        e.step_no = step
        got.append(e.get_next_layer_step())
    # heartbeats 0, 7, 14, ...; checks 1, 8, 15, 22, 29, 36; the crash 33
    assert got == [0, 1, 7, 8, 14, 29, 33, 35]
    r = FaultyFastEngine(s, RunOptions(extra=(("reliable", True),)))
    r.channel.rel.unacked[(0, 1, 0)] = [None, 50]
    r.step_no = 40
    assert r.get_next_layer_step() == 50
    assert FastEngine(s, RunOptions()).get_next_layer_step() == INF


def test_R1918_every_protocol_runs_its_faulty_runs_on_the_fast_engine():
    """R1918: every protocol's faulty runs run on the fast engine itself, the variants included."""
    from ostlab.spec.machines import PROTOCOLS

    assert all(is_faulty_fast_supported(name) for name in PROTOCOLS)
    s = generate_scenario(3, 4, 1, area=Area(30, 20))
    sched = parse_fault_schedule({"format": F, "crash": [{"agent": 1, "step": 25}],
                                  "random": {"seed": 3, "loss": 0.1, "duplicate": 0.2, "delay_max": 2}})
    for name in ("ccp-batch", "ccp-coordinator"):
        o = RunOptions(protocol=name, faults=sched)
        engine = FaultyFastEngine(s, o)
        assert engine.run().summary == run_scenario(s, o).summary
        assert get_stream(run_faulty_fast, s, o) == get_stream(run_scenario, s, o)


def test_R1913_R1917_the_composed_logic_decides_as_the_step_logic():
    """R1913, R1917: the faulty logic is the fast logic over the step logic the channel binds (recovery included)."""
    from ostlab.refimpl.fast.engine import FastCCPLogic

    plain = get_faulty_fast_logic(FastCCPLogic, CCPRecoveryLogic)  # R1913 alone: no shared rounds
    assert issubclass(plain, FastCCPLogic) and issubclass(plain, CCPRecoveryLogic)
    assert plain.action_recoordinate is CCPRecoveryLogic.action_recoordinate
    assert all(getattr(plain, name) is getattr(CCPRecoveryLogic, name) for name in FastCCPLogic.FAULT_FREE_ONLY)
    cls = get_faulty_fast_logic(FastCCPLogic, CCPRecoveryLogic, FAULTY_MIXINS["ccp"])  # R1917's shared rounds
    assert cls.action_close_round is FaultyFastCCPRounds.action_close_round
    assert cls.action_recoordinate is CCPRecoveryLogic.action_recoordinate
    assert cls.step_logic is CCPRecoveryLogic


# -- negative controls: the comparison catches a faulty fast engine wrong by one step -------------

class _NoCrashStep(FaultyFastEngine):
    """Wrong on purpose: crash steps are not interesting (the crash waits for the next event)."""

    def get_next_layer_step(self):
        saved, self.channel.crash_steps = self.channel.crash_steps, []
        try:
            return super().get_next_layer_step()
        finally:
            self.channel.crash_steps = saved


class _LateRetransmission(FaultyFastEngine):
    """Wrong on purpose: a retransmission deadline wakes the engine one step late."""

    def get_next_layer_step(self):
        t = super().get_next_layer_step()
        rel = self.channel.rel
        if rel is not None and rel.unacked and t == min(v[1] for v in rel.unacked.values()):
            return t + 1
        return t


class _LateCrashFreeze(FaultyFastEngine):
    """Wrong on purpose: a crashed agent is frozen where it stands one step after its crash."""

    def _freeze(self, a, s):
        self.materialize(a, s + 1)
        self.segment[a.id] = ("still", a.position)


class _NoSuspectWake(FaultyFastEngine):
    """Wrong on purpose: in a check step the agents whose suspicions grew do not run."""

    def _wake_suspecting(self, hot, before):
        return None


class _ShortReplay(FaultyFastCCPRounds):
    """Wrong on purpose: an agent leaving its group replays one round too few."""

    def get_group_replica(self, a, g, k):
        return super().get_group_replica(a, g, max(k - 1, 0))


class _ShortReplayEngine(FaultyFastEngine):
    def _make_logic(self, logic_class):
        return get_faulty_fast_logic(FAST_LOGICS["ccp"], logic_class, (_ShortReplay,))(self)


def _runner(engine_class):
    return lambda scenario, options, sink: engine_class(scenario, options, sink).run()


@pytest.mark.parametrize("engine_class,entries,extra", [
    (_NoCrashStep, {"crash": [{"agent": 1, "step": 20}]}, ()),
    (_LateCrashFreeze, {"crash": [{"agent": 1, "step": 12}]}, ()),
    (_LateRetransmission, {"random": {"seed": 3, "loss": 0.3}}, (("reliable", True),)),
    (_NoSuspectWake, {"crash": [{"agent": 1, "step": 110}]}, (("recover", True),)),
    (_ShortReplayEngine, {"drop": [{"kind": "select", "from": 2, "to": 0, "nth": 3}]}, ()),
])
def test_R1914_R1915_R1916_R1917_negative_controls_are_caught(engine_class, entries, extra):
    """R1914-R1917: a skipped crash step, a late freeze, a late retransmission, a suspect not run, a
    replica replayed one round short: each is caught."""
    s = generate_scenario(**SCENARIO)
    o = RunOptions(keyframe_interval=1, extra=extra, faults=parse_fault_schedule({"format": F, **entries}))
    assert_same_stream(s, o)  # the right engine passes
    step = get_stream(run_scenario, s, o)
    try:
        wrong = get_stream(_runner(engine_class), s, o)
    except Exception:  # an InterpreterBug from the engine's own checks is caught too, never silent
        return
    assert first_difference(step, wrong)


def test_R2059_hcp_request_ended_by_a_delivery_under_faults_ends_with_a_verdict():
    """R2059, R2057: a requester whose object is delivered before its request completes (a lost
    release) returns to LISTENING; the run ends with a verdict on both engines, identically."""
    from ostlab.refimpl.engine import RunOptions, run_scenario
    from ostlab.refimpl.fast.engine import run_scenario_fast
    from ostlab.spec.faults import parse_fault_schedule
    from ostlab.spec.scenario import generate_scenario
    from ostlab.spec.world import Area

    s = generate_scenario(4, 4, 5, nmax=4, area=Area(6, 10), latency=1)
    f = parse_fault_schedule({"format": "ostlab-faults/1", "drop": [{"from": 2, "nth": 1}, {"kind": "search_done"}],
                              "random": {"seed": 33365, "loss": 0.15, "duplicate": 0.3, "delay_max": 1,
                                         "reorder": 0.5}})
    o = RunOptions(protocol="hcp", extra=(("deadlock", "timeout"),), faults=f)
    step = get_stream(run_scenario, s, o)
    assert any('"event":"job_over"' in e and '"from":"REQUESTING"' in e for e in step)
    assert json.loads(step[-1])[2]["verdict"] in ("finished", "stranded", "deadlock", "did_not_terminate")
    assert step == get_stream(run_scenario_fast, s, o)


@pytest.mark.parametrize("protocol,entries", [
    ("ccp-coordinator", {"drop": [{"kind": "select", "nth": 1}]}),
    ("ccp-batch", {"random": {"seed": 4, "loss": 0.1, "duplicate": 0.2, "delay_max": 3, "reorder": 0.5}})])
def test_negative_control_R1918_variant_on_shared_rounds_under_faults_is_caught(protocol, entries):
    """R1918: a variant whose faulty runs keep the fault-free shared rounds (identical replicas) is caught."""
    from ostlab.refimpl.fast.engine import FAST_LOGICS as logics

    s = generate_scenario(**SCENARIO)
    extra = (("batch_size", 2),) if protocol == "ccp-batch" else ()
    o = RunOptions(protocol=protocol, extra=extra, faults=parse_fault_schedule({"format": F, **entries}))
    step = get_stream(run_scenario, s, o)
    assert step == get_stream(run_scenario_fast, s, o)
    saved = logics[protocol]
    logics[protocol] = type("WrongShared", (saved,), {"FAULT_FREE_ONLY": ()})
    try:
        wrong = get_stream(run_scenario_fast, s, o)
    except Exception:  # an InterpreterBug (a ballot or result differing from the shared one), never silent
        return
    finally:
        logics[protocol] = saved
    assert first_difference(step, wrong) is not None
