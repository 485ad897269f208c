"""The model checker (SPEC.md chapter 17): CCP is deadlock-free and consistent in every explored
state of the CI configurations, and each violation kind is found in a deliberately wrong model.
"""

from __future__ import annotations

import json

import pytest

from ostlab.properties import (
    EXIT_CODES,
    MODELS,
    CCPModel,
    build_instance,
    check_all,
    check_deadlock_freedom,
    explore,
    replay_path,
)
from ostlab.spec.coordination import Assignment, compute_assigned_agents, compute_threshold, get_reach_cost
from ostlab.spec.world import get_distance

#: R1709: the configurations CI checks exhaustively (N, M, max delay).
CI_CONFIGS = [(1, 2, 1), (2, 2, 1), (2, 2, 2), (2, 3, 2), (3, 2, 1), (3, 3, 1), (3, 2, 2)]


def make_model(protocol: str, scenario, d: int):
    """R1709: ccp-batch is checked with batches of one object, so every found object starts a batch."""
    if protocol == "ccp-batch":
        return MODELS[protocol](scenario, max_delay=d, batch_size=1)
    return MODELS[protocol](scenario, max_delay=d)


@pytest.mark.parametrize("protocol", sorted(MODELS))
@pytest.mark.parametrize("n,m,d", CI_CONFIGS)
def test_R1709_ccp_is_deadlock_free_and_consistent_in_every_explored_state(protocol, n, m, d):
    """R1702-R1706, R1709: every reachable state is violation-free and every path terminates."""
    if protocol == "ccp-batch" and (n, m, d) == (3, 2, 2):
        pytest.skip("4,558 states: covered by `ostlab bench properties`, too slow for the CI budget")
    s = build_instance(n, m, seed=0, latency=d)
    report = explore(make_model(protocol, s, d))
    assert report.verdict == "ok", report.violation
    assert report.terminal >= 1 and report.distinct > report.depth  # it did branch, and did finish


@pytest.mark.parametrize("protocol", sorted(MODELS))
def test_R1706_a_terminal_path_of_every_model_satisfies_every_trace_predicate(protocol):
    s = build_instance(3, 3, seed=1, latency=2)
    report = explore(make_model(protocol, s, 2))
    events = replay_path(make_model(protocol, s, 2), report.witness)
    assert events[-1][2]["protocol"] == protocol
    assert {k: v for k, v in check_all(events, s).items() if v} == {}


def test_R1701_the_coordinator_model_decides_only_at_the_coordinator():
    s = build_instance(3, 2, seed=0, latency=1)
    report = explore(MODELS["ccp-coordinator"](s, max_delay=1))
    events = replay_path(MODELS["ccp-coordinator"](s, max_delay=1), report.witness)
    assert {r["agent"] for t, _, r in events if t == "decision"} == {0}
    selects = [r for t, _, r in events if t == "message_sent" and r["kind"] == "select"]
    assert selects and all(r["to"] == [0] for r in selects)


def test_R1702_delays_and_orders_multiply_the_states():
    """R1702: more delay choices give strictly more distinct states than the fixed-latency run."""
    s1 = build_instance(2, 2, seed=0, latency=2)
    fixed = explore(CCPModel(s1, max_delay=1, latency=2))
    free = explore(CCPModel(s1, max_delay=2, latency=2))
    assert fixed.verdict == free.verdict == "ok" and free.distinct > fixed.distinct


def test_R1706_a_complete_path_satisfies_every_trace_predicate():
    """R1706: a terminal path of the model, as events, passes chapter 16's predicates."""
    for seed in range(3):
        s = build_instance(3, 3, seed=seed, latency=2)
        report = explore(CCPModel(s, max_delay=2))
        events = replay_path(CCPModel(s, max_delay=2), report.witness)
        assert report.witness and {k: v for k, v in check_all(events, s).items() if v} == {}


def test_R1702_latency_below_the_delay_bound_breaks_consistency():
    """R1702: CCP assumes every message arrives within its latency; a slower channel splits replicas."""
    s = build_instance(3, 3, seed=0, latency=1)
    report = explore(CCPModel(s, max_delay=2, latency=1))
    assert report.verdict == "consistency" and report.exit_code == EXIT_CODES["consistency"] == 12


# -- test-only mutants of the model --------------------------------------------------------------

