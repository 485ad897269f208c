"""R1510-R1512, R1520-R1525, R1530-R1535, R1540-R1546, R1550-R1556, R1560-R1562: order decoding, G (GA), Optimal-OST, provable lower bounds, L, ``ostlab solve``."""

from __future__ import annotations

import json
from itertools import combinations, permutations, product

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ostlab.refimpl.baselines import (
    compute_any_protocol_lower_bound,
    compute_estimated_lower_bound,
    compute_explicit_schedule,
    compute_ga_schedule,
    compute_optimal_schedule,
    compute_order_makespan,
    compute_order_schedule,
    compute_problem_lower_bound,
    compute_scenario_lower_bound,
    get_ccp_problem,
)
from ostlab.refimpl.baselines.bounds import compute_coverage_bound, compute_problem_lower_bound_parts
from ostlab.refimpl.baselines.estimate import get_subarea_centre
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.coordination import (
    CoordinationState,
    Problem,
    ProblemAgent,
    ProblemObject,
    compute_schedule,
    problem_to_json,
    process_assignment,
)
from ostlab.spec.errors import InputError
from ostlab.spec.scenario import Scenario, ScenarioObject, generate_scenario
from ostlab.spec.termination import get_search_end
from ostlab.spec.world import Area


@st.composite
def problems(draw, min_objects=0, max_objects=4, min_agents=1, max_agents=3, max_side=12, max_cost=6):
    """Small coordination problems (distinct object attributes, as parse_problem demands)."""
    if min_objects > max_objects or min_agents < 1 or min_agents > max_agents or max_side < 2:
        raise ValueError("impossible problems() arguments")
    n = draw(st.integers(min_agents, max_agents))
    cells = st.tuples(st.integers(0, max_side - 1), st.integers(0, max_side - 1))
    agents = [ProblemAgent(j, draw(cells), draw(st.integers(0, max_cost))) for j in range(n)]
    m = draw(st.integers(min_objects, max_objects))
    objects, keys = [], set()
    for i in range(m):
        o = ProblemObject(i, draw(cells), draw(cells), draw(st.integers(1, n)))
        key = (o.location, o.destination, o.agents_needed)
        if key not in keys:
            keys.add(key)
            objects.append(ProblemObject(len(objects), o.location, o.destination, o.agents_needed))
    return Problem.build(objects, agents)


def random_problem(rng, m, n, width=500, height=200, max_cost=300, nmax=None):
    top = n if nmax is None else min(n, nmax)
    objects = [ProblemObject(i, (int(rng.integers(width)), int(rng.integers(height))),
                             (int(rng.integers(width)), int(rng.integers(height))), int(rng.integers(1, top + 1)))
               for i in range(m)]
    agents = [ProblemAgent(j, (int(rng.integers(width)), int(rng.integers(height))), int(rng.integers(max_cost + 1)))
              for j in range(n)]
    return Problem.build(objects, agents)


def brute_force_optimum(problem: Problem) -> int:
    """§2.1's Optimal-OST without pruning: every order, every agent combination per object."""
    ids = [a.id for a in problem.agents]
    best = None
    for order in permutations(problem.objects):
        choices = [list(combinations(ids, o.agents_needed)) for o in order]
        for pick in product(*choices):
            v = compute_explicit_schedule(problem, [(o.id, a) for o, a in zip(order, pick)]).makespan
            best = v if best is None or v < best else best
    if best is None:
        best = max(a.cost for a in problem.agents)
    return best


# -- R1510-R1513: decoding -------------------------------------------------------------------

@given(problems(max_objects=6), st.randoms(use_true_random=False))
def test_order_decoding_equals_spec_assignment_steps_R1510(problem, rnd):
    """R1510: decoding an order is the spec's process_assignment applied in that order."""
    order = [o.id for o in problem.objects]
    rnd.shuffle(order)
    state = CoordinationState.from_problem(problem)
    expected = [process_assignment(state, i) for i in order]
    got = compute_order_schedule(problem, order)
    assert list(got.assignments) == expected
    assert got.makespan == max(state.cost.values()) == compute_order_makespan(problem, order)


def _decoder_mismatches(decode, problem: Problem, orders: np.ndarray) -> list[int]:
    """Rows of ``orders`` (object indices) where ``decode`` disagrees with the reference R1510 decoder."""
    ids = [o.id for o in problem.objects]
    got = list(decode(orders)) if len(orders) else []
    want = [compute_order_makespan(problem, [ids[k] for k in row]) for row in orders]
    return [r for r in range(len(want)) if got[r] != want[r]]


