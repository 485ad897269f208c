"""Large fleets on the fast engine: incremental shared rounds, skipped lockstep rounds, progress (R1953-R1955)."""

from __future__ import annotations

import random

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from ostlab.cli import cli
from ostlab.refimpl.fast import engine as fastengine
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast.coord import SharedRounds, SmallRounds
from ostlab.refimpl.fast.engine import FastCCPLogic, run_scenario_fast
from ostlab.spec.coordination import (
    CoordinationState,
    Problem,
    ProblemAgent,
    ProblemObject,
    compute_opt,
    compute_selection,
    compute_threshold,
    process_assignment,
)
from ostlab.spec.events import ListSink
from ostlab.spec.scenario import dump_scenario, generate_scenario, get_owners
from ostlab.spec.search import compute_subareas
from ostlab.spec.world import Area


@st.composite
def fleets(draw, min_agents=1, max_agents=40, min_objects=1, max_objects=40, max_side=12):
    """(keys, base cost, agent cells): a coordination start of R702-R703 on a small grid (ties are common)."""
    side = draw(st.integers(2, max_side))
    cells = st.tuples(st.integers(0, side - 1), st.integers(0, side - 1))
    n = draw(st.integers(min_agents, max_agents))
    keys = draw(st.lists(st.tuples(cells, cells, st.integers(1, min(n, 10))).filter(lambda t: t[0] != t[1]),
                         min_size=min_objects, max_size=max_objects, unique=True))
    keys = sorted((a[0], a[1], b[0], b[1], k) for a, b, k in keys)
    base = draw(st.one_of(st.integers(0, 30), st.lists(st.integers(0, 30), min_size=n, max_size=n)))
    return keys, base, draw(st.lists(cells, min_size=n, max_size=n))


def get_spec_rounds(keys, base, cells, moves=8) -> list[tuple]:
    """R704-R705 by the spec, round by round: (selections, opt, threshold, assigned, start, finish)."""
    n = len(cells)
    costs = base if isinstance(base, list) else [base] * n
    problem = Problem.build([ProblemObject(i, k[:2], k[2:4], k[4]) for i, k in enumerate(keys)],
                            [ProblemAgent(j, cells[j], costs[j]) for j in range(n)], moves=moves)
    state = CoordinationState.from_problem(problem)
    out = []
    while state.unscheduled:
        sel = [compute_selection(state, j) for j in state.agent_ids]
        opt = compute_opt(state, sel)
        th = compute_threshold(state, opt)
        a = process_assignment(state, opt)
        out.append((sel, opt, th, a.agents, a.start, a.finish))
    return out


def get_shared_rounds(keys, base, cells, cls=SharedRounds, moves=8) -> list[tuple]:
    g = cls(keys, base, cells, len(cells), moves)
    out = []
    for k in range(len(keys)):
        ballot, opt, th, agents, start, finish = g.get_round(k)
        assert ballot == [(j, keys[s]) for j, s in enumerate(g.selections[k])]
        out.append((g.selections[k], opt, th, agents, start, finish))
    return out


@given(fleets())
def test_shared_rounds_equal_the_spec_round_by_round_R1953(fleet):
    """R1953: every round's selections, Opt, M_Opt, agents, start and finish are R704-R705's."""
    assert get_shared_rounds(*fleet) == get_spec_rounds(*fleet)


@given(fleets(max_agents=12, max_objects=20))
def test_shared_rounds_equal_the_spec_with_four_moves_R1953(fleet):
    """R1953 in the 4-neighbour world (R106: Manhattan distances)."""
    assert get_shared_rounds(*fleet, moves=4) == get_spec_rounds(*fleet, moves=4)


@settings(max_examples=10)
@given(fleets(min_agents=60, max_agents=120, min_objects=30, max_objects=80, max_side=30))
def test_shared_rounds_equal_the_spec_at_larger_n_R1953(fleet):
    """R1953 at N up to 120 (many selected objects, many cached top sets)."""
    assert get_shared_rounds(*fleet) == get_spec_rounds(*fleet)