class LossyCCPModel(CCPModel):
    """Fault: the channel may lose one ``select`` delivery (once per path)."""

    def actions(self, state):
        out = super().actions(state)
        if state[1] == 0 and state[7] == 0:
            out += [("lose", m) for m in sorted(set(state[3])) if m[1] == "select"]
        return out

    def apply(self, state, action):
        if action[0] != "lose":
            return super().apply(state, action)
        inflight = list(state[3])
        inflight.remove(action[1])
        return state[:3] + (tuple(inflight),) + state[4:7] + (1,), None


class OwnFirstModel(CCPModel):
    """Wrong R705: among equal reach costs, the deciding agent ranks itself first."""

    def compute_assignment(self, state, opt, a):
        obj = state.objects[opt]
        ranked = sorted(state.cost, key=lambda j: (get_reach_cost(state, opt, j), j != a.id, j))
        agents = tuple(sorted(ranked[:obj.agents_needed]))
        start = compute_threshold(state, opt)
        return _assign(state, opt, agents, start, start + get_distance(obj.location, obj.destination))


class CarryPlusOneModel(CCPModel):
    """Wrong R705: the replica's carry cost is one step too long."""

    def compute_assignment(self, state, opt, a):
        obj = state.objects[opt]
        start = compute_threshold(state, opt)
        return _assign(state, opt, compute_assigned_agents(state, opt), start,
                       start + get_distance(obj.location, obj.destination) + 1)


class OneTooFewModel(CCPModel):
    """Wrong R803: the executor lifts an object with one agent fewer than it needs."""

    def event_enough_agents(self, c, a):
        pos, lifted, moved, delivered = c["objects"][a.target]
        o = self.objects[a.target]
        return not delivered and pos == o.location and c["committed"][a.target] >= o.agents_needed - 1


class ReversedOrderModel(CCPModel):
    """Wrong R706: agent 1 executes its tasks in reverse schedule order."""

    def action_adopt_schedule(self, c, a):
        super().action_adopt_schedule(c, a)
        if a.id == 1:
            a.tasks = tuple(reversed(a.tasks))


def _assign(state, opt, agents, start, finish):
    for j in agents:
        state.cost[j], state.location[j] = finish, state.objects[opt].destination
    state.unscheduled.remove(opt)
    x = Assignment(opt, agents, start, finish)
    state.assignments.append(x)
    return x


def _first(model_cls, n, m, want, d=1, seeds=range(12)):
    for seed in seeds:
        s = build_instance(n, m, seed=seed, latency=d)
        report = explore(model_cls(s, max_delay=d))
        if report.verdict == want:
            return s, report
    raise AssertionError(f"{model_cls.__name__} never showed {want}")


def test_R1705_lost_selection_inconsistency_found():
    s, report = _first(LossyCCPModel, 3, 2, "consistency")
    assert any(a[0] == "lose" for a in report.path)
    assert "replicas of agents" in report.violation.message


def test_R1705_own_position_tie_break_inconsistency_found():
    s, report = _first(OwnFirstModel, 3, 2, "consistency")
    assert report.violation.kind == "consistency"


def test_R1705_off_by_one_carry_cost_timing_found():
    s, report = _first(CarryPlusOneModel, 2, 1, "timing")
    assert "predicts finish" in report.violation.message and report.exit_code == 14


def test_R1705_lift_with_one_agent_too_few_safety_found():
    s, report = _first(OneTooFewModel, 2, 2, "safety")
    assert "needs" in report.violation.message and report.exit_code == 11


def test_R1704_R1706_inconsistent_order_deadlock_found_with_its_shortest_counterexample():
    s, report = _first(ReversedOrderModel, 2, 2, "deadlock", seeds=range(40))
    assert report.exit_code == 10 and "waits at object" in report.violation.message
    # the counterexample, as a trace, shows the wait-for cycle to chapter 16's predicate
    events = replay_path(ReversedOrderModel(s, max_delay=1), report.path, report.violation)
    found = check_deadlock_freedom(events, s)
    assert any("wait-for cycle" in v.message and v.agents == (0, 1) for v in found)
    # shortest: no path with fewer actions reaches a deadlock (BFS explores by length)
    assert len(report.path) <= report.depth + 1


# -- the command ----------------------------------------------------------------------------------

