"""The fast engine reproduces the step engine's event stream byte for byte (R1901-R1907).

A differential Hypothesis test runs both engines on generated scenarios (small and medium maps,
every sensor range, latency, base, partition, keyframe interval and budget) and compares the
serialised ``(topic, step, record)`` streams.  Negative controls show the comparison catches a
fast engine that is wrong by one step.
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.engine import (
    FAST_LOGICS,
    FastCCPLogic,
    FastEngine,
    FastHCPLogic,
    compute_sense_steps,
    get_position_after,
    is_fast_supported,
    run_scenario_fast,
)
from ostlab.runner import ENGINES
from ostlab.spec.errors import InterpreterBug
from ostlab.spec.events import ListSink
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import generate_scenario, get_default_scenario
from ostlab.spec.search import compute_partition_shape
from ostlab.spec.world import Area, compute_step_toward, get_distance


#: The CCP variants of chapter 14 (their fast logics: R1909-R1912).
VARIANTS = ("ccp-coordinator", "ccp-batch")


def get_stream(run, scenario, options) -> list[str]:
    """The run's events, each serialised canonically (sorted keys, compact)."""
    sink = ListSink()
    run(scenario, options, sink)
    return [json.dumps([t, s, r], sort_keys=True, separators=(",", ":")) for t, s, r in sink.events]


def first_difference(a: list[str], b: list[str]) -> str | None:
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"event {i}:\n step: {x[:400]}\n fast: {y[:400]}"
    if len(a) != len(b):
        return f"lengths differ: step {len(a)}, fast {len(b)}"
    return None


@st.composite
def run_cases(draw, min_side: int = 4, max_side: int = 60, max_agents: int = 8, max_objects: int = 12,
              protocols: tuple[str, ...] | None = None):
    """Scenarios with run options, covering every knob the step engine has (``protocols``: all)."""
    if min_side < 2 or max_side < min_side:
        raise ValueError("need 2 <= min_side <= max_side")
    if protocols is not None and (not protocols or not set(protocols) <= set(PROTOCOLS)):
        raise ValueError(f"protocols must be a non-empty subset of {sorted(PROTOCOLS)}")
    width = draw(st.integers(min_side, max_side))
    height = draw(st.integers(min_side, max_side))
    n = draw(st.integers(1, max_agents))
    try:
        cols, rows = compute_partition_shape(n, width, height)
    except Exception:
        n, (cols, rows) = 1, (1, 1)
    m = draw(st.integers(0, max_objects))
    seed = draw(st.integers(0, 2**32 - 1))
    base = (draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1)))
    s = generate_scenario(agents=n, objects=m, seed=seed, nmax=draw(st.integers(1, 10)),
                          area=Area(width, height), base=base, sensor_range=draw(st.integers(0, 3)),
                          latency=draw(st.integers(1, 3)))
    if draw(st.booleans()) and rows > 1 and cols * rows == n and cols <= height and rows <= width:
        # an explicit, transposed partition (R401 allows any cols x rows = N)
        s = dataclasses.replace(s, partition=(rows, cols), _cache={})
    protocol = draw(st.sampled_from(sorted(protocols or PROTOCOLS)))
    extra: dict = {}
    if protocol == "hcp":
        extra["deadlock"] = draw(st.sampled_from(["none", "priority", "timeout"]))
        if extra["deadlock"] == "timeout" and draw(st.booleans()):
            extra["timeout"] = draw(st.integers(1, 40))
            extra["backoff"] = draw(st.integers(1, 20))
    elif protocol == "ccp-batch":
        extra["batch_size"] = draw(st.integers(1, 5))
    options = RunOptions(protocol=protocol, keyframe_interval=draw(st.sampled_from([1, 7, 100])),
                         budget=draw(st.one_of(st.none(), st.integers(1, 400)) if protocol == "ccp"
                                     else st.one_of(st.none(), st.integers(1, 1500)) if protocol in VARIANTS
                                     else st.integers(1, 1500)),
                         extra=tuple(sorted(extra.items())))
    return s, options


@settings(max_examples=70)
@given(run_cases())
def test_fast_engine_equals_step_engine_on_small_scenarios(case):
    """R1901, R1902, R1903, R1904, R1905: identical streams on small maps, budget-exhausted runs too."""
    scenario, options = case
    diff = first_difference(get_stream(run_scenario, scenario, options), get_stream(run_scenario_fast, scenario, options))
    assert diff is None, diff


