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
from ostlab.spec.errors import InputError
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
    """Fault: the channel loses the select messages of round 0 to agent 2."""

    def _file(self, c, m):
        if m[1] == "select" and m[3] == 2 and m[4][0] == 0:
            return
        super()._file(c, m)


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


def _first(model_cls, n, m, want, d=1, seeds=range(12), reduction="none"):
    for seed in seeds:
        s = build_instance(n, m, seed=seed, latency=d)
        report = explore(model_cls(s, max_delay=d), reduction=reduction)
        if report.verdict == want:
            return s, report
    raise AssertionError(f"{model_cls.__name__} never showed {want}")


REDUCTIONS = pytest.mark.parametrize("reduction", ["none", "por"])


@REDUCTIONS
def test_R1705_R1718_lost_selection_inconsistency_found(reduction):
    s, report = _first(LossyCCPModel, 3, 2, "consistency", reduction=reduction)
    assert any(a[0] == "deliver" and a[1][1] == "select" and a[1][3] == 2 for a in report.path)
    assert "replicas of agents" in report.violation.message


@REDUCTIONS
def test_R1705_R1718_own_position_tie_break_inconsistency_found(reduction):
    s, report = _first(OwnFirstModel, 3, 2, "consistency", reduction=reduction)
    assert report.violation.kind == "consistency"


@REDUCTIONS
def test_R1705_R1718_off_by_one_carry_cost_timing_found(reduction):
    s, report = _first(CarryPlusOneModel, 2, 1, "timing", reduction=reduction)
    assert "predicts finish" in report.violation.message and report.exit_code == 14


@REDUCTIONS
def test_R1705_R1718_lift_with_one_agent_too_few_safety_found(reduction):
    s, report = _first(OneTooFewModel, 2, 2, "safety", reduction=reduction)
    assert "needs" in report.violation.message and report.exit_code == 11


@pytest.mark.parametrize("model_cls,n,m,want", [(OwnFirstModel, 3, 2, "consistency"), (CarryPlusOneModel, 2, 1, "timing"),
                                               (OneTooFewModel, 2, 2, "safety"), (LossyCCPModel, 3, 2, "consistency")])
def test_R1718_every_negative_control_gives_the_same_verdict_with_and_without_reduction(model_cls, n, m, want):
    """R1718: on R1709's negative controls with delays 1..2, por reports what the full search reports."""
    seen = set()
    for seed in range(6):
        s = build_instance(n, m, seed=seed, latency=2)
        full = explore(model_cls(s, max_delay=2)).verdict
        assert explore(model_cls(s, max_delay=2), reduction="por").verdict == full, (model_cls.__name__, seed)
        seen.add(full)
    assert want in seen


def test_R1704_R1706_inconsistent_order_deadlock_found_with_its_shortest_counterexample():
    s, report = _first(ReversedOrderModel, 2, 2, "deadlock", seeds=range(40))
    assert _first(ReversedOrderModel, 2, 2, "deadlock", seeds=range(40), reduction="por")[1].verdict == "deadlock"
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
    (("--agents", "2", "--objects", "9"), "--objects"),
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


# -- the search engine's options and report (R1717-R1723) -----------------------------------------

class _Result:
    def __init__(self, r):
        self.returncode, self.stdout, self.stderr = r.exit_code, r.stdout, r.stderr


def invoke(*args):
    """``ostlab ARGS`` in this process (the subprocess ``cli`` fixture costs a second a call)."""
    from click.testing import CliRunner

    from ostlab.cli import cli as ostlab_cli

    return _Result(CliRunner().invoke(ostlab_cli, list(args), prog_name="ostlab"))


def test_R1719_fingerprints_find_the_exact_states_and_state_their_collision_bound():
    """R1719: 64-bit fingerprints visit the same states as the exact set here; the bound is n(n-1)/2^65."""
    from ostlab.properties._search import compute_collision_bound, compute_fingerprint

    for protocol in sorted(MODELS):
        s = build_instance(3, 2, seed=0, latency=2)
        exact = explore(make_model(protocol, s, 2))
        fp = explore(make_model(protocol, s, 2), visited="fingerprint")
        assert (fp.distinct, fp.generated, fp.terminal, fp.verdict) == \
            (exact.distinct, exact.generated, exact.terminal, exact.verdict)
        assert fp.collision_bound == fp.distinct * (fp.distinct - 1) / 2 ** 65 and exact.collision_bound is None
    assert compute_collision_bound(10 ** 7) < 3e-6
    assert compute_fingerprint((1, 2, 3)) == compute_fingerprint((1, 2, 3)) != compute_fingerprint((1, 2, 4))