class _StaleRounds(SharedRounds):
    """A deliberately wrong variant: a threshold once computed is trusted forever (R1503 ignored)."""

    def _is_clean(self, i: int) -> bool:
        return self._computed_at[i] >= 0


def _count_caught(rounds_class: type, seeds: int, agents: int, side: int, objects: int) -> int:
    """How many random groups (up to ``agents`` agents, ``objects`` objects on a ``side`` square) give
    rounds of ``rounds_class`` that differ from the spec's, round by round."""
    caught = 0
    for seed in range(seeds):
        r = random.Random(seed)
        n, w = r.randint(2, agents), r.randint(3, side)
        keys = sorted({(r.randrange(w), r.randrange(w), r.randrange(w), r.randrange(w), r.randint(1, n))
                       for _ in range(r.randint(2, objects))})
        keys = [k for k in keys if k[:2] != k[2:4]]
        cells = [(r.randrange(w), r.randrange(w)) for _ in range(n)]
        if keys and get_shared_rounds(keys, 0, cells, rounds_class) != get_spec_rounds(keys, 0, cells):
            caught += 1
    return caught


def test_negative_control_stale_thresholds_are_caught_R1953():
    """Negative control: the round-by-round comparison catches a cache that is never invalidated."""
    assert _count_caught(_StaleRounds, seeds=200, agents=8, side=8, objects=15) > 0


def _count_round_steps(monkeypatch) -> list[int]:
    calls = []
    real = FastCCPLogic.process_round_step

    def counted(self, due):
        done = real(self, due)
        calls.append(done)
        return done

    monkeypatch.setattr(FastCCPLogic, "process_round_step", counted)
    return calls


@pytest.mark.parametrize("latency", [1, 3])
def test_lockstep_rounds_are_skipped_without_a_sink_R1954(monkeypatch, latency):
    """R1954: without a sink the lockstep rounds are jumped over; the summary is the step engine's."""
    s = generate_scenario(5, 40, 3, area=Area(40, 20), latency=latency)
    o = RunOptions(protocol="ccp")
    reference = run_scenario(s, o).summary
    calls = _count_round_steps(monkeypatch)
    sink = ListSink()
    assert run_scenario_fast(s, o, sink).summary == reference
    with_sink = sum(calls)
    calls.clear()
    assert run_scenario_fast(s, o).summary == reference
    assert with_sink == 39 and sum(calls) == 1  # rounds 0..38 of 40 close by R1907; without a sink 1..38 jump


def test_budget_inside_the_skipped_rounds_R1954():
    """R1954: a budget that ends the run during coordination ends it at the same step, same summary."""
    s = generate_scenario(4, 30, 5, area=Area(30, 12))
    start = run_scenario(s, RunOptions()).summary["coordination_start"]
    for budget in (start + 3, start + 30 + 7, start + 30 + 29):
        o = RunOptions(protocol="ccp", budget=budget)
        reference = run_scenario(s, o).summary
        assert reference["verdict"] == "did_not_terminate"
        assert run_scenario_fast(s, o).summary == reference


def test_negative_control_a_wrong_skip_is_caught_R1954(monkeypatch):
    """Negative control: a skip that forgets the skipped rounds' deliveries changes the summary."""
    s = generate_scenario(4, 20, 1, area=Area(30, 12))
    reference = run_scenario(s, RunOptions()).summary
    real = FastCCPLogic.skip_quiet_rounds

    def forgetful(self, s_, r):
        before = self.engine.messages_delivered
        real(self, s_, r)
        self.engine.messages_delivered = before

    monkeypatch.setattr(FastCCPLogic, "skip_quiet_rounds", forgetful)
    assert run_scenario_fast(s, RunOptions()).summary != reference


@pytest.mark.parametrize("n,width,height", [(1, 5, 3), (7, 50, 9), (12, 13, 40), (30, 100, 4), (10, 500, 200)])
def test_owners_by_bisection_equal_the_first_containing_subarea_R1954(n, width, height):
    """R1954, R402: the bisected owner is the first subarea (in agent order) that holds the cell."""
    s = generate_scenario(n, 0, 0, area=Area(width, height))
    subareas = compute_subareas(s.area, *s.partition_shape)
    cells = [(x, y) for x in range(width) for y in range(height)]
    expected = [next(j for j, r in enumerate(subareas) if r.contains(c)) for c in cells]
    assert get_owners(subareas, s.partition_shape[0], cells) == expected