@settings(max_examples=10)
@given(run_cases(min_side=80, max_side=200, max_agents=12, max_objects=40))
def test_fast_engine_equals_step_engine_on_medium_scenarios(case):
    """R1901, R1902, R1903, R1907: identical streams on medium maps (long sweeps, many rounds)."""
    scenario, options = case
    diff = first_difference(get_stream(run_scenario, scenario, options), get_stream(run_scenario_fast, scenario, options))
    assert diff is None, diff


@pytest.mark.parametrize("protocol,agents,objects,seed", [
    ("ccp", 10, 20, 0), ("ccp", 10, 60, 3), ("ccp", 20, 30, 1), ("hcp", 10, 20, 0), ("hcp", 10, 40, 2)])
def test_fast_engine_equals_step_engine_on_paper_map(protocol, agents, objects, seed):
    """R1901, R1907, R1908: identical streams on the paper's 500 x 200 map (R207's default among them)."""
    s = generate_scenario(agents, objects, seed)
    o = RunOptions(protocol=protocol)
    diff = first_difference(get_stream(run_scenario, s, o), get_stream(run_scenario_fast, s, o))
    assert diff is None, diff


def test_summary_without_a_sink_equals_the_recorded_one():
    """R1901: with no sink (events not built) the summary is the same as with one."""
    s = generate_scenario(6, 15, 4, area=Area(120, 80))
    recorded = run_scenario_fast(s, RunOptions(), ListSink()).summary
    assert run_scenario_fast(s, RunOptions()).summary == recorded == run_scenario(s, RunOptions()).summary


def test_fast_engine_skips_quiet_steps():
    """R1901: the fast engine executes far fewer steps than it simulates (it is event-driven)."""
    s = get_default_scenario()
    e = FastEngine(s, RunOptions())
    calls = []
    original = e.sparse_step
    e.sparse_step = lambda due: (calls.append(1), original(due))
    result = e.run()
    assert result.summary["steps"] > 20 * len(calls)


def test_positions_after_k_steps_match_stepping():
    """R1904: the O(1) position after k steps equals k single steps (R102)."""
    for p, t in [((0, 0), (7, 3)), ((5, 9), (5, 0)), ((3, 3), (0, 8)), ((2, 2), (2, 2))]:
        pos = p
        for k in range(12):
            assert get_position_after(p, t, k) == pos
            pos = compute_step_toward(pos, t)


def test_sense_steps_match_stepping_along_the_sweep():
    """R1904, R404: analytic first-sensing steps equal a step-by-step walk of the same sweep."""
    s = generate_scenario(4, 0, 0, area=Area(40, 30), base=(17, 3), sensor_range=2)
    cells = [(x, y) for x in range(0, 40, 3) for y in range(0, 30, 4)]
    for j, path in enumerate(s.sweep_paths):
        got = compute_sense_steps(s.base, path, cells, s.sensor_range)
        first: dict = {}
        pos, step = s.base, 0
        for w in path:
            while True:
                for c in cells:
                    if c not in first and get_distance(pos, c) <= s.sensor_range:
                        first[c] = step
                if pos == w:
                    break
                pos, step = compute_step_toward(pos, w), step + 1
        assert got == [first.get(c, float("inf")) for c in cells]


