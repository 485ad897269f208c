"""Chapter 6: state machines as data, and how the step engine executes them (R601-R614)."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest

from ostlab.refimpl.engine import Engine, run_scenario
from ostlab.refimpl.protocols import get_logic
from ostlab.spec.errors import InterpreterBug
from ostlab.spec.events import ListSink
from ostlab.spec.machines import (
    CCP,
    PROTOCOLS,
    Machine,
    Transition,
    compute_global_state,
    machine_to_dot,
    machine_to_graph,
)
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

ALL = sorted(PROTOCOLS)


def _machines(name):
    p = PROTOCOLS[name]
    return [p.global_machine, *p.modules]


@pytest.mark.parametrize("name", ALL)
def test_R601_tables_are_data_with_dot_output(name):
    for m in _machines(name):
        assert m.initial in m.states and set(m.final) <= set(m.states)
        assert all(t.source in m.states and t.target in m.states for t in m.transitions)
        dot = machine_to_dot(m)
        assert dot.startswith(f'digraph "{m.name}"') and dot.count("->") == len(m.transitions)


@pytest.mark.parametrize("name", ALL)
def test_R601_graph_marks_the_tables_initial_and_final_states(name):
    """R601: each table's graph has its states as nodes, flagged initial / final as the table says."""
    for m in _machines(name):
        g = machine_to_graph(m)
        assert list(g.nodes) == list(m.states), m.name
        assert [s for s, d in g.nodes(data=True) if d["initial"]] == [m.initial], m.name
        assert {s for s, d in g.nodes(data=True) if d["final"]} == set(m.final), m.name
        assert {k: (u, v, d["event"]) for u, v, k, d in g.edges(keys=True, data=True)} == {
            k: (t.source, t.target, t.event) for k, t in enumerate(m.transitions)}, m.name


@pytest.mark.parametrize("name", ALL)
def test_R614_every_state_reachable_and_final_reachable_from_every_state(name):
    for m in _machines(name):
        g = machine_to_graph(m)
        assert set(nx.descendants(g, m.initial)) | {m.initial} == set(m.states), m.name
        for s in m.states:
            reach = nx.descendants(g, s) | {s}
            assert reach & set(m.final), f"{m.name}: no final state reachable from {s}"
        assert all(t.event for t in m.transitions)


@pytest.mark.parametrize("name", ALL)
def test_R614_module_rows_realize_exactly_the_global_rows(name):
    p = PROTOCOLS[name]
    realized = {t.realizes for m in p.modules for t in m.transitions if t.realizes}
    assert realized == {t.event for t in p.global_machine.transitions}


def test_R614_negative_control_unreachable_state_is_detected():
    bad = Machine("bad", ("A", "B", "C"), "A", ("B",), (Transition("A", "go", "B"),))
    g = machine_to_graph(bad)
    assert "C" not in nx.descendants(g, "A")


@pytest.mark.parametrize("name", ALL)
def test_R602_every_name_in_the_tables_is_bound(name):
    s = generate_scenario(2, 1, 0, area=Area(10, 10))
    from ostlab.refimpl.engine import RunOptions

    e = Engine(s, RunOptions(protocol=name))
    for module, rows in e.tables.items():
        for state_rows in rows.values():
            for t, ev, gd, act in state_rows:
                assert callable(ev) and (t.guard is None or callable(gd)) and (t.action is None or callable(act))


def test_R602_R003_unbound_name_is_an_interpreter_bug(monkeypatch):
    from ostlab.refimpl import protocols

    class Unbound(get_logic("ccp")):
        action_lift = None

    monkeypatch.setitem(protocols.LOGICS, "ccp", Unbound)
    with pytest.raises(InterpreterBug, match="no implementation for action 'lift'"):
        Engine(generate_scenario(2, 1, 0, area=Area(10, 10)))


def test_R603_R003_rows_fire_in_table_order_and_loops_are_bounded(monkeypatch):
    # a self-loop whose action does not falsify its event must be caught, not loop forever
    logic = get_logic("ccp")
    monkeypatch.setattr(logic, "action_broadcast_found", lambda self, a: None)
    with pytest.raises(InterpreterBug, match="fired"):
        run_scenario(generate_scenario(2, 4, 1, area=Area(10, 10)))


