"""Structural facts of every protocol's tables (R601-R605 for CCP; R1310-R1314, R1410-R1411, R1420,
R1425 for HCP and the CCP variants), checked for all protocols in ``PROTOCOLS`` alike."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest

from ostlab.refimpl.engine import Engine, RunOptions
from ostlab.refimpl.protocols import LOGICS
from ostlab.spec.machines import (
    PROTOCOLS,
    Machine,
    Transition,
    compute_global_state,
    machine_to_graph,
)
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

ALL = sorted(PROTOCOLS)


def get_structural_problems(machine: Machine) -> list[str]:
    """Every way ``machine`` breaks the structural rules: unreachable states, states that cannot
    reach a final state, unnamed events, rows naming states the machine does not have."""
    problems = []
    g = machine_to_graph(machine)
    for t in machine.transitions:
        if not t.event:
            problems.append(f"row {t} has no event")
        if t.source not in machine.states or t.target not in machine.states:
            problems.append(f"row {t} names an unknown state")
    reachable = nx.descendants(g, machine.initial) | {machine.initial}
    problems += [f"{s} unreachable" for s in machine.states if s not in reachable]
    for s in machine.states:
        if not any(f == s or nx.has_path(g, s, f) for f in machine.final):
            problems.append(f"no final state reachable from {s}")
    return problems


def _machines():
    for name in ALL:
        p = PROTOCOLS[name]
        for m in (p.global_machine, *p.modules):
            yield pytest.param(m, id=f"{name}-{m.name}")


@pytest.mark.parametrize("machine", list(_machines()))
def test_every_state_reachable_and_finish_reachable_and_events_named(machine):
    """R1310-R1313, R1410-R1411, R1420, R1425: every state is reachable from the initial one, a final
    state is reachable from every state, every row has a named event."""
    assert get_structural_problems(machine) == []


def test_structural_check_catches_broken_tables():
    """Negative control: a state nobody enters, a dead end and an unnamed event are all reported."""
    broken = Machine("broken", ("A", "B", "C", "F"), "A", ("F",),
                     (Transition("A", "go", "F"), Transition("A", "", "C"), Transition("B", "x", "F")))
    problems = get_structural_problems(broken)
    assert any("B unreachable" in p for p in problems)
    assert any("no final state reachable from C" in p for p in problems)
    assert any("has no event" in p for p in problems)


@pytest.mark.parametrize("name", ALL)
def test_every_name_is_bound(name):
    """R602, R1313: every event, guard, action and activity of a protocol's tables has an implementation."""
    assert name in LOGICS
    s = generate_scenario(agents=2, objects=1, seed=0, area=Area(10, 6))
    engine = Engine(s, RunOptions(protocol=name))  # binding raises InterpreterBug on a missing name
    logic = engine.logic
    p = PROTOCOLS[name]
    for m in p.modules:
        for t in m.transitions:
            for kind, n in (("event", t.event), ("guard", t.guard), ("action", t.action)):
                if n is not None:
                    assert (hasattr(logic, f"{kind}_{m.name}_{n}") or hasattr(logic, f"{kind}_{n}")), (m.name, kind, n)
        for _, activity in m.activities:
            assert hasattr(logic, f"activity_{activity}")


@pytest.mark.parametrize("name", ALL)
def test_realized_events_exist_in_the_global_machine(name):
    """R1314, R1425: a module row that realizes a global event names an event of the global FSA."""
    p = PROTOCOLS[name]
    global_events = set(p.global_machine.events)
    for m in p.modules:
        for t in m.transitions:
            if t.realizes is not None:
                assert t.realizes in global_events, (m.name, t)


@pytest.mark.parametrize("name", ["hcp", "ccp-batch"])
def test_projection_is_total(name):
    """R1314, R1425: every combination of module states projects onto a state of the global FSA."""
    p = PROTOCOLS[name]
    search, motion, comm = (p.module(n) for n in ("search", "motion", "comm"))
    for s, c, mo in itertools.product(search.states, comm.states, motion.states):
        assert compute_global_state(p, s, c, mo) in p.global_machine.states


def test_hcp_projection_follows_the_motion_module():
    """R1314: HCP's global state is the motion module's, with SWEEPING / RETURNING shown as SEARCHING
    and PAUSED as OFFERING."""
    p = PROTOCOLS["hcp"]
    assert compute_global_state(p, "SEARCHING", "LISTENING", "RETURNING") == "SEARCHING"
    assert compute_global_state(p, "DONE", "OFFERING", "PAUSED") == "OFFERING"
    assert compute_global_state(p, "DONE", "REQUESTING", "WAITING") == "WAITING"