def test_R1720_bounds_stop_cleanly_with_exit_4_and_name_the_bound():
    """R1720: --max-states, --max-seconds and --max-memory end in `incomplete` (exit 4), never a traceback."""
    base = ("check", "-n", "4", "-m", "4", "--max-delay", "2")
    for extra, said in ((("--max-states", "500"), "state limit 500"), (("--max-seconds", "0.2"), "time limit"),
                        (("--max-memory", "1M"), "memory limit")):
        r = invoke(*base, *extra)
        assert r.returncode == 4 and said in r.stdout and "incomplete" in r.stdout, (extra, r.stdout, r.stderr)
    data = json.loads(invoke(*base, "--max-seconds", "0.2", "--json").stdout)
    assert data["verdict"] == "incomplete" and data["stopped"] == "seconds"
    bad = invoke(*base, "--max-memory", "lots")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--max-memory" in bad.stderr
    ref = invoke(*base, "--engine", "reference", "--reduction", "por")
    assert ref.returncode == 2 and "--engine" in ref.stderr


def test_R1720_memory_exhaustion_is_one_line_exit_2(monkeypatch):
    """R1707, R1720: a MemoryError before --max-memory stopped the search is a one-line error, exit 2."""
    from click.testing import CliRunner

    import ostlab.properties as props
    from ostlab.cli import cli as ostlab_cli

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(props, "explore", exhausted)
    import ostlab.commands.properties as cmd

    monkeypatch.setattr(cmd, "explore", exhausted)
    r = CliRunner().invoke(ostlab_cli, ["check", "-n", "2", "-m", "2"], prog_name="ostlab")
    assert r.exit_code == 2 and "ran out of memory" in r.output and "--max-memory" in r.output
    assert "Traceback" not in r.output and r.output.strip().count("\n") == 0


def test_R1721_R1718_the_report_gives_rate_memory_and_the_reduction():
    """R1721: the text and JSON reports carry the rate, peak memory, memory per state and por's figures."""
    r = invoke("check", "-n", "3", "-m", "3", "--max-delay", "2", "--reduction", "por")
    assert r.returncode == 0
    for said in ("distinct states/s", "peak", "bytes a state", "reduction  por:", "not taken", "passed through"):
        assert said in r.stdout, said
    data = json.loads(invoke("check", "-n", "3", "-m", "3", "--max-delay", "2", "--reduction", "por", "--json",
                             "--timings").stdout)
    assert data["reduction"] == "por" and data["engine"] == "compact" and data["timings"]["peak_memory_bytes"] > 0
    assert 0 < data["actions_pruned"] < data["actions_enabled"] and data["timings"]["states_per_second"] > 0
    full = json.loads(invoke("check", "-n", "3", "-m", "3", "--max-delay", "2", "--json").stdout)
    assert full["states_distinct"] > data["states_distinct"] and full["verdict"] == data["verdict"] == "ok"
    assert "actions_pruned" not in full


def test_R1721_memory_per_state_counts_every_distinct_state_passed_through_too(monkeypatch):
    """R1721, R1718: bytes a state are the memory the search added over every distinct state, those por passes
    through without storing included (the resident memory made deterministic here)."""
    import ostlab.properties._search as search

    calls = []

    def memory() -> int:
        calls.append(None)
        return 10**6 if len(calls) == 1 else 10**6 + 3_000_000

    monkeypatch.setattr(search, "get_memory_bytes", memory)
    s = build_instance(3, 3, seed=0, latency=2)
    report = explore(CCPModel(s, max_delay=2), reduction="por")
    assert report.verdict == "ok" and report.passed > 0 and report.distinct == report.stored + report.passed
    assert report.memory_per_state == 3_000_000 / report.distinct


def test_R2215_the_reference_search_reports_progress_every_4096_states_and_runs_without_it():
    """R1706, R2215: ``progress`` is called with the distinct states every 4,096 new ones (here 5,734 states),
    and a search without it runs the same (the callback is optional, not called every state)."""
    s = build_instance(3, 3, seed=0, latency=3)
    calls: list[int] = []
    with_progress = explore(CCPModel(s, max_delay=3), engine="reference", progress=calls.append)
    assert with_progress.distinct > 4096 and calls == list(range(4096, with_progress.distinct + 1, 4096))
    quiet = explore(CCPModel(s, max_delay=3), engine="reference")
    assert (quiet.verdict, quiet.distinct) == (with_progress.verdict, with_progress.distinct)