@pytest.mark.parametrize("scheme", ["none", "priority", "timeout"])
def test_fast_engine_equals_step_engine_on_the_known_hcp_deadlock(scheme):
    """R1908: HCP's known deadlock scenario (R1333): same stream, same verdict, every scheme."""
    from ostlab.spec.scenario import parse_scenario

    s = parse_scenario({
        "format": "ostlab-scenario/1", "area": {"width": 20, "height": 10}, "agents": 2,
        "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                    {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]})
    o = RunOptions(protocol="hcp", keyframe_interval=1, extra=(("deadlock", scheme),))
    diff = first_difference(get_stream(run_scenario, s, o), get_stream(run_scenario_fast, s, o))
    assert diff is None, diff
    if scheme == "none":
        assert run_scenario_fast(s, o).summary["verdict"] == "deadlock"


def test_fast_engine_runs_faulty_runs_natively():
    """R1906, R1913: a run with a fault schedule (chapter 20) runs on the fast engine itself and
    gives the step engine's stream exactly (tests/test_fastfaults.py checks every fault kind)."""
    from ostlab.refimpl.fast.engine import FaultyFastEngine
    from ostlab.spec.faults import parse_fault_schedule

    s = generate_scenario(4, 6, 3, area=Area(40, 20))
    sched = parse_fault_schedule({"format": "ostlab-faults/1",
                                  "drop": [{"kind": "select", "from": 2, "to": 0, "nth": 3}]})
    for o in (RunOptions(faults=sched), RunOptions(protocol="hcp", faults=parse_fault_schedule(
            {"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": 40}]})), RunOptions(extra=(("reliable", True),))):
        assert get_stream(run_scenario_fast, s, o) == get_stream(run_scenario, s, o)
        assert type(run_scenario_fast(s, o).engine) is FaultyFastEngine
    o = RunOptions(faults=sched)
    assert get_stream(run_scenario_fast, s, o) != get_stream(run_scenario_fast, s, RunOptions())


def test_fast_engine_is_registered_and_covers_protocols():
    """R1906: 'fast' is an engine, and every protocol has a fast logic the fast engine runs itself."""
    assert ENGINES["fast"] is run_scenario_fast
    assert set(FAST_LOGICS) == set(PROTOCOLS)
    s = generate_scenario(4, 5, 0, area=Area(30, 20))
    for name in sorted(PROTOCOLS):
        assert is_fast_supported(name)
        assert type(FastEngine(s, RunOptions(protocol=name)).logic) is FAST_LOGICS[name]
    assert not is_fast_supported("no-such-protocol")


# -- negative controls: the comparison catches a fast engine wrong by one step ------------------

class _LateHelper(FastCCPLogic):
    """Wrong on purpose: an agent going to its object wakes one step late."""

    def compute_wake(self, a, now):
        w = super().compute_wake(a, now)
        return w + 1 if a.modules["motion"] == "HELPING" else w


class _StalePositions(FastEngine):
    """Wrong on purpose: keyframes report positions one step stale."""

    def position_at(self, j, step):
        return super().position_at(j, max(step - 1, 0))


def _run_with_logic(logic, protocol="ccp"):
    def run(scenario, options, sink):
        saved = FAST_LOGICS[protocol]
        FAST_LOGICS[protocol] = logic
        try:
            return FastEngine(scenario, options, sink).run()
        finally:
            FAST_LOGICS[protocol] = saved
    return run


def test_negative_control_late_wake_is_caught():
    """R1901: a fast engine that wakes an agent one step late does not pass the comparison."""
    s, o = get_default_scenario(), RunOptions()
    assert first_difference(get_stream(run_scenario, s, o), get_stream(_run_with_logic(_LateHelper), s, o))


class _NoTouch(FastCCPLogic):
    """Wrong on purpose: a join does not make the agents waiting for the object look again."""

    def _touch_waiting(self, key):
        return None


def test_negative_control_R1902_missing_trigger_is_caught():
    """R1902: without running the agents WAITING for an object on a join, the run is caught.

    It is caught either as a different stream or by the fast engine's own consistency check
    (an object moving with fewer carriers than it needs is an InterpreterBug, never silent).
    """
    s, o = get_default_scenario(), RunOptions()
    try:
        wrong = get_stream(_run_with_logic(_NoTouch), s, o)
    except InterpreterBug:
        return
    assert first_difference(get_stream(run_scenario, s, o), wrong)


def test_negative_control_stale_positions_are_caught():
    """R1904: keyframes with positions one step stale do not pass the comparison."""
    s, o = generate_scenario(3, 4, 1, area=Area(30, 20)), RunOptions(keyframe_interval=5)
    wrong = lambda sc, op, sink: _StalePositions(sc, op, sink).run()  # noqa: E731
    assert first_difference(get_stream(run_scenario, s, o), get_stream(wrong, s, o))


class _DeafToHelp(FastHCPLogic):
    """Wrong on purpose: a help request never makes its recipient run (R1908's trigger left out)."""

    def is_woken_by(self, a, kind):  # R1908, R1993: asked per recipient, also of a broadcast filed once
        return super().is_woken_by(a, kind) and kind != "help"


class _NoFollowUp(FastHCPLogic):
    """Wrong on purpose: no follow-up step after a settle firing that leaves a comm row enabled."""

    def is_comm_enabled(self, a):
        return False


