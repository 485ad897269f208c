"""The checker explores every state it should (SPEC.md R1714-R1722): compared with a naive explorer.

``modelcheck_naive`` is written again from R1702-R1705 and shares no successor code with the
checker.  On every instance with N, M <= 3 and D <= 2 of every modelled protocol and scheme, the
checker's engine finds exactly its states, terminal states and verdicts; the reduced search
(R1718) finds the same verdicts and a subset of its states that covers every step-start and
terminal state (up to R1718 (b)'s early deliveries).  Mutants of the checker that drop one class
of successors are negative controls: each misses states on some instance.
"""

from __future__ import annotations

import functools
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))  # the naive explorer beside this file
from modelcheck_naive import naive_explore  # noqa: E402

from ostlab.properties import MODELS, CCPModel, build_instance, explore  # noqa: E402
from ostlab.properties._compact import DELIVER, SETTLE, TURN, TURNS, CompactEngine  # noqa: E402

#: R1722: every modelled protocol and scheme (ccp-batch with K = 1, as R1709).
VARIANTS = [("ccp", ()), ("ccp-coordinator", ()), ("ccp-batch", (("batch_size", 1),)),
            ("hcp", (("deadlock", "none"),)), ("hcp", (("deadlock", "priority"),)), ("hcp", (("deadlock", "timeout"),))]
#: R1722: every instance with N, M <= 3 and D <= 2 (L = D, R1708's generator, seed 0).
INSTANCES = [(n, m, d) for n in (1, 2, 3) for m in (0, 1, 2, 3) for d in (1, 2)]


def make_model(protocol: str, options: tuple, n: int, m: int, d: int):
    return MODELS[protocol](build_instance(n, m, seed=0, latency=d), max_delay=d, **dict(options))


@functools.lru_cache(maxsize=None)
def naive(protocol: str, options: tuple, n: int, m: int, d: int):
    return naive_explore(make_model(protocol, options, n, m, d))


def is_step_start(frozen: tuple) -> bool:
    return frozen[1] == 0 and frozen[2] == ()


def compute_filed(model, frozen: tuple) -> tuple:
    """R1718 (b): a configuration with every message in flight filed into its recipient (order-free filing)."""
    c = model.thaw(frozen)
    for msg in sorted(c["inflight"]):
        model._file(c, msg)
    c["inflight"] = []
    return model.freeze(c)


def check_against_naive(protocol, options, n, m, d, engine_cls=None) -> list[str]:
    """R1722: how the checker's (unreduced) exploration differs from the naive one; empty when equal."""
    want = naive(protocol, options, n, m, d)
    got = explore(make_model(protocol, options, n, m, d), collect=True,
                  **({"engine_cls": engine_cls} if engine_cls else {}))
    problems = []
    if want.kinds:
        if got.verdict not in want.kinds:
            problems.append(f"verdict {got.verdict}, naive {want.verdict}")
        return problems
    if got.verdict != "ok":
        problems.append(f"verdict {got.verdict}, naive ok")
    if got.states != want.states:
        problems.append(f"{len(want.states - got.states)} states missed, {len(got.states - want.states)} extra")
    if got.terminals != want.terminals or got.terminal != len(want.terminals):
        problems.append(f"{got.terminal} terminal states, naive {len(want.terminals)}")
    if got.distinct != len(want.states):
        problems.append(f"{got.distinct} distinct, naive {len(want.states)}")
    return problems


@pytest.mark.parametrize("protocol,options", VARIANTS, ids=[f"{p}{dict(o).get('deadlock', '')}" for p, o in VARIANTS])
def test_R1722_R1714_R1715_the_checker_finds_exactly_the_naive_explorers_states(protocol, options):
    """R1714-R1716, R1722: same distinct states, terminal states and verdicts on every small instance."""
    for n, m, d in INSTANCES:
        assert check_against_naive(protocol, options, n, m, d) == [], (protocol, options, n, m, d)