def test_R1706_a_report_counts_from_zero_and_its_search_fills_every_count():
    """R1706: a report (public as ostlab.properties.CheckReport) starts with nothing generated,
    distinct, deep, terminal or stepped and the verdict ok; the search counts up from there (the
    reference engine adds to generated and terminal, and raises depth and the largest step to the
    deepest and latest state it reached) and sets the distinct states it found."""
    from ostlab.properties import CheckReport

    fresh = CheckReport("ccp", 2, 2, 1, 1).to_json()
    assert {k: fresh[k] for k in ("states_generated", "states_distinct", "depth", "max_step", "terminal_states",
                                  "verdict")} == {"states_generated": 0, "states_distinct": 0, "depth": 0,
                                                  "max_step": 0, "terminal_states": 0, "verdict": "ok"}
    s = build_instance(1, 1, seed=0, latency=1)
    for engine in ("reference", "compact"):
        report = explore(CCPModel(s, max_delay=1), engine=engine)
        assert report.verdict == "ok" and report.terminal >= 1 and report.distinct > report.depth > 0
        # the largest step reached: the object is carried over steps, each action advancing at most one
        assert 0 < report.max_step <= report.depth
        assert report.generated >= report.distinct - 1  # every state but the first was generated


def test_R1707_R1718_larger_instances_are_checked_with_reduction():
    """R1707: N, M up to 8; CCP on N = M = 5, D = 2 completes with por (R1723's target instance)."""
    r = invoke("check", "-n", "5", "-m", "5", "--max-delay", "2", "--reduction", "por", "--json")
    data = json.loads(r.stdout)
    assert r.returncode == 0 and data["verdict"] == "ok" and data["terminal_states"] >= 1
    assert invoke("check", "-n", "9", "-m", "1").returncode == 2


def test_R1718_a_reduced_counterexample_is_a_valid_path_rechecked_by_the_model():
    """R1713, R1718: a counterexample found with por replays action by action through the model."""
    from ostlab.properties import recheck_path

    s = build_instance(3, 3, seed=0, latency=1)
    report = explore(CCPModel(s, max_delay=2, latency=1), reduction="por")
    events, bad, problem = recheck_path(CCPModel(s, max_delay=2, latency=1), report.path)
    assert report.verdict == "consistency" and problem is None and bad is not None and bad.kind == "consistency"


def test_R1717_objects_are_not_interchangeable_their_ids_order_the_decisions():
    """R1717: relabelling objects changes the schedule beyond the relabelling, so no symmetry reduction."""
    from dataclasses import replace

    from ostlab.spec.scenario import Scenario

    differs = 0
    for seed in range(6):
        s = build_instance(3, 3, seed=seed, latency=1)
        flipped = replace(s, objects=tuple(replace(o, id=len(s.objects) - 1 - o.id) for o in reversed(s.objects)))
        assert isinstance(flipped, Scenario)
        plans = []
        for scen in (s, flipped):
            report = explore(CCPModel(scen, max_delay=1))
            events = replay_path(CCPModel(scen, max_delay=1), report.witness)
            by_place = {}
            for t, _, r in events:
                if t == "decision":
                    loc = scen.objects[[o.id for o in scen.objects].index(r["opt"])].location
                    by_place[loc] = (tuple(r["assigned"]), r["start"], r["finish"])
            plans.append(by_place)
        differs += plans[0] != plans[1]
    assert differs >= 1


def test_R1723_the_benchmark_runs_the_engines_side_by_side(capsys):
    """R1723: `ostlab bench properties --checker-only` prints the reference and compact rates and their ratio."""
    from ostlab.bench.properties import print_checker_targets

    def run(args):
        r = invoke("check", *args, "--json", "--timings", "--no-progress")
        assert r.returncode in (0, 4), r.stderr
        return json.loads(r.stdout)

    print_checker_targets(quick=True, repeat=1, speed=["-n", "2", "-m", "2", "--max-delay", "2"],
                          reach=[("ccp", 3, 3, 2, ())], grid=[2, 3], run=run)
    out = capsys.readouterr().out
    for said in ("side by side", "reference", "ratio_to_reference", "reduction factor", "reach with --reduction por",
                 "growth of the reduced state space", "x per added agent"):
        assert said in out, said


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


@pytest.mark.parametrize("extra", [{"reduction": "por"}, {"visited": "fingerprint"}, {"collect": True}])
def test_R1716_the_reference_engine_takes_only_the_exact_unreduced_search(extra):
    """R1716: the reference engine is the plain search over frozen configurations: each of a reduction, fingerprints
    or state collection alone is refused (one line naming --engine), not silently ignored."""
    model = CCPModel(build_instance(2, 1, seed=0, latency=1), max_delay=1)
    with pytest.raises(InputError, match="reference engine") as err:
        explore(model, engine="reference", **extra)
    assert err.value.field == "--engine"
    # negative control: the same options on the compact engine are accepted
    assert explore(CCPModel(build_instance(2, 1, seed=0, latency=1), max_delay=1), **extra).verdict == "ok"
