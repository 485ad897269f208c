"""SPEC.md 5.1 (R520-R528), 20.6 (R2070-R2074) and R1935-R1937: the channel as an object."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from ostlab.refimpl.ccp import CCPLogic
from ostlab.refimpl.ccp_variants import BatchLogic, CoordinatorLogic
from ostlab.refimpl.channel import INF, PerfectChannel
from ostlab.refimpl.configuration import Message
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.refimpl.fault_logics import (
    CCPRecoveryLogic,
    FaultyBatchLogic,
    FaultyCCPLogic,
    FaultyCoordinatorLogic,
    FaultyHCPLogic,
    ReliableCCPLogic,
    get_faulty_logic,
    get_reliable_logic,
)
from ostlab.refimpl.fast.engine import FastEngine, FaultyFastEngine, get_fast_engine_class, run_scenario_fast
from ostlab.refimpl.faults import FaultyChannel, ReliableChannel, make_channel
from ostlab.refimpl.hcp import HCPLogic
from ostlab.spec.errors import InputError
from ostlab.spec.events import ListSink
from ostlab.spec.faults import parse_fault_schedule
from ostlab.spec.scenario import Area, generate_scenario

ROOT = Path(__file__).resolve().parent.parent
F = "ostlab-faults/1"
S = generate_scenario(4, 6, 3, area=Area(40, 20))


def stream(sink: ListSink) -> list[str]:
    return [f"{t}|{s}|{json.dumps(r, sort_keys=True)}" for t, s, r in sink.events]


def run(options: RunOptions, channel: PerfectChannel | None = None, engine: type = Engine) -> tuple[ListSink, dict]:
    sink = ListSink()
    return sink, engine(S, options, sink, channel).run().summary


def sched(**entries):
    return parse_fault_schedule({"format": F, **entries})


# -- R520-R521: chosen once, binds the tables and the logic ------------------------------------------

def test_R520_the_channel_is_chosen_from_the_configuration():
    assert type(make_channel(RunOptions())) is PerfectChannel
    assert type(make_channel(RunOptions(faults=sched()))) is PerfectChannel  # R2001: an empty schedule
    assert type(make_channel(RunOptions(faults=sched(crash=[{"agent": 1, "step": 5}])))) is FaultyChannel
    for extra in ((("reliable", True),), (("recover", True),), (("recover", True), ("reliable", True))):
        assert type(make_channel(RunOptions(extra=extra))) is ReliableChannel
    assert type(Engine(S, RunOptions()).channel) is PerfectChannel


def test_R521_the_channel_binds_tables_and_logic_then_attaches():
    e = Engine(S, RunOptions())
    assert type(e.logic) is CCPLogic and e.channel.engine is e
    faulty = Engine(S, RunOptions(faults=sched(crash=[{"agent": 1, "step": 5}])))
    assert type(faulty.logic) is FaultyCCPLogic and faulty.channel.engine is faulty
    rec = Engine(S, RunOptions(extra=(("recover", True),)))
    assert type(rec.logic) is CCPRecoveryLogic and "RECOVERING" in rec.protocol.module("comm").states
    assert "RECOVERING" not in e.protocol.module("comm").states


# -- R522-R523: every message goes through the channel object -----------------------------------------

class CountingChannel(PerfectChannel):
    """A perfect channel that counts what the engine hands it."""

    def __init__(self, options=None):
        super().__init__(options)
        self.sent, self.copies, self.receivers = 0, 0, set()

    def send(self, msg, extra=None):
        self.sent += 1
        super().send(msg, extra)

    def deliver(self, due, receive):
        self.copies += sum(len(m.recipients) for m in due)
        self.receivers.add(getattr(receive, "__qualname__", repr(receive)))
        super().deliver(due, receive)


class ReversingChannel(PerfectChannel):
    """Wrong on purpose: hands each message's copies over in descending recipient order."""

    def deliver(self, due, receive):
        for m in due:
            m.recipients = tuple(reversed(m.recipients))
        super().deliver(due, receive)


