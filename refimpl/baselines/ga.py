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
from typing import Callable

import numpy as np

from ...spec.coordination import Problem, Schedule, compute_schedule
from ...spec.errors import InputError
from .decode import compute_order_schedule, make_makespan_decoder

__all__ = ["GAResult", "GA_DEFAULTS", "compute_ga_schedule", "evolve_orders", "compute_generation_draws",
           "get_insertion_index",
           "compute_order_crossover", "compute_insertion"]

#: R1523: at most this many (child, gene) entries of precomputed draws per block of generations.
DRAW_BLOCK = 2 ** 20

#: R1521: default parameters.
GA_DEFAULTS = {"population": 40, "generations": 100, "crossover": 0.9, "mutation": 0.3, "elite": 2, "tournament": 2}


@dataclass(frozen=True)
class GAResult:
    """R1525: the best order found, its schedule and makespan, and the fitness evaluations spent."""

    order: tuple[int, ...]
    schedule: Schedule
    makespan: int
    evaluations: int


def compute_generation_draws(rng: np.random.Generator, generations: int, children: int, pop_size: int,
                             m: int) -> dict:
    """R1523: every generation's random numbers: one ``rng.random((generations, children, 10))`` call.

    Row (g, c) holds child c of generation g's uniforms u0..u9; an integer below K is
    ``floor(u * K)`` in float64. (One call for all generations draws the same numbers, in the
    same order, as one ``rng.random((children, 10))`` call per generation.)
    """
    u = rng.random((generations, children, 10))
    k = np.array([pop_size] * 4 + [m + 1, m, m, m - 1], dtype=np.float64)
    v = (u[..., :8] * k).astype(np.int64)  # entrants a1, b1, a2, b2; cut points x, y; src, dst
    v[..., 5::2] += v[..., 5::2] >= v[..., 4::2]  # y and dst skip x and src: two distinct values each
    return {"tournaments": v[..., :4], "lo": np.minimum(v[..., 4], v[..., 5]), "hi": np.maximum(v[..., 4], v[..., 5]),
            "src": v[..., 6], "dst": v[..., 7], "crossover": u[..., 8] < GA_DEFAULTS["crossover"],
            "mutation": u[..., 9] < GA_DEFAULTS["mutation"]}


