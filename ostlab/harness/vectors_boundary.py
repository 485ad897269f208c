"""The corpus's boundary vectors (CONFORMANCE.md R1847-R1849): each reaches boundaries of the rules'
parameters that fewer than two other vectors reached (``ostlab.harness.boundaries`` computes which).

``build_corpus`` (``vectors.py``) appends these under ids of their own (``*/boundary-NNN-*``), so no
other vector changes.  The keyframe intervals divide some runs' length, so that a run also ends on a
keyframe step (R1106's boundary).
"""

from __future__ import annotations

from .vectors_coverage import build_named_vectors

__all__ = ["BOUNDARY_RUNS", "BOUNDARY_AGENTS", "build_boundary_vectors"]

#: R1849: run vectors: (name, description, protocol, protocol options, scenario arguments, keyframe interval).
BOUNDARY_RUNS: list[tuple[str, str, str, dict, dict, int]] = [
    ("ccp-no-objects", "CCP without objects (M = 0): an empty schedule; the run ends on a keyframe step (R706, "
     "R1106)", "ccp", {}, dict(n=2, m=0, seed=0, nmax=1, w=6, h=4), 7),
    ("ccp-batch-no-objects", "ccp-batch without objects: no batch starts, coordination is over at S (R1423, "
     "R1113); the run ends on a keyframe step", "ccp-batch", {"batch_size": 2}, dict(n=2, m=0, seed=0, nmax=1, w=6, h=4),
     7),
    ("hcp-no-objects", "HCP without objects: every agent knows the task is done from the search_done messages "
     "(R1340); the run ends on a keyframe step", "hcp", {}, dict(n=3, m=0, seed=0, nmax=1, w=8, h=6), 11),
    ("ccp-one-object", "CCP with one object (M = 1): one round; the run ends on a keyframe step", "ccp", {},
     dict(n=3, m=1, seed=5, nmax=2, w=9, h=7), 7),
    ("hcp-one-object", "HCP (priority) with one object needing help: one request, more offers than needed (R1323)",
     "hcp", {"deadlock": "priority"}, dict(n=3, m=1, seed=5, nmax=3, w=9, h=7), 10),
    ("ccp-batch-one-agent", "ccp-batch with N = 1 and K = 3: broadcasts to nobody (R1110), a batch of exactly K, "
     "then a smaller final batch (R1421, R1423)", "ccp-batch", {"batch_size": 3},
     dict(n=1, m=4, seed=2, nmax=1, w=8, h=5), 10),
    ("hcp-one-agent-latency-2", "HCP with N = 1, latency 2 and the default scheme: broadcasts to nobody, no help "
     "needed (R1110, R1302); the run ends on a keyframe step", "hcp", {}, dict(n=1, m=3, seed=2, nmax=1, w=8, h=5,
                                                                              lat=2), 11),
    ("ccp-batch-k-above-m", "ccp-batch with K = 5 > M = 3: one batch, at S, as plain CCP (R1426); the run ends on a "
     "keyframe step", "ccp-batch", {"batch_size": 5}, dict(n=3, m=3, seed=4, nmax=2, w=10, h=7), 9),
    ("ccp-batch-default-latency-2", "ccp-batch with the default K = 4 and latency 2 (R1403, R1420): a full batch, "
     "then a smaller final one", "ccp-batch", {}, dict(n=3, m=6, seed=6, nmax=2, w=10, h=7, lat=2), 10),
    ("hcp-timeout-defaults-latency-2", "HCP under timeout with the default timeout and back-off, latency 2: "
     "requests time out after 2D + 4 x latency and back off for 4 x latency x (j + k) (R1332)", "hcp",
     {"deadlock": "timeout"}, dict(n=3, m=4, seed=0, nmax=3, w=6, h=6, lat=2), 11),
    ("ccp-rows-do-not-divide-height", "CCP with N = 6 in a 3x2 partition of a 12 x 7 area: rows of heights 3 and 4 "
     "(R402)", "ccp", {}, dict(n=6, m=6, seed=3, nmax=2, w=12, h=7), 10),
    ("hcp-rows-do-not-divide-height", "HCP (priority) with N = 6 in a 3x2 partition of a 12 x 7 area (R402)", "hcp",
     {"deadlock": "priority"}, dict(n=6, m=6, seed=3, nmax=3, w=12, h=7), 10),
]

#: R1849: agent vectors: (name, description, protocol, protocol options, scenario arguments, played agents).
BOUNDARY_AGENTS: list[tuple[str, str, str, dict, dict, list[int]]] = [
    ("ccp-no-objects", "CCP without objects; the implementation plays agent 1 (R706)", "ccp", {},
     dict(n=2, m=0, seed=0, nmax=1, w=6, h=4), [1]),
    ("ccp-batch-no-objects", "ccp-batch without objects; the implementation plays agent 0, which finishes the "
     "coordination with no batch (R1423)", "ccp-batch", {"batch_size": 2}, dict(n=2, m=0, seed=0, nmax=1, w=6, h=4), [0]),
    ("hcp-no-objects", "HCP without objects; the implementation plays agents 0 and 2 (R1340)", "hcp", {},
     dict(n=3, m=0, seed=0, nmax=1, w=8, h=6), [0, 2]),
    ("ccp-one-agent", "CCP with N = 1 and one object: the implementation plays the only agent (R1110)", "ccp", {},
     dict(n=1, m=1, seed=1, nmax=1, w=7, h=5), [0]),
    ("ccp-batch-one-agent", "ccp-batch with N = 1 and K = 3; the implementation plays the only agent", "ccp-batch",
     {"batch_size": 3}, dict(n=1, m=4, seed=2, nmax=1, w=8, h=5), [0]),
    ("ccp-batch-k-above-m", "ccp-batch with K = 5 > M = 3 (R1426); the implementation plays agent 2", "ccp-batch",
     {"batch_size": 5}, dict(n=3, m=3, seed=4, nmax=2, w=10, h=7), [2]),
    ("ccp-batch-default-latency-2", "ccp-batch with the default K and latency 2; the implementation plays agent 1",
     "ccp-batch", {}, dict(n=3, m=6, seed=6, nmax=2, w=10, h=7, lat=2), [1]),
    ("hcp-timeout-defaults-latency-2", "HCP under timeout with the defaults and latency 2, whose requests time out "
     "and back off; the implementation plays every agent (R1332, R1828)", "hcp", {"deadlock": "timeout"},
     dict(n=3, m=4, seed=7, nmax=3, w=6, h=6, lat=2), [0, 1, 2]),
    ("ccp-rows-do-not-divide-height", "CCP in a 3x2 partition of a 12 x 7 area; the implementation plays agents 3 "
     "and 4 (R402)", "ccp", {}, dict(n=6, m=6, seed=3, nmax=2, w=12, h=7), [3, 4]),
]


def build_boundary_vectors(levels: tuple[str, ...]) -> tuple[list[dict], dict[str, bytes]]:
    """R1849: (vectors, blobs) of the boundary vectors, for the levels asked."""
    return build_named_vectors(levels, "boundary", BOUNDARY_RUNS, BOUNDARY_AGENTS, ["R1813", "R1814", "R1849"],
                               ["R1820", "R1827", "R1849"])
