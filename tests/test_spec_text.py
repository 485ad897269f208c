"""The spec's text resolves what an outside implementer could not tell (issue 13, items 1-8).

Each test checks the reference against the rule's wording and the spec vector that pins it for
other implementations: R005 (integers on the wire text), R404/R1109 (several objects in one step),
R501/R1110 (N = 1), R606 (c)/R1823 (the settle phase), R1102 (motion targets), R1106 (keyframe
fields, the waypoint at step 0), R1107/R1111-R1113 (the summary), TRACE.md R1205 (the run
configuration).
"""

from __future__ import annotations

import json

import pytest

from ostlab.harness.run_level import compute_events_digest
from ostlab.harness.vectors import _spec_negative_vectors, _spec_run_cases, _spec_run_vectors
from ostlab.refimpl import engine as engine_module
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import generate_scenario, parse_scenario
from ostlab.spec.world import Area


@pytest.fixture(scope="module")
def spec_runs():
    """name -> (vector, events of its reference run)."""
    vectors, _ = _spec_run_vectors()
    out = {}
    for (name, _, _, protocol, scen, kf), v in zip(_spec_run_cases(), vectors):
        sink = ListSink()
        run_scenario(parse_scenario(scen), RunOptions(protocol=protocol, keyframe_interval=kf), sink)
        out[name] = (v, sink.events)
    return out


def _digest(events):
    return compute_events_digest([(t, s, r) for t, s, r in events])


def test_R1814_spec_vectors_digest_is_the_reference_runs(spec_runs):
    for name, (v, events) in spec_runs.items():
        assert v["expect"]["digest"] == _digest(events), name