def test_progress_reports_and_changes_nothing_R1955():
    """R1955: the progress callback is called while the run goes on; the run is the same."""
    s = generate_scenario(10, 300, 2)  # enough interesting steps before the execution's closed form (R1964)
    seen = []
    summary = run_scenario_fast(s, RunOptions(), progress=lambda e: seen.append(e.step_no)).summary
    assert summary == run_scenario_fast(s, RunOptions()).summary
    assert seen and seen == sorted(seen)


def test_run_progress_bar_on_stderr_R1955(tmp_path):
    """R1955: ``ostlab run --progress`` draws a tqdm bar of objects on stderr; stdout is unchanged."""
    path = tmp_path / "s.json"
    path.write_text(dump_scenario(generate_scenario(6, 60, 2, area=Area(60, 30))))
    plain = CliRunner().invoke(cli, ["run", str(path), "--no-trace", "--json", "--no-progress"])
    shown = CliRunner().invoke(cli, ["run", str(path), "--no-trace", "--json", "--progress"])
    assert plain.exit_code == shown.exit_code == 0
    assert shown.stdout == plain.stdout
    assert "60/60" in shown.stderr and "object" in shown.stderr
    assert "object" not in plain.stderr
    assert fastengine.FastEngine(generate_scenario(2, 1, 0, area=Area(8, 4))).on_progress is None


def get_small_rounds(keys, base, cells, moves=8) -> list[tuple]:
    """SmallRounds round by round, checking its final CA_j and loc_j against SharedRounds' as well."""
    out = get_shared_rounds(keys, base, cells, SmallRounds, moves)
    small, shared = SmallRounds(keys, base, cells, len(cells), moves), SharedRounds(keys, base, cells, len(cells), moves)
    small.close_rounds(len(keys) - 1)
    shared.close_rounds(len(keys) - 1)
    assert small.get_final_state() == shared.get_final_state()
    return out


@given(fleets(max_agents=20, max_objects=20))
def test_small_rounds_equal_the_spec_round_by_round_R1953(fleet):
    """R1953: SmallRounds (a small batch's rounds in plain Python) gives R704-R705's rounds and SharedRounds' state."""
    assert get_small_rounds(*fleet) == get_spec_rounds(*fleet)


@given(fleets(max_agents=12, max_objects=20))
def test_small_rounds_equal_the_spec_with_four_moves_R1953(fleet):
    """R1953: SmallRounds in the 4-neighbour world (R106: Manhattan distances)."""
    assert get_small_rounds(*fleet, moves=4) == get_spec_rounds(*fleet, moves=4)


@pytest.mark.parametrize("base", [5, [1, 2, 3]])
def test_small_rounds_of_no_objects_select_nothing_and_keep_every_agent_R1953(base):
    """R1953, R703: with no objects no agent selects one (round 0's selection is None for every agent) and every
    CA_j and loc_j stays as given, in SmallRounds as in SharedRounds."""
    cells = [(0, 0), (1, 1), (1, 1)]
    want = ([base] * 3 if isinstance(base, int) else base, cells)
    for cls in (SmallRounds, SharedRounds):
        rounds = cls([], base, cells, 3)
        assert [rounds.get_selection(0, j) for j in range(3)] == [None] * 3, cls
        assert rounds.get_final_state() == want and rounds.makespan == max(want[0]), cls


class _StaleCells(SmallRounds):
    """A deliberately wrong variant: agents select from the cells they started on (moves to d_opt ignored)."""

    def _select(self) -> list[int]:
        moved, self.loc = self.loc, self.__dict__.setdefault("start_cells", list(self.loc))
        try:
            return super()._select()
        finally:
            self.loc = moved


def test_negative_control_small_rounds_with_wrong_selections_are_caught_R1953():
    """Negative control: the round-by-round comparison catches selections from stale cells."""
    assert _count_caught(_StaleCells, seeds=100, agents=6, side=6, objects=8) > 0
