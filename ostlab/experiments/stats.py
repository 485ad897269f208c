"""Uncertainty over object sets: per-cell SD, bootstrap replicates and verdicts (R1971-R1973).

The sets of one M are the experiment's units: set k of M serves every N and every method
(R1940), so a bootstrap replicate draws, for each M, ``sets`` set indices with replacement and
uses the same draw for every N and method (paired).  Replicate 0 is the data itself; a claim's
statistic is computed on every replicate at once.

>>> r = get_replicate_indices(3, (1, 10), boot=4, seed=5)
>>> r[1].shape, bool((r[1][0] == [0, 1, 2]).all())
((5, 3), True)
>>> decide(True, 0.97), decide(True, 0.6), decide(False, 0.01)
('supported', 'inconclusive', 'refuted')
"""

from __future__ import annotations

import numpy as np

__all__ = ["BOOTSTRAP", "BOOTSTRAP_SEED", "CONFIDENCE", "get_replicate_indices", "get_cell_stats", "decide",
           "get_interval"]

#: R1971: bootstrap replicates and the seed of their generator (Choice: large enough that the
#: printed probability moves by under 0.01 between seeds; the seed is fixed so reports are stable).
BOOTSTRAP = 2000
BOOTSTRAP_SEED = 15_1971
#: R1972: a verdict needs the claim to hold (or fail) in at least this share of the replicates.
CONFIDENCE = 0.95


def get_replicate_indices(sets: int, objects: tuple[int, ...], boot: int = BOOTSTRAP,
                          seed: int = BOOTSTRAP_SEED) -> dict[int, np.ndarray]:
    """R1971: for each M (in the given order), a ``(boot + 1) x sets`` array of set indices; row 0 is the identity."""
    rng = np.random.Generator(np.random.PCG64(seed))
    out = {}
    for m in objects:
        draw = rng.integers(0, sets, size=(boot, sets)) if sets else np.zeros((boot, 0), dtype=np.int64)
        out[m] = np.vstack([np.arange(sets)[None, :], draw])
    return out


def get_cell_stats(values: np.ndarray, replicates: np.ndarray) -> dict:
    """R1972: mean, SD over the sets (ddof 1), and the bootstrap 95% percentile interval of the mean."""
    v = np.asarray(values, dtype=float)
    means = v[replicates].mean(axis=1)
    lo, hi = get_interval(means[1:])
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0, "n": int(len(v)),
            "ci_low": lo, "ci_high": hi}


def get_interval(reps: np.ndarray, level: float = CONFIDENCE) -> tuple[float, float]:
    """R1972: the central ``level`` percentile interval of bootstrap replicates."""
    a = (1 - level) / 2 * 100
    return float(np.percentile(reps, a)), float(np.percentile(reps, 100 - a))


def decide(point: bool, probability: float, level: float = CONFIDENCE) -> str:
    """R1973: supported / refuted when the data say so and at least ``level`` of the replicates agree;
    otherwise inconclusive (the verdict flips under resampling)."""
    if point and probability >= level:
        return "supported"
    if not point and probability <= 1 - level:
        return "refuted"
    return "inconclusive"
