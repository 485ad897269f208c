"""HCP at the agent level (CONFORMANCE.md R1828-R1830, R1852-R1857): the wire text, the harness's
checks and account of a played agent, the judging of mixed runs, and ostlab's HCP player.

Most tests drive a :class:`ProxyEngine` against ``ostlab serve``'s request handlers in-process (no
subprocess), so a wrong player can be planted with ``monkeypatch``; the suite-level tests run the
deliberately wrong implementations of ``tests/impls/wrong.py`` on the HCP agent vectors.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus, run_suite
from ostlab.harness import player as player_module
from ostlab.harness.agent_level import (
    HCP_PAYLOADS,
    AgentViolation,
    ProxyEngine,
    ProxyHCPLogic,
    _ProxyMixin,
    check_agent_run,
    judge_mixed_run,
)
from ostlab.harness.player import HCPAgentPlayer
from ostlab.harness.serve import Server
from ostlab.refimpl.engine import Engine, RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.hcp import get_default_backoff, get_default_timeout
from ostlab.spec.machines import get_protocol
from ostlab.spec.options import parse_protocol_options
from ostlab.spec.scenario import parse_scenario

HERE = Path(__file__).resolve().parent
SERVE = [sys.executable, "-m", "ostlab", "serve"]
WRONG = [sys.executable, str(HERE / "impls" / "wrong.py")]


@pytest.fixture(scope="module")
def corpus():
    return load_corpus(get_default_corpus_dir())


@pytest.fixture(scope="module")
def hcp_corpus(corpus):
    """The HCP agent vectors (and the HCP agent negative) as a corpus of their own."""
    keep = tuple(v for v in corpus.vectors if v.level == "agent" and
                 (v.data.get("protocol") == "hcp" or v.data.get("request", {}).get("protocol") == "hcp"))
    return dataclasses.replace(corpus, vectors=keep)


def _vector(corpus, suffix: str):
    return next(v for v in corpus.vectors if v.id.endswith(suffix))


class InProcess:
    """An implementation under test without a subprocess: ``ostlab serve``'s handlers, recording every
    request and reply (so the wire's content can be inspected)."""

    def __init__(self):
        self.server = Server()
        self.log: list[tuple[dict, dict]] = []
        self.next_id = 1

    def request(self, body: dict) -> dict:
        req = dict(body, id=self.next_id)
        self.next_id += 1
        reply = self.server.handle(req)
        self.log.append((req, reply))
        return reply


def _mixed(vector, proc=None, engine_class=ProxyEngine):
    """Run one agent vector's mixed run in-process; returns (engine, events, result, proc)."""
    data = vector.data
    proc = proc or InProcess()
    popts = data.get("protocol_options") or {}
    for j in data["agents"]:
        reply = proc.request({"type": "agent_start", "session": 0, "agent": j, "protocol": data["protocol"],
                              "world": data["world"], "protocol_options": popts})
        assert reply["type"] == "agent_start_ok", reply
    s = parse_scenario(data["scenario"])
    options = RunOptions(protocol=data["protocol"], extra=parse_protocol_options(data["protocol"], dict(popts)))
    sink = ListSink()
    engine = engine_class(s, options, sink, proc, 0, data["agents"])
    result = engine.run()
    return engine, sink.events, result, proc


def _statuses(report):
    return {r.id: (r.status, r.reason) for r in report.results}


# -- R1857, R1872: serve plays HCP, every run exact -------------------------------------------------------

def test_serve_plays_hcp_under_every_scheme_exactly_R1857_R1872(hcp_corpus):
    """Every HCP agent vector passes ``exact`` with ``ostlab serve``, under each deadlock scheme."""
    report = run_suite(SERVE, hcp_corpus, levels=("agent",), timeout=30)
    got = _statuses(report)
    positives = [v for v in hcp_corpus.vectors if v.kind == "positive"]
    assert len(positives) >= 6 and report.ok, got
    assert all(got[v.id] == ("pass", "exact") for v in positives), got
    schemes = {(v.data.get("protocol_options") or {}).get("deadlock", "priority") for v in positives}
    assert schemes == {"none", "priority", "timeout"}
    assert {v.data["expect"]["verdict"] for v in positives} == {"finished", "deadlock", "did_not_terminate"}


# -- R1828: agent_start, options and their defaults ---------------------------------------------------------

def test_agent_start_takes_the_scheme_and_computes_the_defaults_from_the_world_R1828(corpus):
    v = _vector(corpus, "hcp-timeout-requester-and-partner")
    world, s = v.data["world"], parse_scenario(v.data["scenario"])
    p = HCPAgentPlayer(1, dict(world, protocol_options={"deadlock": "timeout"}))
    assert (p.scheme, p.timeout, p.backoff) == ("timeout", get_default_timeout(s), get_default_backoff(s))
    assert p.timeout == 2 * (max(world["area"]["width"], world["area"]["height"]) - 1) + 4 * world["latency"]
    given = HCPAgentPlayer(1, dict(world, protocol_options={"deadlock": "timeout", "timeout": 6, "backoff": 2}))
    assert (given.timeout, given.backoff) == (6, 2)
    assert HCPAgentPlayer(0, world).scheme == "priority"  # no protocol_options: the default scheme
    w4 = _vector(corpus, "world-006-hcp-moves4-timeout").data["world"]  # R110: D in the world's metric
    p4 = HCPAgentPlayer(0, dict(w4, protocol_options={"deadlock": "timeout"}))
    assert w4["moves"] == 4 and p4.timeout == 2 * (w4["area"]["width"] + w4["area"]["height"] - 2) + 4 * w4["latency"]
    assert p4.timeout == get_default_timeout(parse_scenario(_vector(corpus, "world-006-hcp-moves4-timeout").data["scenario"]))


@pytest.mark.parametrize("options", [{"deadlock": "no-such-scheme"}, {"timeout": 6}, {"deadlock": "none", "backoff": 2},
                                     {"batch_size": 2}, {"deadlock": "timeout", "timeout": 0}])
def test_agent_start_refuses_a_bad_scheme_or_option_with_bad_input_R1828(corpus, options):
    world = _vector(corpus, "hcp-none-deadlock").data["world"]
    reply = Server().handle({"id": 1, "type": "agent_start", "session": 0, "agent": 0, "protocol": "hcp",
                             "world": world, "protocol_options": options})
    assert reply["type"] == "error" and reply["code"] == "bad_input", reply
    ok = Server().handle({"id": 1, "type": "agent_start", "session": 0, "agent": 0, "protocol": "hcp",
                          "world": world, "protocol_options": {"deadlock": "none"}})
    assert ok["type"] == "agent_start_ok"  # negative control: a good scheme is accepted


def test_hcp_agent_negative_vector_requires_bad_input_R1828(corpus):
    v = _vector(corpus, "agent-002-hcp-unknown-deadlock-scheme")
    assert v.kind == "negative" and v.data["expect"] == {"error": "bad_input"}
    assert v.data["request"]["protocol"] == "hcp" and set(v.requires) == {"protocol:hcp", "agent:hcp"}


# -- R1829-R1830: messages and what the rows carry on the wire ------------------------------------------------

def test_hcp_messages_on_the_wire_name_objects_by_key_R1829(corpus):
    """Every inbox and send payload has exactly R1114's HCP fields, objects as keys, stamps as pairs, and
    broadcasts go to null, the others to one agent; the same run's records name objects by id."""
    _, events, _, proc = _mixed(_vector(corpus, "hcp-defaults-abandon-order"))
    keys = {tuple(o["location"] + o["destination"] + [o["agents_needed"]])
            for o in _vector(corpus, "hcp-defaults-abandon-order").data["scenario"]["objects"]}
    inbox = [m for req, _ in proc.log if req["type"] == "agent_step" for m in req["inbox"]]
    sends = [x for _, rep in proc.log for t in rep.get("transitions", []) for x in t.get("send", [])]
    assert {m["kind"] for m in inbox} == {m["kind"] for m in sends} == set(HCP_PAYLOADS)
    for m in inbox + sends:
        assert sorted(m["payload"]) == sorted(HCP_PAYLOADS[m["kind"]]), m
        if "object" in m["payload"]:
            assert tuple(m["payload"]["object"]) in keys, m
        if "stamp" in m["payload"]:
            assert len(m["payload"]["stamp"]) == 2
    for m in sends:
        assert (m["to"] is None) == (m["kind"] in ("help", "closed", "delivered", "search_done")), m
        assert m["to"] is None or len(m["to"]) == 1
    ids = [r["payload"]["object"] for t, _, r in events if t == "message_sent" and "object" in r["payload"]]
    assert ids and all(isinstance(i, int) for i in ids)  # the records name objects by id (R1104)


def test_hcp_rows_carry_found_object_and_send_only_R1830(corpus):
    """found only on record_found, object only on take_own_object/take_partner_object, no decision or
    schedule, and every send's kind in its row's records cell (SPEC.md R1313)."""
    _, _, _, proc = _mixed(_vector(corpus, "hcp-priority-outranked"))
    hcp = get_protocol("hcp")
    rows = {(m.name, r.source, r.event, r.target): r for m in hcp.modules for r in m.transitions}
    seen = set()
    for _, rep in proc.log:
        for t in rep.get("transitions", []):
            row = rows[(t["module"], t["from"], t["event"], t["to"])]
            assert set(t) - {"module", "from", "event", "to"} <= {"found", "object", "send"}
            assert ("found" in t) == (row.action == "record_found")
            assert ("object" in t) == (row.action in ("take_own_object", "take_partner_object"))
            kinds = {k for rp in row.records if rp.topic == "message_sent" for k in rp.kinds}
            assert {x["kind"] for x in t.get("send", [])} <= kinds, t
            seen.add(row.action)
    assert {"record_found", "take_own_object", "take_partner_object", "abandon_request", "select_partners"} <= seen


def test_a_row_that_sends_a_kind_its_records_cell_does_not_name_fails_R1830(corpus, monkeypatch):
    """Negative control for the kinds check: select_partners (records: accept *, release *) also
    broadcasting a closed."""
    right = HCPAgentPlayer.action_select_partners

    def select_partners(self):
        right(self)
        self._send("closed", {"attempt": self.request["attempt"]})

    monkeypatch.setattr(HCPAgentPlayer, "action_select_partners", select_partners)
    with pytest.raises(AgentViolation, match=r"sends a closed message; it may send accept or release \(R1830\)"):
        _mixed(_vector(corpus, "hcp-none-requester-and-partner"))


@pytest.mark.parametrize("times, count", [(0, "0 closed message(s)"), (2, "2 closed message(s)")])
def test_a_row_that_sends_more_or_fewer_than_its_records_cell_says_fails_R1830(corpus, monkeypatch, times, count):
    """close_request's records cell is exactly one closed: none, or two, is refused."""
    def close_request(self):
        for _ in range(times):
            self._send("closed", {"attempt": self.request["attempt"]})

    monkeypatch.setattr(HCPAgentPlayer, "action_close_request", close_request)
    with pytest.raises(AgentViolation, match=rf"REQUESTING --group_complete--> GROUPED sends {re.escape(count)}; its records "
                                             rf"cell says exactly one \(R1830\)"):
        _mixed(_vector(corpus, "hcp-none-requester-and-partner"))


def test_found_objects_are_reported_all_and_in_key_order_R1830(corpus, monkeypatch):
    """An agent reporting two objects found in one step in descending key order is refused (agent 2 of
    agent/018 finds two at step 68); reported in key order (unpatched) the run is exact."""
    v = _vector(corpus, "hcp-defaults-abandon-order")
    engine, events, _, _ = _mixed(v)
    assert judge_mixed_run(events, engine.scenario, engine.options) == ("pass", "exact")
    right = HCPAgentPlayer.action_record_found

    def record_found(self):
        self.sensed = sorted(self.sensed, reverse=True)
        right(self)

    monkeypatch.setattr(HCPAgentPlayer, "action_record_found", record_found)
    with pytest.raises(AgentViolation, match=r"step 68, agent 2: reports finding .* every one, in key order "
                                             r"\(R1304, R1830\)"):
        _mixed(v)


@pytest.mark.parametrize("mode, message", [
    ("hcp_search_done_with_position", r"search_done payload has fields \['found', 'position', 'step'\], expected "
                                      r"\['found', 'step'\] \(R1829\)"),
    ("hcp_offer_broadcast", r"offer message addressed to null: HCP's offer goes to one agent \(R1829\)"),
])
def test_wrong_hcp_payloads_and_recipients_fail_every_hcp_vector_R1829(hcp_corpus, mode, message):
    got = _statuses(run_suite(WRONG + [mode], hcp_corpus, levels=("agent",), timeout=30))
    positives = [v for v in hcp_corpus.vectors if v.kind == "positive"]
    failed = [v for v in positives if got[v.id][0] == "fail"]
    assert len(failed) >= 8 and all(re.search(message, got[v.id][1]) for v in failed), got
    # a run that deadlocks, or runs out of steps, before the played agents end their search sends none,
    # and so does a run without objects (R1849's boundary vectors: nobody requests, so nobody offers)
    assert all(v.data["expect"]["verdict"] != "finished" or not v.data["scenario"]["objects"]
               for v in positives if v not in failed)


# -- R1852: moves -------------------------------------------------------------------------------------------

def test_returning_moves_toward_the_resume_point_and_only_the_sweep_visits_waypoints_R1852(corpus, monkeypatch):
    """A conforming player's RETURNING move is the cell where it left its sweep; a player that visits
    waypoints whenever it stands on one (CCP's rule, the negative control) leaves the run."""
    engine, events, _, proc = _mixed(_vector(corpus, "hcp-none-requester-and-partner"))
    returning = [(req, rep) for req, rep in proc.log if req["type"] in ("agent_step", "agent_settle")
                 and rep["move"] is not None and any(t["to"] == "RETURNING" for t in rep["transitions"])]
    assert returning
    ref = ListSink()
    run_scenario(engine.scenario, engine.options, ref)
    assert events == ref.events

    monkeypatch.setattr(HCPAgentPlayer, "_observe", player_module.CCPAgentPlayer._observe)
    try:
        _, wrong, _, _ = _mixed(_vector(corpus, "hcp-none-requester-and-partner"))
    except AgentViolation:
        return
    assert wrong != ref.events


def test_a_player_returning_to_its_waypoint_fails_every_hcp_vector_R1852(hcp_corpus):
    got = _statuses(run_suite(WRONG + ["hcp_returns_to_waypoint"], hcp_corpus, levels=("agent",), timeout=30))
    fails = [r for i, r in got.items() if r[0] == "fail"]
    assert fails and all("while RETURNING to its resume point" in r[1] and "(R1852)" in r[1] for r in fails)
    assert len(fails) >= 6


# -- R1853: the harness's checks -----------------------------------------------------------------------------

def test_wrong_partner_and_offer_choices_fail_where_they_decide_R1853(hcp_corpus):
    """R1323, R1322: a requester ranking offers by Manhattan distance fails the vectors where the metric
    decides for a played requester; an agent offering to the lowest requester id fails agent/021."""
    manhattan = _statuses(run_suite(WRONG + ["hcp_manhattan"], hcp_corpus, levels=("agent",), timeout=30))
    failed = {i for i, (st, _) in manhattan.items() if st == "fail"}
    assert "agent/015-hcp-none-requester-and-partner" in failed
    assert all("R1323 accepts the" in manhattan[i][1] and "(R1853)" in manhattan[i][1] for i in failed)
    assert any(st == "pass" for st, _ in manhattan.values())  # vectors where the metric decides nothing
    lowest = _statuses(run_suite(WRONG + ["hcp_offer_lowest_id"], hcp_corpus, levels=("agent",), timeout=30))
    failed = {i for i, (st, _) in lowest.items() if st == "fail"}
    assert "agent/021-hcp-offer-by-stamp" in failed  # and the settle vectors whose played agents hold two requests
    assert all("R1322 offers to the smallest (stamp, requester)" in lowest[i][1] for i in failed)
    assert "R1322 offers to the smallest (stamp, requester): agent 3 (R1853)" in lowest["agent/021-hcp-offer-by-stamp"][1]


@pytest.mark.parametrize("mode, message, least", [
    ("hcp_finishes_early", "fires motion IDLE --task_done--> FINISH (task_done: the agent knows the found counts of "
                           "all N agents (its own included) and has counted that many deliveries), but on the "
                           "harness's account of it the first row that holds is no row of IDLE", 10),
    ("hcp_senses_while_helping", "fires search SEARCHING --object_found--> SEARCHING (object_found: at the start of "
                                 "the step the motion module was SWEEPING and the sensor shows", 8),
])
def test_finishing_early_or_sensing_off_the_sweep_fails_R1853(hcp_corpus, mode, message, least):
    """R1340, R1304 through R603's check on the account: the vectors where the mutant fires its row fail
    naming the row and what its event means (R1352); the others are exact (nothing else changed)."""
    got = _statuses(run_suite(WRONG + [mode], hcp_corpus, levels=("agent",), timeout=30))
    positives = [v.id for v in hcp_corpus.vectors if v.kind == "positive"]
    failed = [i for i in positives if got[i][0] == "fail"]
    assert len(failed) >= least and all(message in got[i][1] for i in failed), got
    assert all(got[i] == ("pass", "exact") for i in positives if i not in failed)


def test_an_answer_of_the_wrong_kind_fails_R1853(corpus, monkeypatch):
    """comm accepted needs an accept first among the answers: a player that takes any answer as an accept
    is refused when its first answer is a release."""
    monkeypatch.setattr(HCPAgentPlayer, "_answer", lambda self, kind: bool(self.answers))
    with pytest.raises(AgentViolation, match=r"fires comm OFFERING --accepted--> PARTNER \(accepted: the first "
                                             r"unprocessed answer \(R1313\) is an accept\), but .* first row that "
                                             r"holds is OFFERING --released--> LISTENING \(R603, R1853\)"):
        _mixed(_vector(corpus, "hcp-defaults-abandon-order"))


def test_a_module_left_short_of_its_fixpoint_fails_R1853(corpus, monkeypatch):
    """R603: an agent whose comm module does not close its offer window when it is due (one step late)
    stops in REQUESTING while window_closed holds."""
    monkeypatch.setattr(HCPAgentPlayer, "event_window_closed", lambda self: not self.request["window_done"] and
                        self.step_no >= self.request["window_end"] + 1)
    with pytest.raises(AgentViolation, match=r"its comm module stops in REQUESTING, but REQUESTING --window_closed--> "
                                             r"REQUESTING holds \(window_closed: the offer window is open and the step "
                                             r"has reached its end\) \(R603, R1853\)"):
        _mixed(_vector(corpus, "hcp-none-requester-and-partner"))


# -- R1854: the account -------------------------------------------------------------------------------------

ACCOUNT = ("queue", "held", "found_counts", "delivered", "own_objects", "search_end", "resume", "answers")


def _view(mem: dict) -> dict:
    out = {k: mem[k] for k in ACCOUNT}
    r = mem["request"]
    out["request"] = None if r is None else {k: r[k] for k in ("attempt", "stamp", "window_done", "partners")}
    out["job"] = mem["job"]
    return out


def _lockstep(v) -> int:
    """Step the mixed run of ``v`` and the all-reference run side by side; assert the account of every
    played agent equals the reference agent's memory after every step; return the steps."""
    data = v.data
    proc = InProcess()
    popts = data.get("protocol_options") or {}
    for j in data["agents"]:
        proc.request({"type": "agent_start", "session": 0, "agent": j, "protocol": "hcp", "world": data["world"],
                      "protocol_options": popts})
    s = parse_scenario(data["scenario"])
    options = RunOptions(protocol="hcp", extra=parse_protocol_options("hcp", dict(popts)))
    mixed = ProxyEngine(s, options, ListSink(), proc, 0, data["agents"])
    ref = Engine(s, options, ListSink())
    steps = 0
    while not ref.is_over():
        assert not mixed.is_over()
        mixed.step()
        ref.step()
        steps += 1
        for j in data["agents"]:
            assert _view(mixed.agents[j].mem) == _view(ref.agents[j].mem), (v.id, steps, j)
            assert mixed.logic.is_active(mixed.agents[j]) == ref.logic.is_active(ref.agents[j])
    assert mixed.is_over() and mixed.verdict == ref.verdict == data["expect"]["verdict"]
    return steps


def test_an_account_that_misses_the_inbox_is_caught_R1854(corpus, monkeypatch):
    """Negative control for the lockstep comparison: an account that files none of the messages
    delivered to the played agent differs from the reference agent's knowledge (or cannot follow it)."""
    monkeypatch.setattr(ProxyHCPLogic, "begin_remote_step", lambda self, a: None)
    with pytest.raises((AssertionError, AgentViolation)):
        _lockstep(_vector(corpus, "hcp-priority-outranked"))


def test_the_account_of_a_played_agent_is_the_reference_agents_knowledge_R1854(corpus):
    """Stepping the mixed run and the all-reference run side by side, the harness's account of every
    played agent equals the reference agent's own memory at the end of every step, under each scheme."""
    for suffix in ("hcp-none-deadlock", "hcp-priority-outranked", "hcp-timeout-requester-and-partner",
                   "world-006-hcp-moves4-timeout"):
        assert _lockstep(_vector(corpus, suffix)) > 10


def test_without_the_account_a_deadlock_is_never_seen_R1854(corpus, monkeypatch):
    """Negative control: a harness without an account, which can only count every unfinished played
    agent as active, never detects the deadlock of agent/016 and runs to the step budget."""
    v = _vector(corpus, "hcp-none-deadlock")
    engine, events, result, _ = _mixed(v)
    assert result.summary["verdict"] == "deadlock" and check_agent_run(events, result.summary, v.data["expect"], 3) is None
    assert result.summary["detail"]["cycle"] == [0, 2]  # played agent 0 is on the cycle, its partner 1 waits

    def no_account(self, a):
        return (a.id in self.remote and a.modules["motion"] != "FINISH") or _ProxyMixin.is_active(self, a)

    monkeypatch.setattr(ProxyHCPLogic, "is_active", no_account)
    _, events, result, _ = _mixed(v)
    assert result.summary["verdict"] == "did_not_terminate"
    assert "run ended did_not_terminate, expected deadlock" in check_agent_run(events, result.summary,
                                                                               v.data["expect"], 3)


# -- R1855: judging -----------------------------------------------------------------------------------------

def test_hcp_mixed_runs_are_judged_without_a_schedule_R1855(corpus):
    """An HCP vector expects no schedule; the verdict and makespan decide (negative control: one step
    more of makespan fails), then R1881's exact."""
    v = _vector(corpus, "hcp-priority-outranked")
    engine, events, result, _ = _mixed(v)
    assert v.data["expect"]["schedule"] is None and v.data["expect"]["schedule_makespan"] is None
    assert check_agent_run(events, result.summary, v.data["expect"], 4) is None
    late = dict(v.data["expect"], makespan=v.data["expect"]["makespan"] + 1)
    assert check_agent_run(events, result.summary, late, 4).startswith("makespan ")
    assert judge_mixed_run(events, engine.scenario, engine.options) == ("pass", "exact")


def test_a_mixed_run_that_breaks_r1331_or_r1326_fails_the_stream_checks_R1855(corpus):
    """R1884 and R1885 join R1881's stream checks for HCP: the mixed run's events with the outranked row
    left out, or an abandonment's releases swapped, are failed naming the rule."""
    from ostlab.harness.vectors_coverage import _abandon_releases_swapped, _never_abandons

    v = _vector(corpus, "hcp-priority-outranked")
    engine, events, _, _ = _mixed(v)
    status, reason = judge_mixed_run(_never_abandons(events), engine.scenario, engine.options)
    assert status == "fail" and "R1331: " in reason, reason
    v = _vector(corpus, "hcp-defaults-abandon-order")
    engine, events, _, _ = _mixed(v)
    status, reason = judge_mixed_run(_abandon_releases_swapped(events), engine.scenario, engine.options)
    assert status == "fail" and "R1326: " in reason, reason


def test_a_requester_that_never_abandons_fails_the_priority_vectors_R1855(hcp_corpus):
    got = _statuses(run_suite(WRONG + ["hcp_never_abandons"], hcp_corpus, levels=("agent",), timeout=30))
    for i in ("agent/017-hcp-priority-outranked", "agent/018-hcp-defaults-abandon-order"):
        assert got[i][0] == "fail" and "REQUESTING --outranked--> LISTENING" in got[i][1], got[i]
    none = [v.id for v in hcp_corpus.vectors if (v.data.get("protocol_options") or {}).get("deadlock") == "none"]
    assert none and all(got[i] == ("pass", "exact") for i in none)  # under none nobody is ever outranked


def test_a_partner_tie_broken_toward_the_larger_id_fails_where_the_tie_decides_R1853(corpus, monkeypatch):
    """R1323's tie-break decides for a played requester in agent/015 (two offers from one cell) and
    agent/021: ranking equal distances by the larger id is refused there; elsewhere it changes nothing."""
    from ostlab.spec.world import get_distance

    def tie_reversed(offers, location, need, moves=8):
        ranked = sorted((get_distance(pos, location, moves), -a) for a, pos in offers)
        return sorted(-a for _, a in ranked[:need]), sorted(-a for _, a in ranked[need:])

    monkeypatch.setattr(player_module, "compute_partner_selection", tie_reversed)
    for suffix in ("015-hcp-none-requester-and-partner", "021-hcp-offer-by-stamp"):
        with pytest.raises(AgentViolation, match=r"ties to the smaller id\): \[\d+(, \d+)*\] \(R1853\)"):
            _mixed(_vector(corpus, suffix))
    engine, events, _, _ = _mixed(_vector(corpus, "016-hcp-none-deadlock"))  # no tie among a played agent's offers
    assert judge_mixed_run(events, engine.scenario, engine.options) == ("pass", "exact")


def test_a_row_sending_other_messages_than_its_action_fails_R1853(corpus, monkeypatch):
    """R1326: select_partners releases the other current offers in ascending id; a player releasing
    them in descending id (accepts unchanged) is refused at the first window with two releases."""
    right = HCPAgentPlayer.action_select_partners

    def select_partners(self):
        right(self)
        sends = self.current.get("send", [])
        accepts = [x for x in sends if x["kind"] == "accept"]
        rest = [x for x in sends if x["kind"] == "release"]
        self.current["send"] = accepts + rest[::-1]

    monkeypatch.setattr(HCPAgentPlayer, "action_select_partners", select_partners)
    with pytest.raises(AgentViolation, match=r"on the harness's account of it, select_partners sends .* "
                                             r"\(R1326, R1352, R1853\)"):
        _mixed(_vector(corpus, "hcp-priority-outranked"))


def test_an_agent_held_back_too_briefly_fails_where_requests_time_out_twice_R1853(corpus, monkeypatch):
    """R1332: the k-th time-out of an object's request backs off backoff x (j + k); a player that always
    uses k = 1 fires backoff_over early in agent/026 (the budget-ended run), which is otherwise exact."""
    v = _vector(corpus, "026-hcp-timeout-budget-plays-0")
    engine, events, result, _ = _mixed(v)
    assert result.summary["verdict"] == v.data["expect"]["verdict"] == "did_not_terminate"
    assert judge_mixed_run(events, engine.scenario, engine.options) == ("pass", "exact")
    monkeypatch.setattr(player_module, "compute_backoff", lambda agent, attempt, base: base * (agent + 1))
    with pytest.raises(AgentViolation, match=r"fires motion BACKOFF --backoff_over--> DECISION .*\(R603, R1853\)"):
        _mixed(v)


@pytest.mark.parametrize("payload, message", [
    ({"object": 5, "stamp": [0, 0], "attempt": 0}, "which is not an object key"),
    ({"object": [1, 1, 7, 3, 2], "stamp": [0, "a"], "attempt": 0}, "help stamp [0,\"a\"] is not a pair of integers"),
    ({"object": [1, 1, 7, 3, 2], "stamp": [0, 0], "attempt": True}, "help attempt true is not an integer >= 0"),
    ({"object": [1, 1, 7, 3, 2], "stamp": [0, 0], "attempt": -1}, "help attempt -1 is not an integer >= 0"),
])
def test_malformed_hcp_payload_values_fail_the_vector_not_the_harness_R1829(corpus, monkeypatch, payload, message):
    """A payload whose values have the wrong type is one violation line naming the field, never a crash."""
    right = HCPAgentPlayer.action_broadcast_request

    def broadcast_request(self):
        right(self)
        self.current["send"] = [{"kind": "help", "to": None, "payload": payload}]

    monkeypatch.setattr(HCPAgentPlayer, "action_broadcast_request", broadcast_request)
    with pytest.raises(AgentViolation) as err:
        _mixed(_vector(corpus, "hcp-none-requester-and-partner"))
    assert message in str(err.value) and str(err.value).startswith("step 0, agent 0: ")