def check_reduced(protocol, options, n, m, d, engine_cls=None) -> list[str]:
    """R1718: how the reduced search differs from what the naive explorer says it must find; empty when sound."""
    want = naive(protocol, options, n, m, d)
    model = make_model(protocol, options, n, m, d)
    got = explore(model, reduction="por", collect=True, **({"engine_cls": engine_cls} if engine_cls else {}))
    if want.kinds:
        return [] if got.verdict in want.kinds else [f"verdict {got.verdict}, naive {want.verdict}"]
    problems = []
    if got.verdict != "ok":
        problems.append(f"verdict {got.verdict}, naive ok")
    if not got.states <= want.states:
        problems.append(f"{len(got.states - want.states)} states the full graph does not have")
    starts = {s for s in want.states if is_step_start(s)}
    got_starts = {s for s in got.states if is_step_start(s)}
    if model.filing_commutes:  # R1718 (b): up to the messages delivered early
        same = {compute_filed(model, s) for s in starts} == {compute_filed(model, s) for s in got_starts} and \
            {compute_filed(model, s) for s in want.terminals} == {compute_filed(model, s) for s in got.terminals}
    else:
        same = got_starts == starts and got.terminals == want.terminals
    if not same:
        problems.append("step-start or terminal states missed")
    if got.terminal != len(got.terminals) or not got.terminals:
        problems.append(f"{got.terminal} terminal states")
    return problems


@pytest.mark.parametrize("protocol,options", VARIANTS, ids=[f"{p}{dict(o).get('deadlock', '')}" for p, o in VARIANTS])
def test_R1718_R1722_the_reduced_search_keeps_every_verdict_and_step_start_state(protocol, options):
    """R1718: with por, the same verdict; its states are states of the full graph; it reaches every
    step-start and terminal state (exactly for HCP; up to early deliveries, R1718 (b), for CCP)."""
    for n, m, d in INSTANCES:
        assert check_reduced(protocol, options, n, m, d) == [], (protocol, options, n, m, d)


def test_R1716_the_compact_engine_reports_what_the_reference_search_reports():
    """R1716: engine=compact gives the reference search's counts, depth, witness and counterexample."""
    for protocol, options in VARIANTS:
        for n, m, d in [(2, 2, 2), (3, 2, 1)]:
            a = explore(make_model(protocol, options, n, m, d), engine="reference")
            b = explore(make_model(protocol, options, n, m, d))
            assert (a.generated, a.distinct, a.terminal, a.depth, a.max_step, a.verdict, a.witness, a.path) == \
                (b.generated, b.distinct, b.terminal, b.depth, b.max_step, b.verdict, b.witness, b.path)
    from ostlab.properties import CCPModel

    s = build_instance(3, 3, seed=0, latency=1)
    a = explore(CCPModel(s, max_delay=2, latency=1), engine="reference")
    b = explore(CCPModel(s, max_delay=2, latency=1))
    assert a.verdict == b.verdict == "consistency" and a.path == b.path and a.violation == b.violation


# -- negative controls: the checker with one class of successors dropped ---------------------------

class IdOrderTurns(CompactEngine):
    """Drops R1702 (2)'s orders: the agents take their turns in id order only."""

    def get_actions(self, state):
        out = super().get_actions(state)
        turns = [a for a in out if a & 7 == TURN]
        return turns[:1] if turns else out


class FirstDeliveryFirst(CompactEngine):
    """Drops R1702 (1)'s orders: the deliverable messages arrive in their sorted order only."""

    def get_actions(self, state):
        out = super().get_actions(state)
        deliveries = [a for a in out if a & 7 == DELIVER]
        return deliveries[:1] + [a for a in out if a & 7 != DELIVER]


class NoLateDelivery(CompactEngine):
    """Drops R1702 (1)'s delays above one: the turns begin only when nothing more is deliverable."""

    def get_actions(self, state):
        out = super().get_actions(state)
        return [a for a in out if a != TURNS] if any(a & 7 == DELIVER for a in out) else out


class NoEarlyDelivery(CompactEngine):
    """Drops R1702 (1)'s delays below D: a message is delivered only in the last step it may arrive in."""

    def get_actions(self, state):
        out = super().get_actions(state)
        late = state[0] - self.max_delay
        return [a for a in out if a & 7 != DELIVER or self.msgs[a >> 3][0] <= late]


class IdOrderSettle(CompactEngine):
    """Drops R1702 (3)'s orders: only the lowest agent with an enabled motion row settles."""

    def get_actions(self, state):
        out = super().get_actions(state)
        settles = [a for a in out if a & 7 == SETTLE]
        return settles[:1] if settles else out