class _NoSettleAfterComm(FastEngine):
    """Wrong on purpose: the settle phase skips agents whose comm module fired in the main pass."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.after_motion = frozenset()


def _caught(run_wrong, s, o) -> bool:
    try:
        wrong = get_stream(run_wrong, s, o)
    except InterpreterBug:
        return True
    return first_difference(get_stream(run_scenario, s, o), wrong) is not None


@pytest.mark.parametrize("wrong", [_DeafToHelp, _NoFollowUp])
def test_negative_control_R1908_hcp_triggers_are_caught(wrong):
    """R1908: leaving out the help trigger or the follow-up step is caught on the paper map."""
    s, o = generate_scenario(10, 20, 0), RunOptions(protocol="hcp")
    assert _caught(_run_with_logic(wrong, "hcp"), s, o)


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_negative_control_R1903_settle_candidates_are_caught(protocol):
    """R1903: a settle phase without the agents whose comm module fired is caught."""
    s, o = generate_scenario(10, 20, 0), RunOptions(protocol=protocol)
    assert _caught(lambda sc, op, sink: _NoSettleAfterComm(sc, op, sink).run(), s, o)


# -- the CCP variants' fast logics (R1909-R1912) ------------------------------------------------


@pytest.mark.parametrize("protocol", VARIANTS)
@settings(max_examples=40)
@given(data=st.data())
def test_fast_variants_equal_step_engine_on_small_scenarios(protocol, data):
    """R1909, R1910, R1911, R1912: each variant's fast logic gives the step engine's stream on small maps."""
    scenario, options = data.draw(run_cases(protocols=(protocol,)))
    diff = first_difference(get_stream(run_scenario, scenario, options), get_stream(run_scenario_fast, scenario, options))
    assert diff is None, diff


@pytest.mark.parametrize("protocol", VARIANTS)
@settings(max_examples=4)
@given(data=st.data())
def test_fast_variants_equal_step_engine_on_medium_scenarios(protocol, data):
    """R1909, R1911, R1912: identical streams on medium maps (long sweeps, many rounds and batches)."""
    scenario, options = data.draw(run_cases(min_side=80, max_side=160, max_agents=10, max_objects=30,
                                            protocols=(protocol,)))
    diff = first_difference(get_stream(run_scenario, scenario, options), get_stream(run_scenario_fast, scenario, options))
    assert diff is None, diff


@pytest.mark.parametrize("protocol,agents,objects,seed,extra", [
    ("ccp-coordinator", 10, 60, 0, ()),
    ("ccp-batch", 10, 200, 0, ()),  # the paper's N=10 M=200 (50 batches of the default K=4)
    ("ccp-coordinator", 20, 30, 1, ()),
    ("ccp-batch", 10, 30, 1, (("batch_size", 1),)),
    ("ccp-batch", 10, 30, 2, (("batch_size", 50),)),  # K > M: one batch at S (R1426)
])
def test_fast_variants_equal_step_engine_on_paper_map(protocol, agents, objects, seed, extra):
    """R1909, R1910, R1911, R1912: identical streams on the paper's 500 x 200 map (ccp-batch: N=10 M=200)."""
    s = generate_scenario(agents, objects, seed)
    o = RunOptions(protocol=protocol, extra=extra)
    diff = first_difference(get_stream(run_scenario, s, o), get_stream(run_scenario_fast, s, o))
    assert diff is None, diff


@pytest.mark.parametrize("protocol", VARIANTS)
def test_fast_variants_skip_quiet_steps(protocol):
    """R1906, R1901: the variants run natively: far fewer executed steps than simulated ones."""
    e = FastEngine(get_default_scenario(), RunOptions(protocol=protocol))
    calls = []
    original = e.sparse_step
    e.sparse_step = lambda due: (calls.append(1), original(due))
    result = e.run()
    assert result.summary["verdict"] == "finished"
    assert result.summary["steps"] > 20 * len(calls)


from ostlab.refimpl.fast.variants import FastBatchLogic, FastCoordinatorLogic  # noqa: E402


class _LateDecision(FastCoordinatorLogic):
    """Wrong on purpose: the coordinator wakes one step after its decision step."""

    def compute_wake(self, a, now):
        w = super().compute_wake(a, now)
        m = a.mem
        if a.id == 0 and m["result_at"] is not None and not m["decided"] and w == m["decide_at"]:
            return w + 1
        return w