def _random_orders(rnd, m: int, count: int) -> np.ndarray:
    rows = []
    for _ in range(count):
        row = list(range(m))
        rnd.shuffle(row)
        rows.append(row)
    return np.array(rows, dtype=np.int64).reshape(count, m)


@given(problems(max_objects=7, max_agents=5, max_side=5, max_cost=3), st.randoms(use_true_random=False),
       st.integers(1, 9))
def test_batch_decoder_equals_reference_decoder_R1513(problem, rnd, count):
    """R1513: the packed batch decoder gives every order exactly the R1510 makespan (ties are common on a 5x5 map)."""
    from ostlab.refimpl.baselines.decode import make_makespan_decoder

    orders = _random_orders(rnd, len(problem.objects), count)
    assert _decoder_mismatches(make_makespan_decoder(problem), problem, orders) == []


def test_batch_decoder_equals_reference_on_paper_sized_problems_R1513():
    """R1513: the same on problems of the paper's sizes (N = 10, M = 60, costs up to 300, 500x200 map)."""
    from ostlab.refimpl.baselines.decode import make_makespan_decoder

    rng = np.random.Generator(np.random.PCG64(21))
    for m, n in ((60, 10), (25, 7)):
        p = random_problem(rng, m, n, nmax=10)
        orders = np.array([rng.permutation(m) for _ in range(30)])
        assert _decoder_mismatches(make_makespan_decoder(p), p, orders) == []


def test_batch_decoder_falls_back_to_exact_integers_at_the_packed_range_R1513():
    """R1513: a makespan bound whose packed value (bound + 1) << S reaches 2^62 is decoded per order in Python
    integers (exact, dtype object); one below it still packs (int64). Here S = 2 and bound = cost + 2."""
    from ostlab.refimpl.baselines.decode import make_makespan_decoder

    for cost, packed in ((2**60 - 4, True), (2**60 - 3, False)):
        p = Problem.build([ProblemObject(0, (1, 0), (2, 0), 1)], [ProblemAgent(0, (0, 0), cost)])
        out = make_makespan_decoder(p)(np.array([[0]]))
        assert (out.dtype == np.int64) is packed and out.tolist() == [compute_order_makespan(p, [0])] == [cost + 2]


def test_negative_control_batch_decoder_with_ties_to_the_larger_id_is_caught_R1513():
    """R1513 negative control: breaking (C_pj, j) ties the other way is caught by the comparison above."""
    from ostlab.refimpl.baselines.decode import make_makespan_decoder

    class Mirrored:  # the same problem with the agent ids reversed: ties now go to the larger original id
        def __init__(self, problem):
            n = len(problem.agents)
            agents = [ProblemAgent(n - 1 - a.id, a.location, a.cost) for a in problem.agents]
            self.decode = make_makespan_decoder(Problem.build(problem.objects, agents))

        def __call__(self, orders):
            return self.decode(orders)

    # Agents 0 and 1 tie for object 0 (both 2 away). R1510 sends agent 0, which then also carries
    # object 1 (makespan 5); sending agent 1 lets agent 0 take object 1 at once (makespan 2).
    p = Problem.build([ProblemObject(0, (2, 0), (2, 0), 1), ProblemObject(1, (0, 0), (0, 1), 1)],
                      [ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (4, 0), 0)])
    orders = np.array([[0, 1]])
    assert compute_order_makespan(p, [0, 1]) == 5
    assert _decoder_mismatches(make_makespan_decoder(p), p, orders) == []
    assert _decoder_mismatches(Mirrored(p), p, orders) == [0]


def test_batch_decoder_falls_back_beyond_the_packed_range_R1513():
    """R1513: costs too large to pack (here near 2^60) are decoded exactly by the reference decoder."""
    from ostlab.refimpl.baselines.decode import make_makespan_decoder

    big = 2 ** 60
    p = Problem.build([ProblemObject(0, (5, 0), (9, 0), 2), ProblemObject(1, (1, 1), (1, 4), 1)],
                      [ProblemAgent(0, (0, 0), big), ProblemAgent(1, (6, 0), big + 3)])
    decode = make_makespan_decoder(p)
    assert [int(v) for v in decode(np.array([[0, 1], [1, 0]]))] == [compute_order_makespan(p, [0, 1]),
                                                                   compute_order_makespan(p, [1, 0])]
    assert compute_order_makespan(p, [0, 1]) > big


@given(problems(max_objects=6))
def test_ccp_order_decodes_to_ccp_schedule_R1510(problem):
    """R1510: CCP's own order, decoded, is CCP's schedule (so G can represent CCP's answer)."""
    ccp = compute_schedule(problem)
    assert compute_order_schedule(problem, [a.object for a in ccp.assignments]) == ccp