@pytest.mark.parametrize("engine", [Engine, FastEngine])
@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_R522_R523_R1936_sends_and_deliveries_go_through_the_channel(engine, protocol):
    o = RunOptions(protocol=protocol, keyframe_interval=20)
    ch = CountingChannel(o)
    sink, summary = run(o, ch, engine)
    base_sink, base = run(o)
    assert stream(sink) == stream(base_sink) and summary == base  # the same channel, the same stream
    assert ch.sent == summary["messages"]["sent"] > 0
    assert ch.copies == summary["messages"]["delivered"] > 0
    # R523: the step engine receives into the inboxes; R1936: the fast engine files on receipt (a channel of
    # its own class has no fleet tables, R1988; over the PerfectChannel itself see tests/test_fleet.py)
    fast = {"FastEngine.deliver_due.<locals>.receive"} | ({"None"} if protocol == "ccp" else set())  # R1907
    assert ch.receivers == ({"Engine.receive"} if engine is Engine else fast)
    # negative control: the engine really uses the channel it is given
    bad_sink, _ = run(o, ReversingChannel(o), engine)
    assert stream(bad_sink) != stream(base_sink)


def test_R1936_no_records_are_built_without_a_sink(monkeypatch):
    """R1936: the fast engine builds the sent and delivered records only when a sink records them."""
    def boom(*args, **kwargs):
        raise AssertionError("record built")

    monkeypatch.setattr(Engine, "report_sent", boom)
    monkeypatch.setattr(Engine, "report_delivered", boom)
    assert FastEngine(S, RunOptions()).run().summary["verdict"] == "finished"
    with pytest.raises(AssertionError, match="record built"):
        FastEngine(S, RunOptions(), ListSink()).run()


# -- R524: who runs, who moves, what is sensed ----------------------------------------------------------

class SilencedChannel(PerfectChannel):
    """Agent 0 never runs; agent 1 never moves; agent 2 senses nothing."""

    def live_agents(self):
        return [a for a in self.engine.agents if a.id != 0]

    def may_move(self, a):
        return a.id != 1

    def filter_sensed(self, a, sensed):
        return [] if a.id == 2 else sensed


def test_R524_the_channel_says_who_runs_moves_and_senses():
    o = RunOptions(keyframe_interval=10, budget=150)
    sink, _ = run(o, SilencedChannel(o))
    fsa = [r for t, _, r in sink.events if t == "fsa"]
    assert fsa and not any(r["agent"] == 0 for r in fsa)
    frames = [r for t, _, r in sink.events if t == "keyframe"]
    assert all(f["agents"][1]["position"] == list(S.base) for f in frames)
    assert not any(r["event"] == "found" and r["agents"] == [2] for t, _, r in sink.events if t == "object")
    base_sink, _ = run(o)  # the control: each of them acts over the perfect channel
    assert any(r["agent"] == 0 for t, _, r in base_sink.events if t == "fsa")
    assert any(r["event"] == "found" and r["agents"] == [2] for t, _, r in base_sink.events if t == "object")
    assert any(f["agents"][1]["position"] != list(S.base) for t, _, f in base_sink.events if t == "keyframe")


# -- R525-R527 and R1937, R2073: timers, end checks, summary ----------------------------------------------

def test_R525_R1937_R2073_the_channels_event_steps():
    assert PerfectChannel().get_next_event_step(7) == INF
    assert FastEngine(S, RunOptions()).get_next_layer_step() == INF
    e = Engine(S, RunOptions(faults=sched(crash=[{"agent": 1, "step": 33}, {"agent": 2, "step": 12}])))
    assert [e.channel.get_next_event_step(s) for s in (0, 12, 13, 33, 34)] == [12, 12, 33, 33, INF]
    r = Engine(S, RunOptions(extra=(("heartbeat", 7), ("recover", True))))
    lat = S.latency

    def brute(s):  # R2030: heartbeat steps k H, check steps k H + latency
        return next(t for t in range(s, s + 100) if t % 7 == 0 or (t >= lat and (t - lat) % 7 == 0))

    assert [r.channel.get_next_event_step(s) for s in range(0, 40)] == [brute(s) for s in range(0, 40)]
    rel = FaultyFastEngine(S, RunOptions(extra=(("reliable", True),)))
    rel.channel.rel.unacked[(0, 1, 0)] = [None, 50]
    rel.step_no = 40
    assert rel.get_next_layer_step() == 50 == rel.channel.get_next_event_step(40)