class _NoResultTimer(FastCoordinatorLogic):
    """Wrong on purpose: an agent other than the coordinator is not due at its result step."""

    def compute_wake(self, a, now):
        if a.id != 0 and a.modules["comm"] == "SELECTING":
            return FastCoordinatorLogic.__mro__[1].compute_wake(self, a, now)  # CCP's wake-ups only
        return super().compute_wake(a, now)


class _WrongResult(FastCoordinatorLogic):
    """Wrong on purpose: the coordinator's result reports a finish one step late."""

    def action_decide_round(self, a):
        send = self.engine.send

        def late(sender, kind, payload, recipients=None):
            return send(sender, kind, dict(payload, finish=payload["finish"] + 1), recipients)
        self.engine.send = late
        try:
            super().action_decide_round(a)
        finally:
            self.engine.send = send


_COORDINATOR_CASE = (generate_scenario(4, 8, 1, area=Area(40, 30)), RunOptions(protocol="ccp-coordinator"))


def test_negative_control_R1909_late_decision_caught():
    """R1909: a coordinator that decides one step after S + (2k+1) x latency is caught."""
    assert _caught(_run_with_logic(_LateDecision, "ccp-coordinator"), *_COORDINATOR_CASE)


def test_negative_control_R1909_R1910_missing_result_timer_caught():
    """R1909, R1910: a ``result`` does not make its recipient run, so without the result timer the run is caught."""
    assert _caught(_run_with_logic(_NoResultTimer, "ccp-coordinator"), *_COORDINATOR_CASE)


def test_R1910_a_result_that_differs_from_the_shared_round_is_a_bug():
    """R1910, R1905: an agent receiving a result unlike its group's round raises InterpreterBug."""
    with pytest.raises(InterpreterBug, match="differs from the shared one"):
        _run_with_logic(_WrongResult, "ccp-coordinator")(*_COORDINATOR_CASE, ListSink())


class _NoOwnAnnouncement(FastBatchLogic):
    """Wrong on purpose: the sender of a ``found`` is not due when its object becomes announced."""

    def action_broadcast_found(self, a):
        super().action_broadcast_found(a)
        a.mem["ripe"].clear()


class _DeafListener(FastBatchLogic):
    """Wrong on purpose: a delivered ``found`` never makes its recipient run."""

    def file_message(self, a, msg):
        enables = super().file_message(a, msg)
        return False if msg.kind == "found" else enables

    def file_broadcast(self, msg, hot):  # R1988: a broadcast found is filed once, for every recipient
        before = set(hot)
        filed = super().file_broadcast(msg, hot)
        if msg.kind == "found":
            hot.intersection_update(before)
        return filed


_BATCH_CASES = [(generate_scenario(1, 6, 3, area=Area(30, 20)), RunOptions(protocol="ccp-batch", extra=(("batch_size", 2),))),
                (generate_scenario(4, 12, 1, area=Area(40, 30)), RunOptions(protocol="ccp-batch", extra=(("batch_size", 1),)))]


def test_negative_control_R1911_missing_own_announcement_caught():
    """R1911: without the sender's wake-up one latency after its ``found``, the run is caught (N=1 and N=4)."""
    for scenario, options in _BATCH_CASES:
        assert _caught(_run_with_logic(_NoOwnAnnouncement, "ccp-batch"), scenario, options)


def test_negative_control_R1912_found_not_waking_listeners_caught():
    """R1912: if a ``found`` does not make a LISTENING recipient run, the run is caught."""
    scenario, options = _BATCH_CASES[1]
    assert _caught(_run_with_logic(_DeafListener, "ccp-batch"), scenario, options)


def test_R1912_each_batch_is_one_shared_group():
    """R1912, R1905: every batch's rounds are computed once for all agents (one group per batch)."""
    s = generate_scenario(6, 20, 5, area=Area(80, 60))
    e = FastEngine(s, RunOptions(protocol="ccp-batch", extra=(("batch_size", 3),)))
    result = e.run()
    batches = result.summary["batches"]
    assert batches >= 2
    assert len(e.coord_groups) == batches
    assert all(a.mem["group"] is e.agents[0].mem["group"] for a in e.agents)