@given(problems(max_objects=6))
def test_explicit_decoding_of_cheapest_sets_equals_order_decoding_R1511(problem):
    """R1511: explicit sets equal to the cheapest agents reproduce R1510's schedule."""
    order = [o.id for o in problem.objects][::-1]
    sched = compute_order_schedule(problem, order)
    assert compute_explicit_schedule(problem, [(a.object, a.agents) for a in sched.assignments]) == sched


def test_bad_orders_and_steps_are_rejected_R1512():
    """R1512: an order or an explicit schedule must cover every object once with n_p distinct agents."""
    p = Problem.build([ProblemObject(0, (0, 0), (1, 1), 2), ProblemObject(1, (2, 2), (3, 3), 1)],
                      [ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (0, 0), 0)])
    with pytest.raises(InputError):
        compute_order_schedule(p, [0])
    with pytest.raises(InputError):
        compute_order_schedule(p, [0, 0])
    with pytest.raises(InputError):
        compute_explicit_schedule(p, [(0, (0,)), (1, (1,))])
    with pytest.raises(InputError):
        compute_explicit_schedule(p, [(0, (0, 0)), (1, (1,))])
    with pytest.raises(InputError):
        compute_explicit_schedule(p, [(0, (0, 1))])
    # object 0: start 0, carry 1; agent 1 then reaches (2, 2) in 1 and carries 1: makespan 3
    assert compute_explicit_schedule(p, [(0, (0, 1)), (1, (1,))]).makespan == 3


# -- R1530-R1535: Optimal-OST ----------------------------------------------------------------

@given(problems(max_objects=4, max_agents=3))
def test_optimal_equals_brute_force_R1530(problem):
    """R1530: branch and bound finds the same optimum as enumerating §2.1's whole search space."""
    r = compute_optimal_schedule(problem)
    assert r.proven
    assert r.makespan == brute_force_optimum(problem)


@given(problems(max_objects=4, max_agents=3))
def test_optimal_schedule_is_feasible_R1534(problem):
    """R1534: the returned schedule decodes (R1511) to the returned makespan."""
    r = compute_optimal_schedule(problem)
    assert compute_explicit_schedule(problem, [(a.object, a.agents) for a in r.schedule.assignments]) == r.schedule
    assert r.schedule.makespan == r.makespan


def test_negative_control_pruning_by_a_wrong_bound_is_caught_R1531():
    """R1531: the brute-force comparison catches a search whose incumbent is merely CCP's answer."""
    rng = np.random.Generator(np.random.PCG64(4))
    gaps = 0
    for _ in range(30):
        p = random_problem(rng, 4, 3, 40, 20, max_cost=10)
        if compute_schedule(p).makespan != brute_force_optimum(p):
            gaps += 1
    assert gaps > 0  # "return CCP's makespan" would fail test_optimal_equals_brute_force_R1530


def test_optimal_not_above_ccp_and_ga_R1531():
    """R1531: on random small instances the optimum is <= CCP and <= G."""
    rng = np.random.Generator(np.random.PCG64(9))
    for k in range(12):
        p = random_problem(rng, int(rng.integers(1, 6)), int(rng.integers(1, 5)))
        opt = compute_optimal_schedule(p)
        assert opt.proven
        assert opt.makespan <= compute_schedule(p).makespan
        assert opt.makespan <= compute_ga_schedule(p, seed=k, population=8, generations=10).makespan


def test_optimal_solves_seven_objects_five_agents_R1535():
    """R1535: M = 7, N = 5 instances are solved to proven optimality within the node budget."""
    rng = np.random.Generator(np.random.PCG64(0))
    for _ in range(2):
        p = random_problem(rng, 7, 5)
        r = compute_optimal_schedule(p)
        assert r.proven
        assert compute_problem_lower_bound(p) <= r.makespan <= compute_schedule(p).makespan


def test_optimal_rejects_large_problems_and_reports_budget_R1535():
    """R1535: too many objects is bad input; an exhausted node budget is reported, not hidden."""
    rng = np.random.Generator(np.random.PCG64(1))
    with pytest.raises(InputError):
        compute_optimal_schedule(random_problem(rng, 11, 3))
    p = random_problem(rng, 7, 5, max_cost=0)
    r = compute_optimal_schedule(p, max_nodes=1)
    assert not r.proven
    assert r.makespan <= compute_schedule(p).makespan


@given(problems(max_objects=4, max_agents=3, max_cost=0), st.tuples(st.integers(0, 3), st.integers(0, 3)))
def test_optimal_with_interchangeable_agents_equals_brute_force_R1532_R1533(problem, cell):
    """R1532, R1533: all agents in one state (the symmetric case the pruning exploits): still optimal."""
    p = Problem.build(problem.objects, [ProblemAgent(a.id, cell, 0) for a in problem.agents])
    r = compute_optimal_schedule(p)
    assert r.proven and r.makespan == brute_force_optimum(p)