@pytest.mark.parametrize("mutant,cases", [
    (IdOrderTurns, [("ccp", (), 2, 1, 1)]),
    (FirstDeliveryFirst, [("ccp", (), 2, 1, 1)]),
    (NoLateDelivery, [("ccp", (), 2, 1, 2)]),
    (NoEarlyDelivery, [("ccp", (), 2, 1, 2)]),
    (IdOrderSettle, [("ccp", (), 2, 1, 1)]),
])
def test_R1722_each_checker_mutant_that_drops_successors_is_caught(mutant, cases):
    """R1722 (negative controls): a checker missing one class of successors differs from the naive explorer."""
    caught = [case for case in cases if check_against_naive(*case, engine_cls=mutant)]
    assert caught, f"{mutant.__name__} was not caught on {cases}"


class AnyTurnFirst(CompactEngine):
    """An unsound reduction: any pending turn is taken alone, local or not."""

    def get_reduced_actions(self, state, actions):
        if state[1] == 1:
            return actions[:1]
        return super().get_reduced_actions(state, actions)


class EveryMessageEarly(CompactEngine):
    """An unsound reduction: every optional message is delivered at once, read in this step or not."""

    def get_reduced_actions(self, state, actions):
        if state[1] == 0:
            early = [a for a in actions if a & 7 == DELIVER]
            if early:
                return early[:1]
        return super().get_reduced_actions(state, actions)


class LateLiftModel(CCPModel):
    """A test-only protocol whose turn order matters: a waiting agent lifts in its turn, never when settling."""

    def event_enough_agents(self, c, a):
        return c["phase"] != 2 and super().event_enough_agents(c, a)


def test_R1718_an_unsound_turn_reduction_is_caught():
    """R1718 (negative control): taking any turn alone misses a violation that needs another turn order."""
    s = build_instance(2, 2, seed=0, latency=1)
    verdicts = [explore(LateLiftModel(s, max_delay=1), reduction=r, **kw).verdict
                for r, kw in [("none", {}), ("por", {}), ("por", {"engine_cls": AnyTurnFirst})]]
    assert verdicts == ["safety", "safety", "ok"]


def test_R1718_an_unsound_delivery_reduction_is_caught():
    """R1718 (negative control): delivering every optional message at once misses L < D's inconsistency
    (R1709) and HCP's states that need a later arrival."""
    s = build_instance(3, 3, seed=0, latency=1)
    verdicts = [explore(CCPModel(s, max_delay=2, latency=1), reduction=r, **kw).verdict
                for r, kw in [("none", {}), ("por", {}), ("por", {"engine_cls": EveryMessageEarly})]]
    assert verdicts == ["consistency", "consistency", "ok"]
    assert check_reduced("hcp", (("deadlock", "priority"),), 2, 2, 2, engine_cls=EveryMessageEarly)
    assert not check_reduced("hcp", (("deadlock", "priority"),), 2, 2, 2)


def find_order_dependence(model, states) -> tuple[str, tuple] | None:
    """R1718 (b)'s premises on explored states: a pair of messages to one agent whose filing order matters,
    or a message whose filing before or after the move phase matters (None when neither occurs)."""
    model._violation = None
    for s in sorted(states):
        msgs = sorted(set(s[3]))
        if s[1] == 0:
            for i, m1 in enumerate(msgs):
                for m2 in msgs[i + 1:]:
                    if m1[3] != m2[3]:
                        continue
                    one, two = model.thaw(s), model.thaw(s)
                    model._file(one, m1), model._file(one, m2)
                    model._file(two, m2), model._file(two, m1)
                    if model.freeze(one) != model.freeze(two):
                        return "filing order", (m1, m2)
        elif s[1] == 2:
            c = model.thaw(s)
            if any(model._enabled_row(c, a, "motion") is not None for a in c["agents"]):
                continue  # not yet the move: a motion row may still fire
            for m in msgs:
                one, two = model.thaw(s), model.thaw(s)
                model._file(one, m)
                model._move(one)
                model._move(two)
                model._file(two, m)
                if model.freeze(one) != model.freeze(two):
                    return "move", (m,)
    return None


@pytest.mark.parametrize("protocol,options", VARIANTS, ids=[f"{p}{dict(o).get('deadlock', '')}" for p, o in VARIANTS])
def test_R1718_filing_is_order_free_and_the_move_reads_no_filed_knowledge(protocol, options):
    """R1718 (b) rests on two premises of a model with ``filing_commutes``; HCP (offers and answers kept
    in arrival order) is the negative control: the check finds its order dependence."""
    found = None
    for n, m, d in [(2, 2, 2), (3, 2, 2), (2, 3, 2)]:
        model = make_model(protocol, options, n, m, d)
        found = found or find_order_dependence(model, naive(protocol, options, n, m, d).states)
    if model.filing_commutes:
        assert found is None, found
    else:
        assert found is not None and found[0] == "filing order"