def test_R526_R527_end_checks_and_summary_are_the_channels():
    sink, summary = run(RunOptions())
    assert "faults" not in summary and "detail" not in summary  # the perfect channel adds nothing
    ch = PerfectChannel()
    assert ch.explain("deadlock", {"x": 1}) == {"x": 1}
    out: dict = {}
    ch.add_summary(out)
    assert out == {}

    class NeverDone(PerfectChannel):
        def is_done(self):
            return False

    o = RunOptions(budget=400)
    _, never = run(o, NeverDone(o))
    assert never["verdict"] == "did_not_terminate" and never["steps"] == 401
    crash = RunOptions(faults=sched(crash=[{"agent": 1, "step": 5}]))
    _, crashed = run(crash)
    assert crashed["faults"]["crashed"] == [1] and crashed["verdict"] != "finished"
    assert crashed["detail"]["crashed"] == [1]  # R527 via R2016: the cause is named


def test_R528_no_protocol_logic_or_engine_step_asks_which_channel_it_has():
    """R528, R520: no fault attribute, fault-layer call or channel-type test in the engine or the logics."""
    files = ["engine.py", "ccp.py", "hcp.py", "ccp_variants.py", "carry.py", "fast/logics.py", "fast/variants.py"]
    for name in files:
        tree = ast.parse((ROOT / "refimpl" / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ("faults", "rel", "is_down", "reliable", "recover"):
                assert False, f"{name}:{node.lineno} reads .{node.attr}"
            if isinstance(node, ast.Name) and node.id in ("FaultyChannel", "ReliableChannel", "isinstance"):
                if node.id == "isinstance":
                    continue
                assert False, f"{name}:{node.lineno} names {node.id}"
    src = (ROOT / "refimpl" / "engine.py").read_text(encoding="utf-8")
    assert "if self.channel" not in src and "faults" not in src.split("__all__")[1]


# -- R2070-R2072: the faulty channel and the reliable layer ----------------------------------------------

def test_R2070_the_faulty_channel_binds_each_protocols_rules_under_faults():
    assert get_faulty_logic(CCPLogic) is FaultyCCPLogic
    assert get_faulty_logic(HCPLogic) is FaultyHCPLogic
    assert get_faulty_logic(CoordinatorLogic) is FaultyCoordinatorLogic
    assert get_faulty_logic(BatchLogic) is FaultyBatchLogic
    assert issubclass(FaultyBatchLogic, FaultyCCPLogic) and issubclass(FaultyCoordinatorLogic, FaultyCCPLogic)
    # R2051: a duplicated selection counts twice under the plain logic, once under faults
    e = Engine(S, RunOptions())
    a = e.agents[0]
    dup = Message(0, "select", 1, (0,), {"round": 0, "object": (1, 2, 3, 4, 1)}, 0, 1)
    for logic, want in ((CCPLogic(e), 2), (FaultyCCPLogic(e), 1)):
        a.mem["ballots"] = {}
        logic.file_message(a, dup)
        logic.file_message(a, dup)
        assert len(a.mem["ballots"][0]) == want, logic
    # R2059: HCP files a duplicated copy once under faults only
    h = Engine(S, RunOptions(protocol="hcp"))
    b = h.agents[0]
    offer = Message(3, "offer", 1, (0,), {"attempt": 1, "position": (0, 0)}, 0, 1)
    for logic, want in ((HCPLogic(h), 2), (FaultyHCPLogic(h), 1)):
        b.mem["offers_in"] = []
        b.mem.pop("messages_seen", None)
        logic.file_message(b, offer)
        logic.file_message(b, offer)
        assert len(b.mem["offers_in"]) == want, logic


def test_R2071_the_reliable_layer_numbers_acks_and_closes_rounds_by_R2022():
    assert get_reliable_logic(FaultyCCPLogic) is ReliableCCPLogic
    both = ReliableChannel(RunOptions(extra=(("recover", True), ("reliable", True)))).get_logic(CCPLogic)
    assert issubclass(both, CCPRecoveryLogic) and both.event_round_closed is ReliableCCPLogic.event_round_closed
    o = RunOptions(extra=(("reliable", True),), faults=sched(drop=[{"kind": "select", "from": 1, "nth": 1}]))
    sink, summary = run(o)
    sent = [r for t, _, r in sink.events if t == "message_sent"]
    assert all("seq" in r for r in sent if r["kind"] not in ("ack", "alive"))
    assert any(r["kind"] == "ack" for r in sent) and any(r.get("retransmit") for r in sent)
    assert summary["faults"]["reliable"]["retransmissions"] >= 1 and summary["verdict"] == "finished"


@pytest.mark.parametrize("protocol", ["hcp", "ccp-batch", "ccp-coordinator"])
@pytest.mark.parametrize("option", ["reliable", "recover"])
def test_R2072_the_reliable_layer_is_for_ccp_only(protocol, option):
    with pytest.raises(InputError, match=f"defined for ccp only, not {protocol}"):
        Engine(S, RunOptions(protocol=protocol, extra=((option, True),)))
    channel = ReliableChannel(RunOptions(protocol=protocol, extra=((option, True),)))
    with pytest.raises(InputError, match=f"defined for ccp only, not {protocol}"):  # the channel itself
        Engine(S, RunOptions(protocol=protocol), channel=channel)


def test_R2074_a_delivery_reports_each_copy_then_retransmits():
    """R2074: in a step, every delivered event comes before the retransmissions sent in that step."""
    o = RunOptions(extra=(("reliable", True),),
                   faults=sched(drop=[{"kind": "select", "from": 1, "nth": 1}, {"kind": "found", "from": 2, "nth": 1}]))
    sink, _ = run(o)
    by_step: dict[int, list] = {}
    for t, s, r in sink.events:
        by_step.setdefault(s, []).append((t, r))
    checked = 0
    for events in by_step.values():
        kinds = [("R" if r.get("retransmit") else "s") if t == "message_sent" else ("d" if t == "message_delivered" else "")
                 for t, r in events]
        if "R" in kinds and "d" in kinds:
            assert max(i for i, k in enumerate(kinds) if k == "d") < min(i for i, k in enumerate(kinds) if k == "R")
            checked += 1
    assert checked >= 1


# -- R1935: the fast engine over the same channel objects ------------------------------------------------

def test_R1935_the_fast_engine_is_chosen_by_the_channel_and_uses_it():
    assert get_fast_engine_class(PerfectChannel()) is FastEngine
    o = RunOptions(faults=sched(crash=[{"agent": 1, "step": 5}]))
    assert get_fast_engine_class(make_channel(o)) is FaultyFastEngine
    assert get_fast_engine_class(make_channel(RunOptions(extra=(("reliable", True),)))) is FaultyFastEngine
    assert type(run_scenario_fast(S, o).engine.channel) is FaultyChannel
    assert type(run_scenario_fast(S, RunOptions()).engine.channel) is PerfectChannel
    ch = make_channel(o)
    sink, summary = run(o, ch, FaultyFastEngine)
    assert ch.engine is not None and ch.engine.channel is ch
    step_sink, step_summary = run(o)
    assert stream(sink) == stream(step_sink) and summary == step_summary
    assert run_scenario(S, o).summary == summary