def test_R603_R604_every_reported_transition_is_a_table_row():
    sink = ListSink()
    run_scenario(generate_scenario(3, 5, 2, area=Area(30, 10)), sink=sink)
    machines = {m.name: m for m in CCP.modules} | {"agent": CCP.global_machine}
    rows = sink.of("fsa")
    assert rows
    for r in rows:
        assert machines[r["module"]].allows(r["from"], r["event"], r["to"]), r


def test_R605_projection_of_module_states():
    assert compute_global_state(CCP, "SEARCHING", "ANNOUNCING", "SWEEPING") == "SEARCHING"
    assert compute_global_state(CCP, "DONE", "AWAITING", "IDLE") == "SEARCHING"
    assert compute_global_state(CCP, "DONE", "SELECTING", "IDLE") == "SELECTING"
    assert compute_global_state(CCP, "DONE", "SCHEDULED", "IDLE") == "SELECTING"
    for st in ("DECISION", "HELPING", "WAITING", "MOVING", "FINISH"):
        assert compute_global_state(CCP, "DONE", "SCHEDULED", st) == st


def test_R605_global_transitions_follow_module_transitions():
    sink = ListSink()
    run_scenario(generate_scenario(3, 4, 5, area=Area(30, 10)), sink=sink)
    per_agent: dict[int, list[str]] = {}
    for r in sink.of("fsa"):
        if r["module"] == "agent":
            seq = per_agent.setdefault(r["agent"], ["SEARCHING"])
            assert seq[-1] == r["from"]
            seq.append(r["to"])
    for seq in per_agent.values():
        assert seq[-1] == "FINISH"
        assert [k for k, _ in itertools.groupby(seq)][:2] == ["SEARCHING", "SELECTING"]


def _rows(m):
    return {(t.source, t.event, t.target) for t in m.transitions}


def test_R610_ccp_global_fsa_is_fig2():
    m = CCP.global_machine
    assert m.states == ("SEARCHING", "SELECTING", "DECISION", "HELPING", "WAITING", "MOVING", "FINISH")
    assert _rows(m) == {
        ("SEARCHING", "object_found", "SEARCHING"), ("SEARCHING", "search_complete", "SEARCHING"),
        ("SEARCHING", "all_searched", "SELECTING"), ("SELECTING", "round_closed", "SELECTING"),
        ("SELECTING", "schedule_complete", "DECISION"), ("DECISION", "next_object", "HELPING"),
        ("DECISION", "all_finished", "FINISH"), ("HELPING", "reach", "WAITING"),
        ("WAITING", "enough_agents", "MOVING"), ("MOVING", "arrive", "DECISION")}


def test_R611_ccp_search_module():
    assert _rows(CCP.module("search")) == {("SEARCHING", "object_found", "SEARCHING"),
                                           ("SEARCHING", "search_complete", "DONE")}


def test_R612_ccp_comm_module():
    m = CCP.module("comm")
    assert _rows(m) == {("ANNOUNCING", "object_found", "ANNOUNCING"), ("ANNOUNCING", "search_complete", "AWAITING"),
                        ("AWAITING", "all_searched", "SELECTING"), ("SELECTING", "schedule_complete", "SCHEDULED"),
                        ("SELECTING", "round_closed", "SELECTING")}
    # the empty-replica check comes before the round close (table order, R603)
    assert [t.event for t in m.outgoing("SELECTING")] == ["schedule_complete", "round_closed"]


def test_R613_ccp_motion_module_and_activities():
    m = CCP.module("motion")
    assert _rows(m) == {("SWEEPING", "search_complete", "IDLE"), ("IDLE", "schedule_complete", "DECISION"),
                        ("DECISION", "next_object", "HELPING"), ("DECISION", "all_finished", "FINISH"),
                        ("HELPING", "reach", "WAITING"), ("WAITING", "enough_agents", "MOVING"),
                        ("MOVING", "arrive", "DECISION")}
    assert dict(m.activities) == {"SWEEPING": "sweep", "HELPING": "go_to_object", "MOVING": "carry"}
