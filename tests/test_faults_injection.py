"""Chapter 20.1: how the reference injects each fault kind, and what the event stream shows."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import TOPICS, ListSink
from ostlab.spec.faults import parse_fault_schedule
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

F = "ostlab-faults/1"
S = generate_scenario(4, 6, 3, area=Area(40, 20))  # finishes fault-free in 180 steps


def run(s=S, extra=(), **faults):
    sink = ListSink()
    sched = parse_fault_schedule({"format": F, **faults}) if faults else None
    r = run_scenario(s, RunOptions(faults=sched, extra=tuple(sorted(extra))), sink)
    return r, sink


def sent_by_id(sink):
    return {m["id"]: m for m in sink.of("message_sent")}


def copies(sink):
    """(id, recipient) -> list of delivery steps."""
    out: dict = {}
    for d in sink.of("message_delivered"):
        out.setdefault((d["id"], d["to"]), []).append(d["step"])
    return out


def faults_of(sink, kind):
    return [f for f in sink.of("fault") if f["fault"] == kind]


# -- R2003-R2005, R2010: selecting and applying channel faults ----------------------------------
def test_R2003_R2004_drop_by_message_number_drops_only_that_message():
    _, base = run()
    msg = base.of("message_sent")[5]
    r, sink = run(drop=[{"message": msg["id"]}])
    got = copies(sink)
    assert all((msg["id"], t) not in got for t in msg["to"])
    assert [f["to"] for f in faults_of(sink, "drop")] == msg["to"]  # one fault per copy, recipient order
    others = {k: v for k, v in copies(base).items() if k[0] != msg["id"]}
    assert all(k in got for k in others if k[0] < msg["id"])  # earlier traffic untouched


def test_R2004_nth_counts_messages_matching_kind_from_and_to():
    _, base = run()
    selects = [m for m in base.of("message_sent") if m["kind"] == "select" and m["from"] == 2]
    r, sink = run(drop=[{"kind": "select", "from": 2, "to": 0, "nth": 3}])
    drops = faults_of(sink, "drop")
    assert len(drops) == 1 and drops[0]["to"] == 0 and drops[0]["kind"] == "select" and drops[0]["from"] == 2
    mine = [m for m in sink.of("message_sent") if m["kind"] == "select" and m["from"] == 2]
    assert drops[0]["id"] == mine[3]["id"]  # the fourth selection agent 2 sent, counting from 0
    assert len(selects) > 3
    # without nth every matching copy is dropped, and only those
    _, sink2 = run(drop=[{"kind": "found", "to": 1}])
    found_to_1 = [(m["id"], 1) for m in sink2.of("message_sent") if m["kind"] == "found" and 1 in m["to"]]
    assert sorted((f["id"], f["to"]) for f in faults_of(sink2, "drop")) == sorted(found_to_1)
    assert not any(k in copies(sink2) for k in found_to_1)


def test_R2005_R2010_delay_adds_up_and_duplicates_follow_the_delayed_copy():
    _, base = run()
    m = [x for x in base.of("message_sent") if x["kind"] == "found"][0]
    target = m["to"][0]
    r, sink = run(delay=[{"message": m["id"], "to": target, "by": 2}, {"message": m["id"], "to": target, "by": 3}],
                  duplicate=[{"message": m["id"], "to": target, "copies": 2, "after": 4}])
    due = m["deliver_at"] + 5
    assert copies(sink)[(m["id"], target)] == [due, due + 4, due + 4]
    extra = [d for d in sink.of("message_delivered") if d["id"] == m["id"] and d["to"] == target]
    assert [d.get("copy", 0) for d in extra] == [0, 1, 2]
    assert [f["by"] for f in faults_of(sink, "delay")] == [5]
    assert [f["copies"] for f in faults_of(sink, "duplicate")] == [2]
    # drop wins over delay and duplicate
    _, sink2 = run(drop=[{"message": m["id"]}], delay=[{"message": m["id"], "by": 1}],
                   duplicate=[{"message": m["id"]}])
    assert not faults_of(sink2, "delay") and not faults_of(sink2, "duplicate")
    assert all((m["id"], t) not in copies(sink2) for t in m["to"])


def test_R2006_R2013_reorder_reverses_one_recipients_copies_of_one_step():
    _, base = run()
    per_step: dict = {}
    for d in base.of("message_delivered"):
        per_step.setdefault((d["step"], d["to"]), []).append(d["id"])
    (step, to), ids = next((k, v) for k, v in sorted(per_step.items()) if len(v) >= 3)
    _, sink = run(reorder=[{"step": step, "to": to}])
    got = [d["id"] for d in sink.of("message_delivered") if d["step"] == step and d["to"] == to]
    assert got == ids[::-1]
    assert faults_of(sink, "reorder") == [{"step": step, "fault": "reorder", "to": to, "ids": ids[::-1]}]
    for (st, r), v in per_step.items():  # everything else in number order (R2013)
        if (st, r) != (step, to):
            assert [d["id"] for d in sink.of("message_delivered") if d["step"] == st and d["to"] == r] == v


# -- R2007, R2014: crashes ----------------------------------------------------------------------
def _events_of_agent(sink, j, since):
    out = []
    for topic, step, rec in sink.events:
        if step < since:
            continue
        if topic == "fsa" and rec["agent"] == j:
            out.append((topic, rec))
        if topic == "message_sent" and rec["from"] == j:
            out.append((topic, rec))
        if topic == "message_delivered" and rec["to"] == j:
            out.append((topic, rec))
    return out


def test_R2007_a_crashed_agent_does_nothing_and_receives_nothing():
    _, base = run()
    t = 60
    r, sink = run(crash=[{"agent": 1, "step": t}])
    assert _events_of_agent(sink, 1, t) == []
    # what it sent before the crash is still delivered
    before = [m for m in sink.of("message_sent") if m["from"] == 1 and m["step"] < t]
    assert before and all((m["id"], to) in copies(sink) for m in before for to in m["to"])
    assert faults_of(sink, "crash") == [{"step": t, "fault": "crash", "agent": 1, "state": "SEARCHING"}]
    # its position never changes again (keyframes)
    pos = {tuple(a["position"]) for k in sink.of("keyframe") if k["step"] > t for a in k["agents"] if a["id"] == 1}
    assert len(pos) <= 1


def _first_cooperative_pickup(sink):
    return next(o for o in sink.of("object") if o["event"] == "pickup" and len(o["agents"]) >= 2)


def test_R2014_a_crashed_waiting_agent_no_longer_counts():
    _, base = run()
    pick = _first_cooperative_pickup(base)
    waits = [f for f in base.of("fsa") if f["module"] == "motion" and f["to"] == "WAITING"
             and f["agent"] in pick["agents"] and f["step"] < pick["step"]]
    early = waits[0]  # an agent that waited before the object was lifted
    r, sink = run(crash=[{"agent": early["agent"], "step": early["step"] + 1}])
    assert not [o for o in sink.of("object") if o["event"] == "pickup" and o["object"] == pick["object"]]
    assert r.summary["verdict"] in ("deadlock", "stranded")
    assert r.summary["detail"]["crashed"] == [early["agent"]]


def test_R2014_a_crashed_carrier_drops_the_object_and_the_others_stand_still():
    _, base = run()
    pick = _first_cooperative_pickup(base)
    victim, other = pick["agents"][0], pick["agents"][1]
    r, sink = run(crash=[{"agent": victim, "step": pick["step"] + 2}], extra=())
    assert r.summary["detail"]["dropped"] == [pick["object"]]
    assert pick["object"] in r.summary["detail"].get("undelivered", [pick["object"]])
    assert not [o for o in sink.of("object") if o["event"] == "delivered" and o["object"] == pick["object"]]
    frames = [k for k in sink.of("keyframe") if k["step"] > pick["step"] + 3]
    pos = {tuple(a["position"]) for k in frames for a in k["agents"] if a["id"] == other}
    assert len(pos) <= 1
    assert r.summary["verdict"] == "deadlock"  # the holder waits for ever: detected, not the budget
    assert r.summary["steps"] < r.summary["budget"] // 2


# -- R2008: sensor misses -----------------------------------------------------------------------
def test_R2008_a_missed_object_is_never_found():
    owners = [next(j for j, a in enumerate(S.subareas) if a.contains(o.location)) for o in S.objects]
    r, sink = run(miss=[{"agent": owners[2], "object": 2}])
    assert not [o for o in sink.of("object") if o["object"] == 2 and o["event"] == "found"]
    assert len(faults_of(sink, "miss")) == 1 and faults_of(sink, "miss")[0]["object"] == 2
    assert r.summary["verdict"] == "stranded" and r.summary["detail"]["undelivered"] == [2]
    assert r.summary["detail"]["missed"] == [2]


# -- R2011: the random draws, re-derived independently --------------------------------------------
def test_R2011_random_faults_follow_the_documented_draws():
    rates = {"seed": 7, "loss": 0.2, "duplicate": 0.3, "delay_max": 2, "reorder": 0.5}
    r, sink = run(random=rates)
    rng = np.random.Generator(np.random.PCG64(rates["seed"]))
    expect = {"drop": [], "delay": [], "duplicate": [], "reorder": []}
    due: dict = {}  # step -> recipient -> count of due copies
    sends: dict = {}
    for m in sink.of("message_sent"):
        sends.setdefault(m["step"], []).append(m)
    last = max(list(sends) + [0]) + 10
    for step in range(last + 1):
        for to in sorted(due.get(step, {})):
            if due[step][to] >= 2 and rng.random() < rates["reorder"]:
                expect["reorder"].append((step, to))
        for m in sends.get(step, []):
            for to in sorted(m["to"]):
                u, v = rng.random(), rng.random()
                d = int(rng.integers(0, rates["delay_max"], endpoint=True))
                if u < rates["loss"]:
                    expect["drop"].append((step, m["id"], to))
                    continue
                if d:
                    expect["delay"].append((step, m["id"], to))
                n = 1 + (v < rates["duplicate"])
                if n == 2:
                    expect["duplicate"].append((step, m["id"], to))
                slot = due.setdefault(m["deliver_at"] + d, {})
                slot[to] = slot.get(to, 0) + n
    got = {k: [] for k in expect}
    for f in sink.of("fault"):
        if f["fault"] == "reorder":
            got["reorder"].append((f["step"], f["to"]))
        else:
            got[f["fault"]].append((f["step"], f["id"], f["to"]))
    assert got == expect
    assert sum(len(v) for v in got.values()) > 10  # the run did exercise every kind


def test_R2011_random_faults_are_deterministic_per_seed():
    rates = {"loss": 0.2, "duplicate": 0.2, "delay_max": 3, "reorder": 0.3}
    a = run(random={"seed": 5, **rates})[1].events
    b = run(random={"seed": 5, **rates})[1].events
    c = run(random={"seed": 6, **rates})[1].events
    assert json.dumps(a) == json.dumps(b) != json.dumps(c)


def test_R2011_kinds_restricts_random_faults():
    _, sink = run(random={"seed": 5, "loss": 0.5, "kinds": ["select"]})
    assert faults_of(sink, "drop") and {f["kind"] for f in sink.of("fault")} == {"select"}


# -- R2015: the fault topic ---------------------------------------------------------------------
def test_R2015_fault_records_match_their_schema_and_follow_their_send():
    schema = json.loads((Path(__file__).resolve().parent.parent / "spec" / "schemas" / "fault.json").read_text())
    assert "fault" in TOPICS
    r, sink = run(random={"seed": 2, "loss": 0.2, "duplicate": 0.2, "delay_max": 2, "reorder": 0.5},
                  crash=[{"agent": 3, "step": 100}], extra=(("recover", True),))
    kinds = set()
    last_sent = None
    for topic, step, rec in sink.events:
        if topic == "message_sent":
            last_sent = rec
        if topic == "fault":
            jsonschema.validate(rec, schema)
            assert rec["step"] == step
            kinds.add(rec["fault"])
            if rec["fault"] in ("drop", "delay", "duplicate"):
                assert last_sent["id"] == rec["id"] and rec["to"] in last_sent["to"]
    assert {"drop", "delay", "duplicate", "reorder", "crash", "suspect"} <= kinds


# -- R2016: every faulty run ends, with the cause named --------------------------------------------
def test_R2016_a_lost_search_end_is_a_deadlock_found_quickly():
    r, sink = run(drop=[{"kind": "search_done", "from": 0, "to": 2}])
    assert r.summary["verdict"] == "deadlock"
    assert 2 in [w["agent"] for w in r.summary["detail"]["waiting"]]
    assert r.summary["steps"] < r.summary["budget"] // 4


def test_R2016_crashed_agents_do_not_keep_a_run_going():
    # everyone but agent 0 crashes at once: agent 0 never hears from them
    r, _ = run(crash=[{"agent": j, "step": 3} for j in (1, 2, 3)], extra=(("recover", True),))
    assert r.summary["verdict"] == "stranded" and r.summary["detail"]["crashed"] == [1, 2, 3]
    r, _ = run(crash=[{"agent": j, "step": 3} for j in range(4)])
    assert r.summary["verdict"] == "stranded" and r.summary["steps"] == 4


# -- R2020-R2022: the reliable layer's mechanics ------------------------------------------------
def test_R2020_sequence_numbers_per_link_and_acks_for_every_copy():
    r, sink = run(extra=(("reliable", True),), duplicate=[{"kind": "found", "to": 1}])
    sent = sink.of("message_sent")
    nxt: dict = {}
    for m in sent:
        if m["kind"] in ("ack", "alive"):
            assert "seq" not in m  # not sequenced
            continue
        assert len(m["seq"]) == len(m["to"])
        for to, seq in zip(m["to"], m["seq"]):
            assert seq == nxt.get((m["from"], to), 0)  # 0, 1, 2, ... per link
            nxt[(m["from"], to)] = seq + 1
    data_deliveries = [d for d in sink.of("message_delivered") if d["kind"] != "ack"]
    acks = [m for m in sent if m["kind"] == "ack"]
    assert len(acks) == len(data_deliveries)  # every copy, duplicates included, is acknowledged
    assert r.summary["faults"]["reliable"]["discarded"] == len(faults_of(sink, "duplicate"))
    assert r.summary["verdict"] == "finished"


def test_R2021_an_unacknowledged_copy_is_sent_again_every_rto():
    rto = 2 * S.latency + 1
    sel = {"kind": "select", "from": 0, "to": 1}

    def to1(sink):
        return [m for m in sink.of("message_sent") if m["kind"] == "select" and m["from"] == 0 and 1 in m["to"]]

    # the first selection from 0 to 1 is lost: it is sent again RTO steps later
    r, sink = run(extra=(("reliable", True),), drop=[{**sel, "nth": 0}])
    first = to1(sink)[0]
    k, again = next((k, m) for k, m in enumerate(to1(sink)) if m.get("retransmit"))
    assert again["step"] == first["step"] + rto and again["to"] == [1] and again["payload"] == first["payload"]
    assert again["seq"] == [first["seq"][first["to"].index(1)]] and again["id"] > first["id"]
    assert r.summary["faults"]["reliable"]["retransmissions"] == 1 and r.summary["verdict"] == "finished"
    # and when the retransmission is lost too, again RTO steps after it
    r, sink = run(extra=(("reliable", True),), drop=[{**sel, "nth": 0}, {**sel, "nth": k}])
    resent = [m for m in to1(sink) if m.get("retransmit")]
    assert [m["step"] for m in resent] == [first["step"] + rto, first["step"] + 2 * rto]
    assert r.summary["faults"]["reliable"]["retransmissions"] == 2 and r.summary["verdict"] == "finished"


def test_R2022_duplicates_discarded_and_order_repaired_before_the_protocol_sees_them(monkeypatch):
    from ostlab.refimpl.ccp import CCPLogic

    lat = 3  # RTO = 7: a copy overtaken within 7 steps is repaired by holding the later one back
    pair = None
    for seed in range(40):
        s = generate_scenario(4, 8, seed, area=Area(40, 20), latency=lat)
        _, base = run(s)
        founds = [m for m in base.of("message_sent") if m["kind"] == "found"]
        for j in range(4):
            mine = [m for m in founds if m["from"] == j]
            if len(mine) >= 2 and 0 < mine[1]["step"] - mine[0]["step"] <= 2 * lat + 1:
                pair = (s, j, mine[0], mine[1])
                break
        if pair:
            break
    s, j, m0, m1 = pair
    to = m0["to"][0]
    handed: list = []
    real = CCPLogic.begin_step

    def spy(self, a):
        handed.extend(msg.seq for msg in a.inbox if a.id == to and msg.sender == j and msg.kind == "found")
        return real(self, a)

    monkeypatch.setattr(CCPLogic, "begin_step", spy)
    sel = {"kind": "found", "from": j, "to": to}
    gap = m1["step"] - m0["step"]
    r, sink = run(s, extra=(("reliable", True),), delay=[{**sel, "nth": 0, "by": gap + 1}],
                  duplicate=[{**sel, "nth": 1, "copies": 2}])
    assert handed[:2] == [0, 1] and len(handed) == len(set(handed))  # in sequence order, each once
    order = [d["id"] for d in sink.of("message_delivered") if d["to"] == to and d["from"] == j and d["kind"] == "found"]
    ids = [m["id"] for m in sink.of("message_sent") if m["kind"] == "found" and m["from"] == j and to in m["to"]]
    assert order[0] == ids[1]  # ... although the later one arrived first
    assert r.summary["faults"]["reliable"]["discarded"] >= 2 and r.summary["verdict"] == "finished"
    # a round waits for a late selection instead of closing without it
    sel = next(m for m in base.of("message_sent") if m["kind"] == "select" and m["from"] == 0)
    monkeypatch.setattr(CCPLogic, "begin_step", real)
    _, base = run()
    sel = next(m for m in base.of("message_sent") if m["kind"] == "select" and m["from"] == 0)
    r2, sink2 = run(extra=(("reliable", True),), delay=[{"kind": "select", "from": 0, "to": 1, "nth": 0, "by": 2}])
    closes = [d["step"] for d in sink2.of("decision") if d["agent"] == 1 and d["round"] == sel["payload"]["round"]]
    assert closes == [sel["deliver_at"] + 2]  # two steps after the clock would have closed it
    assert [x["schedule"] for x in sink2.of("schedule")] == [x["schedule"] for x in base.of("schedule")]


def test_R2001_the_fast_engine_runs_faulty_runs_on_the_step_engine():
    from ostlab.refimpl.fast.engine import run_scenario_fast

    sched = parse_fault_schedule({"format": F, "crash": [{"agent": 1, "step": 120}], "duplicate": [{"kind": "found"}]})
    for extra in ((), (("recover", True),), (("reliable", True),)):
        a, b = ListSink(), ListSink()
        ra = run_scenario(S, RunOptions(faults=sched, extra=extra), a)
        rb = run_scenario_fast(S, RunOptions(faults=sched, extra=extra), b)
        assert ra.summary == rb.summary and a.events == b.events


def test_R2021_retransmission_to_or_from_a_crashed_agent_stops():
    """R2021's last sentence: copies to (or from) an agent that crashed before acknowledging them
    stay unacknowledged and are never sent again; a live link still retransmits (the control)."""
    rel = (("reliable", True),)
    _, base = run(extra=rel)
    first = next(m for m in base.of("message_sent") if m["kind"] != "ack" and 1 in m["to"])  # 2 -> 0, 1, 3
    sender = first["from"]
    for crashed in (1, sender):  # the recipient, then the sender, crashes while the copy is in flight
        r, sink = run(extra=rel, crash=[{"agent": crashed, "step": first["step"] + S.latency}])
        again = [m for m in sink.of("message_sent") if m.get("retransmit")]
        assert not any(m["from"] == crashed or crashed in m["to"] for m in again), crashed
        assert r.summary["faults"]["reliable"]["unacked"] >= 1, crashed
        assert r.summary["faults"]["reliable"]["retransmissions"] == len(again)
    # control: the same copy lost on a live link is sent again
    r, sink = run(extra=rel, drop=[{"kind": first["kind"], "from": sender, "to": 1, "nth": 0}])
    assert any(m.get("retransmit") and m["to"] == [1] for m in sink.of("message_sent"))


def test_R2004_a_selector_field_that_differs_selects_nothing():
    """R2004: every field of a selector must match; each mismatch alone answers False (a bool)."""
    from ostlab.spec.faults import MessageSelector, is_selected

    args = dict(msg_id=4, kind="found", sender=2, recipient=1, rank=0)
    assert is_selected(MessageSelector(), **args) is True
    for sel in (MessageSelector(message=5), MessageSelector(kind="select"), MessageSelector(sender=0),
                MessageSelector(recipient=3), MessageSelector(kind="found", nth=1)):
        assert is_selected(sel, **args) is False, sel
    assert is_selected(MessageSelector(message=4, kind="found", sender=2, recipient=1, nth=0), **args) is True


def test_R1107_R2017_a_faulty_summary_counts_every_delivered_copy():
    """``messages.delivered`` counts each copy delivered, duplicates and retransmissions included."""
    for extra, faults in (((), {"duplicate": [{"kind": "found"}]}), ((("reliable", True),), {"drop": [{"kind": "found", "nth": 0}]})):
        r, sink = run(extra=extra, **faults)
        m = r.summary["messages"]
        assert m["delivered"] == len(sink.of("message_delivered")) and m["sent"] == len(sink.of("message_sent"))
    r, sink = run(duplicate=[{"kind": "found"}])
    _, base = run()
    assert r.summary["messages"]["delivered"] > len(base.of("message_delivered"))