def test_R1707_check_command_exit_codes_and_report(cli, tmp_path):
    ok = cli("check", "--agents", "2", "--objects", "2", "--max-delay", "2", "--json")
    assert ok.returncode == 0, ok.stderr
    data = json.loads(ok.stdout)
    assert data["verdict"] == "ok" and data["states_distinct"] > 0 and data["depth"] > 0
    cx = tmp_path / "cx.jsonl"
    bad = cli("check", "--agents", "3", "--objects", "3", "--max-delay", "2", "--latency", "1",
              "--counterexample", str(cx))
    assert bad.returncode == 12 and "consistency" in bad.stdout and cx.exists()
    replayed = cli("check-trace", str(cx), "--property", "schedule-consistency")
    assert replayed.returncode == 1 and "R1622" in replayed.stdout


@pytest.mark.parametrize("args,field", [
    (("--agents", "9", "--objects", "1"), "--agents"),
    (("--agents", "2", "--objects", "7"), "--objects"),
    (("--agents", "2", "--objects", "1", "--deadlock", "priority"), "--deadlock"),
    (("--agents", "2", "--objects", "1", "--protocol", "hcp", "--deadlock", "maybe"), "--deadlock"),
    (("--agents", "2", "--objects", "1", "--max-delay", "0"), "--max-delay"),
])
def test_R1707_bad_check_options_are_one_line_errors(cli, args, field):
    r = cli("check", *args)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and field in r.stderr


def test_R1701_models_bind_every_name_of_their_tables_and_unknown_protocols_are_refused():
    from ostlab.properties import get_model
    from ostlab.spec.errors import InputError

    model = CCPModel(build_instance(2, 1), max_delay=1)
    for machine in model.protocol.modules:
        for row in machine.transitions:
            for kind, name in (("event", row.event), ("guard", row.guard), ("action", row.action)):
                assert name is None or model._bind(kind, name, machine.name) is not None
    with pytest.raises(InputError, match="no model for protocol"):
        get_model("no-such-protocol")


def test_R1703_delivery_order_does_not_make_distinct_states():
    """R1703: two deliveries in either order reach the same (equal, hashable) state."""
    s = build_instance(3, 0, seed=0, latency=2)
    model = CCPModel(s, max_delay=2)
    state = model.initial()
    while not [a for a in model.actions(state) if a[0] == "deliver"]:
        state, _ = model.apply(state, model.actions(state)[-1])
    first, second = [a for a in model.actions(state) if a[0] == "deliver"][:2]
    one = model.apply(model.apply(state, first)[0], second)[0]
    two = model.apply(model.apply(state, second)[0], first)[0]
    assert one == two and hash(one) == hash(two) and one[0] == state[0]


def test_R1708_checked_instances_are_small_and_regular():
    s = build_instance(3, 2, seed=4)
    assert (s.area.width, s.area.height) == (9, 3) and s.partition_shape == (3, 1)
    from ostlab.spec.termination import get_search_end

    assert [get_search_end(s, j) for j in range(3)] == [1, 4, 7]
    assert all(o.agents_needed <= 3 for o in s.objects) and len(s.objects) == 2


def test_R1701_the_batch_model_coordinates_in_batches_during_search():
    s = build_instance(3, 3, seed=0, latency=1)
    report = explore(make_model("ccp-batch", s, 1))
    events = replay_path(make_model("ccp-batch", s, 1), report.witness)
    first_schedule = min(st for t, st, r in events if t == "schedule")
    last_search_done = max(st for t, st, r in events if t == "message_sent" and r["kind"] == "search_done")
    assert report.verdict == "ok" and first_schedule < last_search_done  # a batch ended before the search did


def test_R1706_reports_and_counterexamples_are_identical_across_processes(cli, tmp_path):
    """R1706: the same check gives the same JSON report and the same counterexample bytes."""
    outs = []
    for seed in ("0", "4242"):
        cx = tmp_path / f"cx{seed}.mcap"
        r = cli("check", "-n", "3", "-m", "2", "--max-delay", "2", "--latency", "1", "--json",
                "--counterexample", str(cx), env={"PYTHONHASHSEED": seed})
        assert r.returncode == 12, r.stderr
        data = json.loads(r.stdout)
        outs.append((data.pop("counterexample") and r.stdout.replace(str(cx), "CX"), cx.read_bytes()))
    assert outs[0] == outs[1]


# -- HCP (chapter 13) ----------------------------------------------------------------------------