class GossipModel(CCPModel):
    """A test-only model whose filing also changes another agent (R502 broken)."""

    def _file(self, c, m):
        super()._file(c, m)
        other = c["agents"][(m[3] + 1) % self.n]
        other.round += 0


class PeekingModel(CCPModel):
    """A test-only model whose turn reads another agent's part."""

    def process_turn(self, c, a):
        super().process_turn(c, a)
        _ = c["agents"][(a.id + 1) % self.n].pos


def test_R1715_R1718_the_engine_refuses_steps_that_read_other_agents():
    """R1715: filing that reads another agent is an internal error; R1718: so is a turn that does under por,
    while without reduction such a turn is computed afresh (not memoised) and the search still matches."""
    from ostlab.spec.errors import InterpreterBug

    s = build_instance(2, 1, seed=0, latency=1)
    with pytest.raises(InterpreterBug, match="more than its recipient"):
        explore(GossipModel(s, max_delay=1))
    with pytest.raises(InterpreterBug, match="another agent"):
        explore(PeekingModel(s, max_delay=1), reduction="por")
    assert explore(PeekingModel(s, max_delay=1)).distinct == explore(CCPModel(s, max_delay=1)).distinct


class RecordingEngine(CompactEngine):
    """Records every ample set the reduced search takes: (step, phase, enabled actions, reduced set, sent steps)."""

    taken: list = []

    def get_reduced_actions(self, state, actions):
        reduced = super().get_reduced_actions(state, actions)
        sent = {a: self.msgs[a >> 3][0] for a in actions if a & 7 == DELIVER}
        type(self).taken.append((state[0], state[1], tuple(actions), tuple(reduced), sent))
        return reduced


def find_bad_ample_set(taken, max_delay: int) -> tuple | None:
    """R1718: a reduced set that is neither every enabled action nor one action its rules (a)-(d) allow:
    in the delivery phase one enabled delivery of an overdue message (a) or of one in its last optional
    step (b); in the turn phase one enabled turn (c, d). None when every set is one of these."""
    for t, phase, actions, reduced, sent in taken:
        if reduced == actions:
            continue
        if len(reduced) != 1 or reduced[0] not in actions:
            return t, phase, actions, reduced
        a = reduced[0]
        if phase == 0 and not (a & 7 == DELIVER and sent[a] <= t + 1 - max_delay):
            return t, phase, actions, reduced
        if phase == 1 and a & 7 != TURN:
            return t, phase, actions, reduced
        if phase not in (0, 1):
            return t, phase, actions, reduced
    return None


class EndDeliveriesEarly(CompactEngine):
    """An unsound reduction: where no message is overdue, the delivery phase ends at once (no optional one)."""

    def get_reduced_actions(self, state, actions):
        if state[1] == 0 and TURNS in actions:
            return [TURNS]
        return super().get_reduced_actions(state, actions)


def _take_ample_sets(engine_cls, cases) -> list:
    rec = type("Recording" + engine_cls.__name__, (RecordingEngine, engine_cls), {"taken": []})
    for protocol, options, n, m, d in cases:
        explore(make_model(protocol, options, n, m, d), reduction="por", engine_cls=rec)
    return rec.taken


def test_R1718_every_ample_set_is_one_its_rules_allow():
    """R1718: each reduced set is all the enabled actions or the one action of (a)-(d); (a), (b) and the turn
    rules each apply somewhere. Negative control: ending the delivery phase early is not such a set."""
    cases = [(p, o, n, m, 2) for p, o in VARIANTS[:3] for n, m in [(2, 2), (3, 2), (2, 3)]]
    taken = _take_ample_sets(CompactEngine, cases)
    assert find_bad_ample_set(taken, 2) is None
    singles = [(t, phase, r[0], sent) for t, phase, acts, r, sent in taken if r != acts]
    assert any(ph == 0 and s[a] <= t - 2 for t, ph, a, s in singles)  # (a) applied
    assert any(ph == 0 and s[a] == t - 1 for t, ph, a, s in singles)  # (b) applied
    assert any(ph == 1 for t, ph, a, s in singles)  # (c) or (d) applied
    bad = find_bad_ample_set(_take_ample_sets(EndDeliveriesEarly, cases[:1]), 2)
    assert bad is not None and bad[3] == (TURNS,)