# -- R1540-R1546: provable bounds ------------------------------------------------------------

@given(problems(max_objects=4, max_agents=3))
def test_problem_bound_not_above_optimum_R1540_R1541_R1542(problem):
    """R1540-R1542: every part of the bound is <= the exact optimum (so their maximum is)."""
    opt = brute_force_optimum(problem)
    b = compute_problem_lower_bound_parts(problem)
    assert b.value == max(b.parts.values())
    for name, value in b.parts.items():
        assert value <= opt, name


def literal_bound_parts(problem: Problem) -> dict:
    """R1541-R1542 read object by object and pair by pair (the oracle for the array version)."""
    ca = [a.cost for a in problem.agents]
    locs = [a.location for a in problem.agents]
    objs, n = list(problem.objects), len(ca)
    if not objs:
        return {"agents": max(ca), "objects": 0, "pairs": 0, "work": max(ca)}
    d = lambda a, b: max(abs(a[0] - b[0]), abs(a[1] - b[1]))  # noqa: E731
    th = [sorted(ca[j] + d(locs[j], o.location) for j in range(n))[o.agents_needed - 1] for o in objs]
    car = [d(o.location, o.destination) for o in objs]
    pairs = [min(max(th[a] + car[a] + d(objs[a].destination, objs[b].location), th[b]) + car[b],
                 max(th[b] + car[b] + d(objs[b].destination, objs[a].location), th[a]) + car[a])
             for a, b in combinations(range(len(objs)), 2) if objs[a].agents_needed + objs[b].agents_needed > n]
    work = sum(ca) + sum(o.agents_needed * (min([d(l, o.location) for l in locs]
                                                + [d(q.destination, o.location) for q in objs if q is not o]) + car[k])
                         for k, o in enumerate(objs))
    return {"agents": max(ca), "objects": max(t + c for t, c in zip(th, car)), "pairs": max(pairs, default=0),
            "work": -(-work // n)}


@given(problems(max_objects=9, max_agents=5, max_side=30, max_cost=40))
def test_problem_bound_parts_are_the_rules_read_literally_R1541_R1542(problem):
    """R1541-R1542: each part of the bound is exactly the rule's value (not just some value <= OPT)."""
    assert compute_problem_lower_bound_parts(problem).parts == literal_bound_parts(problem)


def test_negative_control_overstated_work_bound_is_caught_R1542():
    """R1542: a work part not divided by N (a wrong bound) exceeds the optimum somewhere."""
    rng = np.random.Generator(np.random.PCG64(2))
    caught = 0
    for _ in range(20):
        p = random_problem(rng, 3, 3, 30, 30, max_cost=5)
        parts = compute_problem_lower_bound_parts(p).parts
        wrong = parts["work"] * len(p.agents)
        caught += wrong > brute_force_optimum(p)
    assert caught > 0


def test_bound_is_tight_on_a_single_object_R1541():
    """R1541: one object, enough agents: the optimum is exactly M_i + carry_i."""
    p = Problem.build([ProblemObject(0, (4, 0), (4, 9), 2)],
                      [ProblemAgent(0, (0, 0), 3), ProblemAgent(1, (9, 9), 0), ProblemAgent(2, (4, 2), 1)])
    # C = 3 + 4 = 7, 0 + 9 = 9, 1 + 2 = 3: the 2nd smallest is 7, carry 9
    assert compute_problem_lower_bound(p) == 16 == compute_optimal_schedule(p).makespan


SMALL_SCENARIOS = [
    dict(agents=2, objects=3, seed=1, nmax=2, area=Area(24, 12)),
    dict(agents=3, objects=4, seed=2, nmax=3, area=Area(30, 20)),
    dict(agents=4, objects=5, seed=3, nmax=3, area=Area(30, 20)),
    dict(agents=4, objects=0, seed=4, nmax=2, area=Area(20, 20)),
    dict(agents=6, objects=6, seed=5, nmax=4, area=Area(36, 24)),
]


@pytest.mark.parametrize("kw", SMALL_SCENARIOS)
def test_scenario_bounds_not_above_simulated_ccp_R1543_R1544_R1545_R1546(kw):
    """R1543-R1546: CCP's simulated makespan equals its problem's schedule and is >= both bounds."""
    s = generate_scenario(**kw)
    run = run_scenario(s, RunOptions())
    assert run.summary["verdict"] == "finished"
    ms = run.summary["makespan"]
    assert compute_schedule(get_ccp_problem(s)).makespan == ms  # R1543
    assert compute_scenario_lower_bound(s).value <= ms  # R1544
    assert compute_any_protocol_lower_bound(s).value <= ms  # R1545, R1546
    assert compute_coverage_bound(s) <= max(get_search_end(s, j) for j in range(s.agents))  # sweeps cover all


def test_ccp_problem_of_a_scenario_R1543():
    """R1543: agents at their sweep's last waypoint, CA_j = S + M * latency with S = max_j T_j + latency."""
    s = generate_scenario(agents=2, objects=3, seed=1, nmax=2, area=Area(24, 12))
    p = get_ccp_problem(s)
    big_s = max(get_search_end(s, j) for j in range(2)) + s.latency
    assert [a.cost for a in p.agents] == [big_s + 3 * s.latency] * 2
    assert [a.location for a in p.agents] == [s.sweep_paths[j][-1] for j in range(2)]


def test_coverage_bound_by_hand_R1546():
    """R1546: 10 x 10, r = 1, N = 2, base (0, 0): far corner 9 - 1 = 8; cells (100 - 9) / (2 * 5) -> 10."""
    s = Scenario(agents=2, objects=(), area=Area(10, 10), partition=(2, 1))
    assert compute_coverage_bound(s) == 10
    s = Scenario(agents=1, objects=(), area=Area(40, 1), sensor_range=1)
    assert compute_coverage_bound(s) == 38  # the far end (39) less r; counting gives only ceil(31 / 5) = 7
    s = Scenario(agents=1, objects=(), area=Area(6, 6))
    assert compute_coverage_bound(s) == 6  # counting: ceil((36 - 3 * 3) / 5) = 6 (the far corner gives 5 - 1 = 4)


# -- R1520-R1525: G --------------------------------------------------------------------------

def test_ga_is_deterministic_under_a_seed_and_varies_across_seeds_R1520():
    """R1520: the same seed gives the same result; different seeds explore differently."""
    rng = np.random.Generator(np.random.PCG64(6))
    p = random_problem(rng, 25, 6, nmax=4)
    a = compute_ga_schedule(p, seed=3, population=12, generations=15)
    assert a == compute_ga_schedule(p, seed=3, population=12, generations=15)
    others = {compute_ga_schedule(p, seed=s, population=12, generations=15).order for s in range(4)}
    assert len(others) > 1


def test_ga_initial_population_is_random_permutations_R1522():
    """R1522: with no generations the answer is the best of the seeded random permutations."""
    rng = np.random.Generator(np.random.PCG64(8))
    p = random_problem(rng, 9, 4)
    ids = [o.id for o in p.objects]
    gen = np.random.Generator(np.random.PCG64(5))
    pop = [tuple(ids[k] for k in gen.permutation(len(ids))) for _ in range(6)]
    best = min(pop, key=lambda o: (compute_order_makespan(p, o), o))
    assert compute_ga_schedule(p, seed=5, population=6, generations=0).order == best
    seeded = compute_ga_schedule(p, seed=5, population=6, generations=0, seed_with_ccp=True)
    assert seeded.makespan <= compute_schedule(p).makespan


@given(problems(min_objects=2, max_objects=6, max_agents=4))
def test_ga_keeps_its_best_and_ccp_seed_never_loses_to_ccp_R1524_R1525(problem):
    """R1524, R1525: elitism: with CCP's order in the population, G is never worse than CCP."""
    g = compute_ga_schedule(problem, seed=1, population=4, generations=3, seed_with_ccp=True)
    assert g.makespan <= compute_schedule(problem).makespan
    assert sorted(g.order) == [o.id for o in problem.objects]
    assert g.schedule == compute_order_schedule(problem, g.order) and g.makespan == g.schedule.makespan
    assert 1 <= g.evaluations <= 4 * (3 + 1)


def test_ga_never_gets_worse_with_more_generations_R1524():
    """R1524: the same seed with more generations continues the same run, so it is never worse."""
    rng = np.random.Generator(np.random.PCG64(13))
    p = random_problem(rng, 12, 4)
    values = [compute_ga_schedule(p, seed=2, population=8, generations=g).makespan for g in (0, 2, 5, 10)]
    assert values == sorted(values, reverse=True)


def reference_ga(problem: Problem, seed: int, population: int, generations: int, seed_with_ccp: bool = False):
    """R1521-R1525 read literally, in plain Python (one child at a time), for the fast G to agree with bit for bit."""
    rng = np.random.Generator(np.random.PCG64(seed))
    ids = sorted(o.id for o in problem.objects)
    m, size = len(ids), population
    known: dict[tuple[int, ...], int] = {}

    def f(order):
        if order not in known:
            known[order] = compute_order_makespan(problem, order)
        return known[order]

    pop = [tuple(ids[k] for k in rng.permutation(m)) for _ in range(size)]
    if seed_with_ccp:
        pop[0] = tuple(a.object for a in compute_schedule(problem).assignments)
    elite = min(2, size)
    for _ in range(generations if m >= 2 else 0):
        u = rng.random((size - elite, 10))
        children = []
        for row in u:
            r = [float(v) for v in row]

            def winner(a, b):
                return a if (f(pop[a]), a) <= (f(pop[b]), b) else b

            p1 = pop[winner(int(r[0] * size), int(r[1] * size))]
            p2 = pop[winner(int(r[2] * size), int(r[3] * size))]
            child = p1
            if r[8] < 0.9:
                x, y = int(r[4] * (m + 1)), int(r[5] * m)
                y += y >= x
                lo, hi = min(x, y), max(x, y)
                rest = [g for g in p2 if g not in p1[lo:hi]]
                child = tuple(rest[:lo]) + p1[lo:hi] + tuple(rest[lo:])
            if r[9] < 0.3:
                src, dst = int(r[6] * m), int(r[7] * (m - 1))
                dst += dst >= src
                genes = list(child)
                genes.insert(dst, genes.pop(src))
                child = tuple(genes)
            children.append(child)
        pop = sorted(pop, key=lambda o: (f(o), o))[:elite] + children
    best = min(pop, key=lambda o: (f(o), o))
    return best, f(best), len(known)


@given(problems(min_objects=0, max_objects=7, max_agents=4, max_side=6, max_cost=3), st.integers(0, 2 ** 32),
       st.integers(2, 7), st.integers(0, 6), st.booleans())
def test_ga_equals_the_plain_reading_of_its_rules_R1521_R1522_R1523_R1525(problem, seed, population, generations,
                                                                          seed_with_ccp):
    """R1521, R1522, R1523, R1525: G agrees bit for bit with the rules read literally (order, makespan, evaluations)."""
    g = compute_ga_schedule(problem, seed=seed, population=population, generations=generations,
                            seed_with_ccp=seed_with_ccp)
    assert (g.order, g.makespan, g.evaluations) == reference_ga(problem, seed, population, generations, seed_with_ccp)


def test_ga_equals_the_plain_reading_on_paper_sized_problems_R1523():
    """R1523: the same agreement with the default parameters on N = 10, M = 40 and on a small gap instance."""
    rng = np.random.Generator(np.random.PCG64(17))
    for m, n, side in ((40, 10, 500), (6, 4, 60)):
        p = random_problem(rng, m, n, width=side, height=side * 2 // 5, nmax=10)
        g = compute_ga_schedule(p, seed=m)
        assert (g.order, g.makespan, g.evaluations) == reference_ga(p, m, 40, 100)


def test_ga_draws_in_blocks_of_generations_give_the_same_run_R1523(monkeypatch):
    """R1523: drawing the generations' numbers in blocks of any size gives the same answer."""
    from ostlab.refimpl.baselines import ga

    p = random_problem(np.random.Generator(np.random.PCG64(4)), 9, 3)
    whole = compute_ga_schedule(p, seed=8, population=7, generations=23)
    for block in (1, 5 * 9 * 3, 5 * 9 * 7):  # 1, 3 and 7 generations per block
        monkeypatch.setattr(ga, "DRAW_BLOCK", block)
        assert compute_ga_schedule(p, seed=8, population=7, generations=23) == whole
    assert (whole.order, whole.makespan, whole.evaluations) == reference_ga(p, 8, 7, 23)


def test_negative_control_a_wrong_cut_point_draw_is_caught_R1523():
    """R1523 negative control: drawing y from 0..M (not 0..M-1, shifted) changes G's answers."""
    from ostlab.refimpl.baselines import ga

    rng = np.random.Generator(np.random.PCG64(3))
    p = random_problem(rng, 12, 4)
    honest = [compute_ga_schedule(p, seed=s, population=10, generations=20) for s in range(4)]
    original = ga.compute_generation_draws

    def wrong(rng, generations, children, pop_size, m):
        d = original(rng, generations, children, pop_size, m)
        d["hi"] = np.minimum(d["hi"] + 1, m)
        return d

    ga.compute_generation_draws = wrong
    try:
        broken = [compute_ga_schedule(p, seed=s, population=10, generations=20) for s in range(4)]
    finally:
        ga.compute_generation_draws = original
    assert [(g.order, g.evaluations) for g in honest] == [reference_ga(p, s, 10, 20)[0::2] for s in range(4)]
    assert [(g.order, g.evaluations) for g in broken] != [reference_ga(p, s, 10, 20)[0::2] for s in range(4)]


@given(st.permutations(list(range(8))), st.permutations(list(range(8))), st.integers(0, 8), st.integers(0, 8),
       st.integers(0, 7), st.integers(0, 7))
def test_ga_operators_follow_the_rule_R1523(p1, p2, x, y, src, dst):
    """R1523: row-wise OX1 keeps parent 1's slice in place and fills from parent 2; insertion moves one gene."""
    from ostlab.refimpl.baselines.ga import compute_insertion, compute_order_crossover

    lo, hi = min(x, y), max(x, y)
    child = compute_order_crossover(np.array([p1, p2]), np.array([p2, p1]), np.array([lo, lo]), np.array([hi, hi]))
    for row, (a, b) in zip(child.tolist(), ((p1, p2), (p2, p1))):
        rest = [g for g in b if g not in a[lo:hi]]
        assert row == rest[:lo] + list(a[lo:hi]) + rest[lo:]
    if src != dst:
        moved = compute_insertion(np.array([p1]), np.array([src]), np.array([dst])).tolist()[0]
        genes = list(p1)
        genes.insert(dst, genes.pop(src))
        assert moved == genes and moved[dst] == p1[src]


def test_ga_draws_distinct_cut_points_and_positions_R1523():
    """R1523: cut points are two distinct values in 0..M, mutation positions two distinct values in 0..M-1, all pairs reachable."""
    from ostlab.refimpl.baselines.ga import compute_generation_draws

    d = compute_generation_draws(np.random.Generator(np.random.PCG64(0)), 2, 2000, 5, 3)
    assert (d["lo"] < d["hi"]).all() and d["lo"].min() == 0 and d["hi"].max() == 3
    assert len(set(zip(d["lo"].ravel().tolist(), d["hi"].ravel().tolist()))) == 6  # every pair lo < hi of 0..3
    assert len(set(zip(d["src"].ravel().tolist(), d["dst"].ravel().tolist()))) == 6  # ordered pairs of distinct 0..2
    assert (d["src"] != d["dst"]).all() and d["dst"].max() == 2
    assert set(d["tournaments"].ravel().tolist()) == set(range(5))
    assert 0.85 < d["crossover"].mean() < 0.95 and 0.25 < d["mutation"].mean() < 0.35


@given(problems(min_objects=2, max_objects=7, max_agents=4), st.integers(0, 1000))
def test_ga_is_never_worse_than_its_best_initial_individual_R1524(problem, seed):
    """R1524: elitism: G's answer is at least as good as the best of its initial population."""
    g = compute_ga_schedule(problem, seed=seed, population=5, generations=6)
    assert g.makespan <= compute_ga_schedule(problem, seed=seed, population=5, generations=0).makespan


def test_ga_rejects_bad_parameters_R1521():
    """R1521: population >= 2, generations >= 0, seed >= 0."""
    p = random_problem(np.random.Generator(np.random.PCG64(0)), 3, 2)
    for kw in (dict(population=1), dict(generations=-1), dict(seed=-3), dict(population=2.5)):
        with pytest.raises(InputError):
            compute_ga_schedule(p, **kw)


# -- R1550-R1556: L --------------------------------------------------------------------------

def test_estimate_by_hand_R1550_R1551_R1552_R1553_R1554_R1555():
    """R1550, R1551, R1552, R1553, R1554, R1555: a 2-agent map worked out from the rule text."""
    objects = (ScenarioObject(0, (2, 2), (2, 8), 2), ScenarioObject(1, (15, 3), (18, 3), 1))
    s = Scenario(agents=2, objects=objects, area=Area(20, 10))
    # subareas: x 0..9 and 10..19 (partition 2 x 1); centres (4, 4) and (14, 4)
    assert [get_subarea_centre(r) for r in s.subareas] == [(4, 4), (14, 4)]
    t0, t1 = get_search_end(s, 0), get_search_end(s, 1)
    e = compute_estimated_lower_bound(s)
    # object 0 (owner 0): helper 1 from (14, 4) waits 12, carry 6 there and 6 back
    # object 1 (owner 1): alone, carry 3 and 3 back
    assert e.processing == ((0, 0, 12 + 6 + 6), (1, 1, 3 + 3))
    assert e.agent_times == (t0 + 24, t1 + 6)
    assert e.value == max(t0 + 24, t1 + 6)


def test_estimate_partners_are_the_closest_centres_R1552():
    """R1552: n_i - 1 partners with the smallest (distance from centre, id); the farthest of them sets the wait."""
    s = Scenario(agents=4, objects=(ScenarioObject(0, (1, 1), (1, 3), 3),), area=Area(20, 20))
    centres = [get_subarea_centre(r) for r in s.subareas]
    others = sorted((max(abs(c[0] - 1), abs(c[1] - 1)), k) for k, c in enumerate(centres) if k != 0)
    e = compute_estimated_lower_bound(s)
    assert e.processing[0][2] == others[1][0] + 2 + 2


def test_estimate_is_not_a_bound_R1556():
    """R1556: L is an estimate: on this scenario it exceeds CCP's simulated makespan."""
    s = generate_scenario(agents=4, objects=3, seed=2, nmax=3, area=Area(30, 20))
    run = run_scenario(s, RunOptions())
    assert compute_estimated_lower_bound(s).value > run.summary["makespan"]
    assert compute_scenario_lower_bound(s).value <= run.summary["makespan"]


# -- R1560-R1562: ostlab solve ---------------------------------------------------------------

@pytest.fixture
def problem_file(tmp_path):
    rng = np.random.Generator(np.random.PCG64(12))
    p = random_problem(rng, 6, 3, 40, 40, max_cost=5)
    f = tmp_path / "p.json"
    f.write_text(json.dumps(problem_to_json(p)))
    return f, p


def test_solve_methods_R1560_R1561(cli, problem_file):
    """R1560-R1561: every method prints method and makespan; schedules where there is one."""
    f, p = problem_file
    out = {}
    for method in ("ccp", "ga", "optimal", "lower-bound"):
        extra = ("--population", "10", "--generations", "20") if method == "ga" else ()
        r = cli("solve", str(f), "--method", method, "--json", *extra)
        assert r.returncode == 0, r.stderr
        out[method] = json.loads(r.stdout)
        assert out[method]["method"] == method
    assert out["ccp"]["makespan"] == compute_schedule(p).makespan
    assert "schedule" not in out["lower-bound"]
    assert out["lower-bound"]["makespan"] <= out["optimal"]["makespan"] <= min(out["ccp"]["makespan"],
                                                                               out["ga"]["makespan"])
    assert out["optimal"]["proven"] is True
    r = cli("solve", str(f), "--method", "optimal")
    assert r.returncode == 0 and "makespan" in r.stdout and "proven    yes" in r.stdout


def test_solve_ga_output_is_byte_identical_across_hash_seeds_R1562(cli, problem_file):
    """R1562: same input and seed: the same bytes, whatever PYTHONHASHSEED is."""
    f, _ = problem_file
    args = ("solve", str(f), "--method", "ga", "--json", "--seed", "7", "--population", "6", "--generations", "5")
    a = cli(*args, env={"PYTHONHASHSEED": "1"})
    b = cli(*args, env={"PYTHONHASHSEED": "2"})
    assert a.returncode == 0 and a.stdout == b.stdout


@pytest.mark.parametrize("extra", [
    ("--method", "ga", "--population", "1"),
    ("--method", "ga", "--generations", "-1"),
    ("--method", "ga", "--seed", "-2"),
    ("--method", "ga", "--seed", "x"),
    ("--method", "ccp", "--seed", "3"),
    ("--method", "optimal", "--population", "5"),
    ("--method", "lower-bound", "--seed-with-ccp"),
    ("--method", "nope"),
    (),
])
def test_solve_bad_options_exit_2_R1562(problem_file, extra):
    """R1562: a bad option value is one line on stderr and exit status 2 (in-process, for speed)."""
    from click.testing import CliRunner

    from ostlab.cli import cli as ostlab_cli

    f, _ = problem_file
    r = CliRunner().invoke(ostlab_cli, ["solve", str(f), *extra])
    assert r.exit_code == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("ostlab: error:")
    assert "Traceback" not in r.stderr


def test_solve_optimal_too_large_exit_2_R1562(cli, tmp_path):
    """R1562: Optimal-OST on more objects than R1535 allows is bad input, not a hang."""
    rng = np.random.Generator(np.random.PCG64(3))
    p = random_problem(rng, 12, 3)
    f = tmp_path / "big.json"
    f.write_text(json.dumps(problem_to_json(p)))
    r = cli("solve", str(f), "--method", "optimal")
    assert r.returncode == 2 and r.stderr.count("\n") == 1


def test_R1540_a_lower_bound_is_a_value_its_reader_cannot_change():
    """R1540: a bound is the maximum of its parts; the LowerBound a function returns is frozen, so no caller
    can set a value that is not that maximum (the negative control: a plain copy of it can)."""
    import dataclasses

    b = compute_scenario_lower_bound(generate_scenario(3, 4, 0, area=Area(20, 10)))
    assert b.value == max(b.parts.values())
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.value = b.value + 1
    plain = dataclasses.make_dataclass("Plain", [("value", int), ("parts", dict)])(b.value, dict(b.parts))
    plain.value += 1
    assert plain.value != max(plain.parts.values())