R1333_SCENARIO = {"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
                  "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                              {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]}


def _min_depth_of(model, kind: str) -> int | None:
    """An independent layer-by-layer search: the fewest actions to a state showing ``kind``."""
    layer, seen, depth = {model.initial()}, set(), 0
    while layer:
        for s in layer:
            end = model.is_terminal(s)
            if end is not True and end is not False and end.kind == kind:
                return depth
        seen |= layer
        nxt = set()
        for s in layer:
            if model.is_terminal(s) is not False:
                continue
            for a in model.actions(s):
                t, bad = model.apply(s, a)
                if bad is not None and bad.kind == kind:
                    return depth + 1
                if t not in seen:
                    nxt.add(t)
        layer, depth = nxt, depth + 1
    return None


def test_R1709_hcp_without_deadlock_handling_deadlocks_with_its_shortest_counterexample():
    """R1333, R1704, R1706: `none` deadlocks (a wait-for cycle); BFS gives the shortest path."""
    from ostlab.spec.scenario import parse_scenario

    s = parse_scenario(R1333_SCENARIO)
    report = explore(MODELS["hcp"](s, max_delay=1, deadlock="none"))
    assert report.verdict == "deadlock" and report.exit_code == 10
    assert "wait-for cycle [0, 1]" in report.violation.message
    assert len(report.path) == _min_depth_of(MODELS["hcp"](s, max_delay=1, deadlock="none"), "deadlock")
    events = replay_path(MODELS["hcp"](s, max_delay=1, deadlock="none"), report.path, report.violation)
    assert any(v.agents == (0, 1) and "help wait-for cycle" in v.message for v in check_deadlock_freedom(events, s))
    waiting = [r for t, _, r in events if t == "fsa" and r["module"] == "agent" and r["to"] == "WAITING"]
    assert {r["agent"] for r in waiting} == {0, 1}


@pytest.mark.parametrize("scheme", ["priority", "timeout"])
def test_R1709_hcp_with_deadlock_handling_terminates_on_every_path(scheme):
    from ostlab.spec.scenario import parse_scenario

    s = parse_scenario(R1333_SCENARIO)
    report = explore(MODELS["hcp"](s, max_delay=1, deadlock=scheme))
    assert report.verdict == "ok" and report.terminal >= 1
    events = replay_path(MODELS["hcp"](s, max_delay=1, deadlock=scheme), report.witness)
    assert {k: v for k, v in check_all(events, s).items() if v} == {}


def test_R1707_check_hcp_from_a_scenario_file(cli, tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(R1333_SCENARIO))
    r = cli("check", "--protocol", "hcp", "--deadlock", "none", "--scenario", str(path),
            "--counterexample", str(tmp_path / "cx.mcap"))
    assert r.returncode == 10 and "wait-for cycle [0, 1]" in r.stdout and (tmp_path / "cx.mcap").exists()
    bad = cli("check", "--protocol", "hcp", "--deadlock", "sometimes", "--scenario", str(path))
    assert bad.returncode == 2 and "--deadlock" in bad.stderr
    both = cli("check", "--scenario", str(path), "--agents", "2")
    assert both.returncode == 2 and "--scenario" in both.stderr


def test_R1712_a_path_with_one_malformed_action_is_refused():
    from ostlab.properties._checker import parse_path_json
    from ostlab.spec.errors import InputError

    assert parse_path_json([["step"], ["deliver", [1, 2]]]) == [("step",), ("deliver", (1, 2))]
    for bad in ([["step"], 5], [["step"], []], [["step"], [3]], {"a": 1}):
        with pytest.raises(InputError, match="each an array starting with its kind"):
            parse_path_json(bad)


def test_R1421_the_batch_model_counts_objects_already_batched_as_announced():
    """R1421 in the model (R1701's bindings): K announced objects not yet batched start a batch, also
    after an earlier batch took some (announced = unbatched + batched)."""
    from types import SimpleNamespace

    from ostlab.properties._model import CCPBatchModel

    model = CCPBatchModel.__new__(CCPBatchModel)
    model.latency, model.batch_size = 1, 2
    model._announced = lambda a: {0: 0, 1: 0, 2: 0, 3: 0}
    model.event_all_searched = lambda c, a: False
    assert model.event_batch_due({"t": 5}, SimpleNamespace(extra={"batched": [0, 1]})) is True
    assert model.event_batch_due({"t": 5}, SimpleNamespace(extra={"batched": [0, 1, 2]})) is False
