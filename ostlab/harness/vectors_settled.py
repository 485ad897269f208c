"""The vectors of the readings SPEC_VERSION 2.0.0 settled (CONFORMANCE.md R1888-R1889).

Each vector was searched for (among the scenarios of R206's generator) so that the reference's run
differs from the run the other reading of its rule gives; ``tests/test_conform_settled.py`` plants
each other reading in the reference and shows the vector fails it.  ``build_corpus`` (``vectors.py``)
appends these under ids of their own (``*/settle-NNN-*``), so no other vector changes.
"""

from __future__ import annotations

from .vectors_coverage import build_named_vectors

__all__ = ["SETTLED_RUNS", "SETTLED_AGENTS", "build_settled_vectors"]

#: R1888: run vectors: (name, description, rules, protocol, protocol options, scenario arguments, keyframe interval).
SETTLED_RUNS: list[tuple[str, str, list[str], str, dict, dict, int]] = [
    ("hcp-deadlock-cycle", "HCP without deadlock handling: three requesters deadlock, two of them with accepted "
     "partners of smaller ids; the detail's cycle is the depth-first search's, successors by the smallest agent "
     "of their group ([1, 3]), not the two smallest requesters ([1, 2]) (SPEC.md R1335)", ["R1335", "R1113"], "hcp",
     {"deadlock": "none"}, dict(n=5, m=9, seed=590, nmax=5, w=12, h=6), 5),
    ("hcp-release-older-attempt", "HCP under timeout (timeout 8, backoff 1), latency 2: offers for a timed-out "
     "attempt arrive after the requester asked again; it releases them naming their own attempt 0, not its "
     "open attempt 1, so the offerers keep holding attempt 1 and offer to it (SPEC.md R1323, R1313)",
     ["R1323", "R1313", "R1352"], "hcp", {"deadlock": "timeout", "timeout": 8, "backoff": 1},
     dict(n=3, m=6, seed=20, nmax=3, w=10, h=8, lat=2), 10),
    ("hcp-deadlock-cycle-rotated", "HCP without deadlock handling: requesters 2, 3 and 4 deadlock, 4's group holding "
     "agent 0 and 3's agent 1; the search from 2 goes to 4, then 3, and closes [4, 3], reported rotated to its "
     "smallest agent, [3, 4] (SPEC.md R1335)", ["R1335", "R1113"], "hcp", {"deadlock": "none"},
     dict(n=5, m=14, seed=230, nmax=4, w=15, h=6, partition=(5, 1)), 10),
]

#: R1888: agent vectors: (name, description, rules, protocol, protocol options, scenario arguments, played agents).
SETTLED_AGENTS: list[tuple[str, str, list[str], str, dict, dict, list[int]]] = [
    ("hcp-release-older-attempt", "run/settle-002's scenario with the implementation playing the requester 1, "
     "whose releases of attempt-0 offers name attempt 0, and the offerer 0, which keeps holding attempt 1 "
     "(SPEC.md R1323, R1313; CONFORMANCE.md R1853-R1854)", ["R1323", "R1313", "R1853", "R1854"], "hcp",
     {"deadlock": "timeout", "timeout": 8, "backoff": 1}, dict(n=3, m=6, seed=20, nmax=3, w=10, h=8, lat=2), [0, 1]),
    ("hcp-deadlock-cycle-plays-everyone", "run/settle-001's deadlock with the implementation playing every agent: "
     "the harness's account of them decides the deadlock and its cycle (SPEC.md R1335; CONFORMANCE.md R1854)",
     ["R1335", "R1854"], "hcp", {"deadlock": "none"}, dict(n=5, m=9, seed=590, nmax=5, w=12, h=6), [0, 1, 2, 3, 4]),
    ("hcp-deadlock-cycle-rotated-plays-requesters", "run/settle-003's deadlock with the implementation playing the "
     "requesters 2, 3 and 4: the harness's account of them decides the deadlock and its rotated cycle (SPEC.md R1335; "
     "CONFORMANCE.md R1854)", ["R1335", "R1854"], "hcp", {"deadlock": "none"},
     dict(n=5, m=14, seed=230, nmax=4, w=15, h=6, partition=(5, 1)), [2, 3, 4]),
]


def build_settled_vectors(levels: tuple[str, ...]) -> tuple[list[dict], dict[str, bytes]]:
    """R1888: (vectors, blobs) of the settled readings, for the levels asked."""
    runs = [(name, desc, protocol, popts, sargs, kf, rules)
            for name, desc, rules, protocol, popts, sargs, kf in SETTLED_RUNS]
    agents = [(name, desc, protocol, popts, sargs, played, rules)
              for name, desc, rules, protocol, popts, sargs, played in SETTLED_AGENTS]
    return build_named_vectors(levels, "settle", runs, agents, ["R1813", "R1814", "R1888"], ["R1820", "R1855", "R1888"])
