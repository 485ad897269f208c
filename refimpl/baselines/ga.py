"""G, the paper's centralized genetic algorithm reference (§5), as a seeded pure function (R1520-R1525).

Chromosome: an object order; decoding: R1510 (each object on its n_p cheapest agents by (C_pj, j));
fitness: the makespan. The paper's GA [8] is not available to us, so its operators are choices
stated in SPEC.md.

>>> from ostlab.spec.coordination import Problem, ProblemObject, ProblemAgent
>>> p = Problem.build(
...     objects=[ProblemObject(i, (3 * i, i), (20 - i, 5), 1 + i % 2) for i in range(6)],
...     agents=[ProblemAgent(0, (0, 0), 0), ProblemAgent(1, (9, 9), 0)],
... )
>>> a = compute_ga_schedule(p, seed=1, population=10, generations=5)
>>> a == compute_ga_schedule(p, seed=1, population=10, generations=5)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...spec.coordination import Problem, Schedule, compute_schedule
from ...spec.errors import InputError
from .decode import compute_order_schedule, make_makespan_decoder

__all__ = ["GAResult", "GA_DEFAULTS", "compute_ga_schedule"]

#: R1521: default parameters.
GA_DEFAULTS = {"population": 40, "generations": 100, "crossover": 0.9, "mutation": 0.3, "elite": 2, "tournament": 2}


@dataclass(frozen=True)
class GAResult:
    """R1525: the best order found, its schedule and makespan, and the fitness evaluations spent."""

    order: tuple[int, ...]
    schedule: Schedule
    makespan: int
    evaluations: int


def _order_crossover(rng: np.random.Generator, p1: tuple[int, ...], p2: tuple[int, ...]) -> tuple[int, ...]:
    """R1523: OX1: keep p1[a:b] in place, fill the other positions with p2's remaining genes in p2's order."""
    m = len(p1)
    a, b = sorted(int(v) for v in rng.choice(m + 1, size=2, replace=False))
    middle = p1[a:b]
    taken = set(middle)
    rest = [g for g in p2 if g not in taken]
    return tuple(rest[:a]) + middle + tuple(rest[a:])


def _mutate(rng: np.random.Generator, order: tuple[int, ...]) -> tuple[int, ...]:
    """R1523: move one gene to another position (insertion mutation)."""
    m = len(order)
    src, dst = (int(v) for v in rng.choice(m, size=2, replace=False))
    lst = list(order)
    g = lst.pop(src)
    lst.insert(dst, g)
    return tuple(lst)


def compute_ga_schedule(problem: Problem, seed: int = 0, population: int | None = None,
                        generations: int | None = None, seed_with_ccp: bool = False) -> GAResult:
    """R1520-R1525: evolve object orders with a seeded PCG64 generator; return the best decoded order.

    Parameters
    ----------
    problem : Problem
        The coordination problem (agents' start states and objects).
    seed : int
        Seed of ``numpy.random.Generator(PCG64(seed))``, the only source of randomness.
    population, generations : int, optional
        Population size (>= 2) and number of generations (>= 0); defaults in ``GA_DEFAULTS``.
    seed_with_ccp : bool
        Put CCP's order in the initial population (off by default: R1522).
    """
    pop_size = GA_DEFAULTS["population"] if population is None else population
    gens = GA_DEFAULTS["generations"] if generations is None else generations
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"must be a non-negative integer, got {seed!r}", field="seed")
    if isinstance(pop_size, bool) or not isinstance(pop_size, int) or pop_size < 2:
        raise InputError(f"must be an integer >= 2, got {pop_size!r}", field="population")
    if isinstance(gens, bool) or not isinstance(gens, int) or gens < 0:
        raise InputError(f"must be an integer >= 0, got {gens!r}", field="generations")
    rng = np.random.Generator(np.random.PCG64(seed))
    ids = tuple(o.id for o in problem.objects)
    m = len(ids)
    cache: dict[tuple[int, ...], int] = {}
    decode = make_makespan_decoder(problem)

    def fitness(order: tuple[int, ...]) -> int:
        v = cache.get(order)
        if v is None:
            v = cache[order] = decode(order)
        return v

    # R1522: random permutations (CCP's order only on request).
    pop = [tuple(ids[k] for k in rng.permutation(m)) for _ in range(pop_size)]
    if seed_with_ccp:
        pop[0] = tuple(a.object for a in compute_schedule(problem).assignments)
    elite = min(GA_DEFAULTS["elite"], pop_size)
    for _ in range(gens if m >= 2 else 0):
        ranked = sorted(pop, key=lambda o: (fitness(o), o))  # R1524: ties go to the smaller order
        scores = [fitness(o) for o in pop]
        nxt = ranked[:elite]
        while len(nxt) < pop_size:
            parents = []
            for _ in range(2):  # R1523: binary tournament, the fitter (then earlier) entrant wins
                a, b = (int(v) for v in rng.integers(0, pop_size, size=2))
                parents.append(pop[min((scores[a], a), (scores[b], b))[1]])
            child = parents[0]
            if rng.random() < GA_DEFAULTS["crossover"]:
                child = _order_crossover(rng, parents[0], parents[1])
            if rng.random() < GA_DEFAULTS["mutation"]:
                child = _mutate(rng, child)
            nxt.append(child)
        pop = nxt
    best = min(pop, key=lambda o: (fitness(o), o))
    schedule = compute_order_schedule(problem, best)
    return GAResult(best, schedule, schedule.makespan, len(cache))