# -- R005 -----------------------------------------------------------------------------------------------------
def test_R005_whole_floats_are_refused_on_the_wire_text():
    from ostlab.harness.serve import Server

    server = Server()
    server.handle({"id": 0, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule", "run"]})
    for v in _spec_negative_vectors("schedule") + _spec_negative_vectors("run"):
        text = json.dumps(v["request"])
        assert ".0" in text  # the vector's wire text has the fraction
        reply = server.handle({"id": 1, **json.loads(text)})
        assert reply["type"] == "error" and reply["code"] == v["expect"]["error"], v["id"]


def test_R005_negative_control_the_same_requests_with_integer_tokens_are_accepted(tmp_path):
    from ostlab.harness.serve import Server

    server = Server()
    server.handle({"id": 0, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule", "run"]})
    v = _spec_negative_vectors("schedule")[0]
    text = json.dumps(v["request"]).replace(".0", "")
    assert server.handle({"id": 1, **json.loads(text)})["type"] == "schedule_ok"


# -- R404, R1109 ----------------------------------------------------------------------------------------------
def test_R1109_R404_two_objects_in_one_step_are_one_firing_each(spec_runs):
    _, events = spec_runs["two-found-in-one-step"]
    step1 = [(t, r) for t, s, r in events if s == 1 and r.get("agent", r.get("from")) in (0, None)]
    found = [r for t, r in step1 if t == "object" and r["event"] == "found"]
    assert len(found) == 2 and [r["object"] for r in found] == sorted(r["object"] for r in found)
    fsas = [r for t, r in step1 if t == "fsa" and r["agent"] == 0]
    assert [(r["module"], r["event"]) for r in fsas][:3] == [("search", "object_found"), ("comm", "object_found"),
                                                             ("agent", "object_found")]
    sent = [r for t, r in step1 if t == "message_sent" and r["kind"] == "found"]
    assert [r["payload"]["object"] for r in sent] == [r["object"] for r in found]


# -- R501, R1110 ----------------------------------------------------------------------------------------------
def test_R1110_R501_one_agent_broadcasts_are_sent_to_nobody_and_counted(spec_runs):
    _, events = spec_runs["one-agent"]
    sent = [r for t, _, r in events if t == "message_sent"]
    assert sent and all(r["to"] == [] for r in sent)
    assert {r["kind"] for r in sent} == {"found", "search_done", "select"}
    assert not [t for t, _, _ in events if t == "message_delivered"]
    summary = events[-1][2]
    assert summary["messages"] == {"sent": len(sent), "delivered": 0} and summary["verdict"] == "finished"


# -- R606 (c), R1823 -------------------------------------------------------------------------------------------
def _whole_passes(gen):
    """Every agent of the pass runs (no restart after a firing): the rejected reading of R606 (c)."""
    return max([bool(x) for x in gen], default=False)


def test_R606_R1823_settle_restarts_from_the_lowest_id(spec_runs, monkeypatch):
    v, events = spec_runs["settle-restarts"]
    name, _, _, protocol, scen, kf = next(c for c in _spec_run_cases() if c[0] == "settle-restarts")
    monkeypatch.setattr(engine_module, "any", _whole_passes, raising=False)
    sink = ListSink()
    run_scenario(parse_scenario(scen), RunOptions(protocol=protocol, keyframe_interval=kf), sink)
    assert _digest(sink.events) != v["expect"]["digest"]  # the vector tells the two readings apart
    assert sorted(map(json.dumps, sink.events)) == sorted(map(json.dumps, events))  # same events, other order


def test_R606_negative_control_whole_passes_agree_where_order_cannot_matter(spec_runs, monkeypatch):
    v, _ = spec_runs["two-found-in-one-step"]
    scen = next(c for c in _spec_run_cases() if c[0] == "two-found-in-one-step")[4]
    monkeypatch.setattr(engine_module, "any", _whole_passes, raising=False)
    sink = ListSink()
    run_scenario(parse_scenario(scen), RunOptions(keyframe_interval=10), sink)
    assert _digest(sink.events) == v["expect"]["digest"]


# -- R1102 -----------------------------------------------------------------------------------------------------
def test_R1102_only_motion_records_carry_target(spec_runs):
    for _, events in spec_runs.values():
        for t, _, r in events:
            if t == "fsa":
                assert ("target" in r) == (r["module"] == "motion")
                if r["module"] == "motion" and r["event"] == "next_object":
                    assert r["target"] is not None
                if r["module"] == "motion" and r["event"] == "arrive":
                    assert r["target"] is None


# -- R1106 -----------------------------------------------------------------------------------------------------
def test_R1106_R405_waypoint_at_step_0_when_the_base_is_the_first_waypoint(spec_runs):
    v, events = spec_runs["base-on-first-waypoint"]
    s = parse_scenario(v["request"]["scenario"])
    kf = events[0][2]
    assert events[0][0] == "keyframe" and kf["step"] == 0
    a0, a1 = kf["agents"]
    assert s.sweep_paths[0][0] == s.base and a0["waypoint"] == 1
    assert s.sweep_paths[1][0] != s.base and a1["waypoint"] == 0  # negative control: agent 1 has not visited one
    assert a0["task_index"] == 0 and a0["target"] is None


def test_R1106_task_index_counts_delivered_own_tasks(spec_runs):
    _, events = spec_runs["two-found-in-one-step"]
    released = {}
    for t, s, r in events:
        if t == "keyframe":
            for a in r["agents"]:
                assert a["task_index"] == released.get(a["id"], 0)
        if t == "fsa" and r["module"] == "motion" and r["event"] == "arrive":
            released[r["agent"]] = released.get(r["agent"], 0) + 1


# -- R1107, R1111-R1113: every summary field from the stream ---------------------------------------------------
def compute_summary_from_events(events, protocol, latency):
    """R1107, R1111-R1113: the summary fields an outside implementer derives from the rules alone."""
    summary_step, summary = events[-1][1], events[-1][2]
    n = len(summary["agents"])
    sent = [r for t, _, r in events if t == "message_sent"]
    state = {j: None for j in range(n)}
    cost = {j: None for j in range(n)}
    for t, s, r in events:
        if t == "fsa" and r["module"] == "agent":
            state[r["agent"]] = r["to"]
            if r["to"] == "FINISH":
                cost[r["agent"]] = s
    search_end = {j: None for j in range(n)}
    for r in sent:
        if r["kind"] == "search_done":
            search_end[r["from"]] = r["step"]
    objects = {}
    for j in range(n):
        if protocol == "hcp":
            objects[j] = [r["object"] for t, _, r in events if t == "object" and r["event"] == "found"
                          and r["agents"] == [j]]
        else:
            mine = [r for t, _, r in events if t == "schedule" and r["agent"] == j]
            objects[j] = [e["object"] for e in mine[-1]["schedule"] if j in e["agents"]] if mine else []
    verdict = summary["verdict"]
    out = {
        "steps": summary_step, "terminated": verdict == "finished",
        "makespan": max(cost.values()) if verdict == "finished" else None,
        "delivered": sum(1 for t, _, r in events if t == "object" and r["event"] == "delivered"),
        "messages": {"sent": len(sent), "delivered": sum(1 for t, _, _ in events if t == "message_delivered")},
        "agents": [{"id": j, "cost": cost[j], "state": state[j] or summary["agents"][j]["state"],
                    "objects": objects[j], "search_end": search_end[j]} for j in range(n)],
        "search_time": max(search_end.values()) if all(e is not None for e in search_end.values()) else None,
    }
    if protocol in ("ccp", "ccp-coordinator"):
        starts = {s for t, s, r in events if t == "fsa" and r["module"] == "comm" and r["event"] == "all_searched"}
        m = summary["objects"]
        out["coordination_start"] = min(starts) if len(starts) == 1 else None
        rounds = m if protocol == "ccp" else 2 * m
        out["coordination_end"] = out["coordination_start"] + rounds * latency if len(starts) == 1 else None
    elif protocol == "ccp-batch":
        first = next((r["batch"]["start"] for t, _, r in events if t == "decision" and r["agent"] == 0), None)
        adopted = [s for t, s, r in events if t == "fsa" and r["agent"] == 0 and r["module"] == "comm"
                   and r["event"] in ("batch_complete", "all_scheduled")]
        out["coordination_start"] = first if first is not None else adopted[0]
        ends = [s for t, s, r in events if t == "fsa" and r["agent"] == 0 and r["module"] == "comm"
                and r["event"] == "batch_complete"]
        out["coordination_end"] = ends[-1] if ends else adopted[0]
    else:
        out["coordination_start"] = out["coordination_end"] = None
    return out


CASES = [("ccp", ()), ("ccp-coordinator", ()), ("ccp-batch", (("batch_size", 2),)), ("hcp", ())]


@pytest.mark.parametrize("protocol, extra", CASES)
@pytest.mark.parametrize("n, m, seed, w, h, lat", [(2, 3, 3, 10, 6, 1), (3, 6, 1, 12, 9, 2), (4, 7, 5, 16, 8, 1)])
def test_R1111_R1112_R1113_summary_fields_follow_from_the_stream(protocol, extra, n, m, seed, w, h, lat):
    s = generate_scenario(agents=n, objects=m, seed=seed, nmax=n, area=Area(w, h), latency=lat)
    sink = ListSink()
    summary = run_scenario(s, RunOptions(protocol=protocol, extra=extra), sink).summary
    assert sink.events[-1] == ("summary", summary["steps"], summary)  # R1107: reported at step `steps`
    assert all(st < summary["steps"] for _, st, _ in sink.events[:-1])
    want = compute_summary_from_events(sink.events, protocol, lat)
    assert {k: summary[k] for k in want} == want
    assert ("detail" in summary) == (summary["verdict"] != "finished")


def test_R1113_deadlock_detail_names_waiting_agents_and_the_cycle():
    s = parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                        "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                                    {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]})
    sink = ListSink()
    summary = run_scenario(s, RunOptions(protocol="hcp", extra=(("deadlock", "none"),)), sink).summary
    assert summary["verdict"] == "deadlock" and summary["makespan"] is None
    d = summary["detail"]
    assert set(d) == {"cycle", "wait_for", "waiting"} and d["cycle"] == [0, 1]
    assert d["wait_for"] == sorted(d["wait_for"]) and [w["agent"] for w in d["waiting"]] == [0, 1]
    assert all(set(w) == {"agent", "state", "target"} for w in d["waiting"])
    want = compute_summary_from_events(sink.events, "hcp", 1)
    assert {k: summary[k] for k in want} == want


def test_R1111_negative_control_a_wrong_message_count_is_seen():
    s = generate_scenario(agents=3, objects=3, seed=1, nmax=3, area=Area(9, 6))
    sink = ListSink()
    summary = run_scenario(s, RunOptions(), sink).summary
    wrong = dict(summary, messages={"sent": summary["messages"]["delivered"], "delivered": summary["messages"]["sent"]})
    events = sink.events[:-1] + [("summary", summary["steps"], wrong)]
    want = compute_summary_from_events(events, "ccp", 1)
    assert want["messages"] != wrong["messages"]


# -- TRACE.md R1205 --------------------------------------------------------------------------------------------
def test_R1205_run_configuration_has_exactly_the_fields_the_text_names(tmp_path):
    from ostlab.recording import record_run
    from ostlab.runner import RunRequest
    from ostlab.spec import SPEC_VERSION
    from ostlab.traces import open_trace

    s = generate_scenario(agents=2, objects=2, seed=4, nmax=2, area=Area(8, 4))
    path = str(tmp_path / "t.mcap")
    record_run(RunRequest(s, RunOptions(protocol="hcp", extra=(("deadlock", "timeout"), ("timeout", 40)))), path)
    with open_trace(path) as reader:
        cfg = reader.run_config
    assert set(cfg) == {"format", "scenario", "protocol", "options", "engine", "seed", "spec_version",
                        "ostlab_version"}
    assert cfg["format"] == "ostlab-trace/2" and cfg["scenario"] == "scenario.json" and cfg["seed"] == 4
    assert cfg["options"] == {"protocol": "hcp", "keyframe_interval": 100, "budget": None,
                              "options": {"deadlock": "timeout", "timeout": 40}}
    assert cfg["spec_version"] == SPEC_VERSION and isinstance(cfg["ostlab_version"], str)
    # R1205: an option given at its default value is recorded as given (CONFORMANCE R1888)
    record_run(RunRequest(s, RunOptions(protocol="hcp", extra=(("deadlock", "priority"),))), str(tmp_path / "d.mcap"))
    with open_trace(str(tmp_path / "d.mcap")) as reader:
        assert reader.run_config["options"]["options"] == {"deadlock": "priority"}


# -- R1114, R1103-R1105: message kinds, payloads, record field orders ------------------------------------------
def _messages_table():
    from ostlab.spec.machines import get_spec_tables

    rows = {}
    for c in get_spec_tables()["messages"].records():
        for protocol in c["protocols"].split(", "):
            rows[(protocol, c["kind"])] = (c["payload"].split(", "), c["sent by"].split(", "), c["to"])
    return rows


@pytest.mark.parametrize("protocol, extra", CASES + [("hcp", (("deadlock", "timeout"),))])
def test_R1114_R1103_every_message_has_the_kind_and_payload_of_the_table(protocol, extra):
    from ostlab.spec.machines import PROTOCOLS

    table = _messages_table()
    s = generate_scenario(agents=4, objects=7, seed=5, nmax=4, area=Area(16, 8))
    sink = ListSink()
    run_scenario(s, RunOptions(protocol=protocol, extra=extra), sink)
    p = PROTOCOLS[protocol]
    last_fsa_action = {}
    seen = set()
    for t, _, r in reversed(sink.events):  # the row whose fsa record follows a send sent it (R617)
        if t == "fsa" and r["module"] != "agent":
            row = next(x for x in p.module(r["module"]).transitions
                       if (x.source, x.event, x.target) == (r["from"], r["event"], r["to"]))
            last_fsa_action[r["agent"]] = row.action
        elif t == "message_sent":
            payload, senders, to = table[(protocol, r["kind"])]
            assert sorted(r["payload"]) == sorted(payload), r
            assert last_fsa_action[r["from"]] in senders, r
            assert r["to"] == sorted(r["to"]) and r["deliver_at"] == r["step"] + s.latency
            if to == "every other agent":
                assert r["to"] == [j for j in range(s.agents) if j != r["from"]]
            elif to.startswith("agent 0"):
                assert r["to"] == [0] and r["from"] != 0
            else:
                assert len(r["to"]) == 1
            seen.add(r["kind"])
    assert seen == {k for (q, k) in table if q == protocol} - ({"release", "accept"} - seen)


def test_R1114_negative_control_a_wrong_payload_is_seen():
    table = _messages_table()
    assert sorted(["step", "found"]) != sorted(table[("ccp", "search_done")][0])


def test_R1105_R1104_record_field_orders(spec_runs):
    for v, events in spec_runs.values():
        objects = parse_scenario(v["request"]["scenario"]).objects
        for t, _, r in events:
            if t == "object":
                o = objects[r["object"]]
                assert tuple(r["position"]) == (o.destination if r["event"] == "delivered" else o.location)
            if t == "decision":
                assert [a for a, _ in r["selections"]] == sorted(a for a, _ in r["selections"])
                assert r["assigned"] == sorted(r["assigned"]) and r["threshold"] == r["start"]
            if t == "object" and r["event"] == "delivered":
                assert r["agents"] == sorted(r["agents"])
        ids = [r["id"] for t, _, r in events if t == "message_sent"]
        assert ids == list(range(len(ids)))  # R504: numbered from 0 in sending order


def test_R1115_a_run_ends_before_the_first_step_a_check_holds():
    s = generate_scenario(agents=3, objects=5, seed=2, nmax=3, area=Area(12, 6))
    full = run_scenario(s, RunOptions()).summary
    assert full["verdict"] == "finished" and full["steps"] == full["makespan"] + 1  # all FINISH after the last step
    cut = run_scenario(s, RunOptions(budget=7)).summary
    assert cut["verdict"] == "did_not_terminate" and cut["steps"] == 8  # steps 0..budget are run
    sink = ListSink()
    dead = run_scenario(parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                                        "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                                                    {"location": [12, 2], "destination": [18, 8],
                                                     "agents_needed": 2}]}),
                        RunOptions(protocol="hcp", extra=(("deadlock", "none"),)), sink).summary
    last = max(st for t, st, _ in sink.events if t != "summary")
    # R1333's scenario: the last change is in step 13, so the check before step 14 ends it (as R1709's
    # counterexample reaches the start of step 14)
    assert dead["verdict"] == "deadlock" and (last, dead["steps"]) == (13, 14)


def test_R1901_the_fast_engine_reports_every_spec_vectors_stream(spec_runs):
    from ostlab.refimpl.fast.engine import run_scenario_fast

    for name, _, _, protocol, scen, kf in _spec_run_cases():
        sink = ListSink()
        run_scenario_fast(parse_scenario(scen), RunOptions(protocol=protocol, keyframe_interval=kf), sink)
        assert sink.events == spec_runs[name][1], name