def compute_order_crossover(p1: np.ndarray, p2: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """R1523: OX1 row by row: keep p1[lo:hi] in place, fill the other positions with p2's remaining genes in p2's order.

    Rows of ``p1`` and ``p2`` are permutations of 0..M-1.

    >>> compute_order_crossover(np.array([[3, 1, 4, 0, 5, 2]]), np.array([[5, 4, 3, 2, 1, 0]]),
    ...                         np.array([2]), np.array([4])).tolist()
    [[5, 3, 4, 0, 2, 1]]
    """
    k = np.arange(p1.shape[1])
    lo, hi = lo[:, None], hi[:, None]
    return _ox1(p1, p2, lo, hi, (k < lo) | (k >= hi), (np.arange(len(p1)) * p1.shape[1])[:, None], k)


def _ox1(p1, p2, lo, hi, outside, offsets, k):
    """R1523: OX1 with the cut points as columns, the positions outside them, and each row's flat offset."""
    where1 = np.empty_like(p1)
    where1.ravel()[offsets + p1] = k  # position of every gene in p1
    at2 = where1.take(offsets + p2)  # for p2's genes, their positions in p1 (flat take: faster than 2-D indexing)
    child = p1.copy()
    child[outside] = p2[(at2 < lo) | (at2 >= hi)]  # row-major, and each row has as many of both
    return child


def get_insertion_index(src: np.ndarray, dst: np.ndarray, m: int) -> np.ndarray:
    """R1523: for insertion (src -> dst), the source position of every position of the mutated order."""
    k = np.arange(m)
    s, d = src[..., None], dst[..., None]
    idx = k + ((k >= s) & (k < d)) - ((k > d) & (k <= s))  # the genes between shift by one
    return np.where(k == d, s, idx)


def compute_insertion(orders: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """R1523: insertion mutation row by row: remove the gene at src and insert it at dst (src != dst).

    >>> compute_insertion(np.array([[0, 1, 2, 3], [0, 1, 2, 3]]), np.array([0, 3]), np.array([2, 1])).tolist()
    [[1, 2, 0, 3], [0, 3, 1, 2]]
    """
    return orders[np.arange(orders.shape[0])[:, None], get_insertion_index(src, dst, orders.shape[1])]


def compute_ga_schedule(problem: Problem, seed: int = 0, population: int | None = None,
                        generations: int | None = None, seed_with_ccp: bool = False,
                        progress: Callable[[int], None] | None = None) -> GAResult:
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
    progress : callable, optional
        Called with 1 after each generation (a progress bar; never changes the result).

    Returns
    -------
    GAResult
        The best order, its schedule and makespan, and the number of distinct orders evaluated.
    """
    pop, fit, cache = evolve_orders(problem, seed=seed, population=population, generations=generations,
                                    seed_with_ccp=seed_with_ccp, progress=progress)
    ids = sorted(o.id for o in problem.objects)
    best = pop[get_ranking(pop, fit, get_order_code_weights(len(ids)))[0]]
    order = tuple(ids[k] for k in best.tolist())
    schedule = compute_order_schedule(problem, order)
    return GAResult(order, schedule, schedule.makespan, len(cache))


def get_ranking(pop: np.ndarray, fit: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """R1524-R1525: the indices of ``pop`` by (fitness, order), best first (``weights`` from below)."""
    return np.lexsort(np.vstack([(pop @ weights).T[::-1], fit]))


def get_order_code_weights(m: int) -> np.ndarray:
    """R1523: an (M, Q) matrix W such that ``orders @ W`` compares like the orders, column by column.

    Positions are cut into Q chunks of w genes, M ** w < 2 ** 63; chunk q is the base-M number
    its genes form, so comparing the codes lexicographically compares the orders position by position.

    >>> (np.array([[1, 0, 2], [0, 2, 1]]) @ get_order_code_weights(3)).tolist()
    [[11], [7]]
    """
    w = 1
    while m ** (w + 1) < 2 ** 63 and w < m:
        w += 1
    weights = np.zeros((m, max(1, -(-m // w))), dtype=np.int64)
    for i in range(m):
        q, end = i // w, min(m, (i // w + 1) * w)
        weights[i, q] = m ** (end - 1 - i)
    return weights


def evolve_orders(problem: Problem, seed: int = 0, population: int | None = None, generations: int | None = None,
                  seed_with_ccp: bool = False, progress: Callable[[int], None] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, dict[bytes, int]]:
    """R1520-R1524: the last population (rows of object indices), its fitnesses, and every evaluated order.

    Object index k stands for the k-th smallest object id; the cache maps ``row.tobytes()`` of
    every distinct order evaluated to its makespan.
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
    ids = sorted(o.id for o in problem.objects)
    m = len(ids)
    cache: dict[bytes, int] = {}
    decode = make_makespan_decoder(problem)

    width = 8 * m  # bytes of one row

    def fitness(orders: np.ndarray) -> np.ndarray:
        buf = orders.tobytes()
        keys = [buf[i:i + width] for i in range(0, len(buf), width)] if width else [b""] * len(orders)
        new: dict[bytes, int] = {}
        for r, key in enumerate(keys):
            if key not in cache and key not in new:
                new[key] = r
        if new:
            rows = list(new.values())
            for key, v in zip(new, decode(orders[rows]).tolist()):
                cache[key] = v
        return np.array([cache[key] for key in keys], dtype=np.int64)

    # R1522: random permutations (CCP's order only on request).
    pop = np.array([rng.permutation(m) for _ in range(pop_size)], dtype=np.int64).reshape(pop_size, m)
    if seed_with_ccp:
        index = {oid: k for k, oid in enumerate(ids)}
        pop[0] = [index[a.object] for a in compute_schedule(problem).assignments]
    fit = fitness(pop)
    elite = min(GA_DEFAULTS["elite"], pop_size)
    children = pop_size - elite
    gens = gens if m >= 2 else 0
    if not gens:
        return pop, fit, cache
    k = np.arange(m)
    offsets, order_rank = (np.arange(children) * m)[:, None], np.arange(pop_size)
    rank = np.empty(pop_size, dtype=np.int64)
    weights = get_order_code_weights(m)
    block = max(1, min(gens, DRAW_BLOCK // max(1, children * m)))  # generations drawn together (bounded memory)
    for start in range(0, gens, block):
        # R1523: a block of generations' draws in one call (the same numbers as one call per generation);
        # no crossover = OX1 with cuts (0, M), no mutation = the identity move.
        d = compute_generation_draws(rng, min(block, gens - start), children, pop_size, m)
        lo = np.where(d["crossover"], d["lo"], 0)[..., None]
        hi = np.where(d["crossover"], d["hi"], m)[..., None]
        outside = (k < lo) | (k >= hi)
        move = np.where(d["mutation"][..., None], get_insertion_index(d["src"], d["dst"], m), k) + offsets
        first, second = d["tournaments"][..., 0::2], d["tournaments"][..., 1::2]
        for g in range(len(lo)):
            rank[np.argsort(fit, kind="stable")] = order_rank  # the (f, index) order of tournaments
            a, b = first[g], second[g]
            winners = np.where(rank[a] <= rank[b], a, b)
            child = _ox1(pop[winners[:, 0]], pop[winners[:, 1]], lo[g], hi[g], outside[g], offsets, k)
            child = child.take(move[g])  # flat indices of each row's moved genes
            keep = get_ranking(pop, fit, weights)[:elite]  # R1524: elites by (f, order)
            pop = np.concatenate([pop[keep], child])
            fit = np.concatenate([fit[keep], fitness(child)])
            if progress is not None:
                progress(1)
    return pop, fit, cache
