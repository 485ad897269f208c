"""HCP's decision rules as pure functions (SPEC.md chapter 13, R1301-R1399).

The reference logic (``ostlab.refimpl.hcp``) calls these; any other implementation must agree
with them bit for bit.

>>> compute_partner_selection([(3, (5, 5)), (1, (9, 9)), (2, (4, 4))], (4, 5), 2)
([2, 3], [1])
>>> compute_backoff(agent=2, attempt=1, base=4)
12
"""

from __future__ import annotations

from typing import Iterable

import networkx as nx

from .scenario import Scenario
from .search import get_path_length
from .world import Cell, get_diameter, get_distance

__all__ = [
    "DEADLOCK_SCHEMES",
    "Stamp",
    "compute_request_stamp",
    "is_outranked",
    "compute_partner_selection",
    "compute_offer_choice",
    "compute_backoff",
    "get_default_timeout",
    "get_default_backoff",
    "is_task_done",
    "is_task_done_by_counts",
    "compute_wait_for_graph",
    "compute_deadlock_cycle",
    "compute_hcp_bound",
    "compute_hcp_step_budget",
]

#: R1330: the deadlock-handling schemes, selected by the protocol option ``deadlock``.
DEADLOCK_SCHEMES = ("none", "priority", "timeout")

#: R1321: a request's priority stamp (found step, finder id); smaller is higher priority.
Stamp = tuple[int, int]


def compute_request_stamp(found_step: int, finder: int) -> Stamp:
    """R1321: a request's stamp is (the step its object was found, the finder's id)."""
    return (found_step, finder)


def is_outranked(own: Stamp, held: Iterable[Stamp]) -> bool:
    """R1331: under ``priority`` a stamp is outranked when a held request has a smaller stamp."""
    return any(h < own for h in held)


def compute_partner_selection(offers: list[tuple[int, Cell]], location: Cell,
                              need: int, moves: int = 8) -> tuple[list[int], list[int]]:
    """R1323: at the window's close choose the ``need`` offerers closest to the object.

    Offers are ``(agent, position stated in its offer)``; closeness is the distance to the
    object's location, ties go to the smaller id.  Returns (chosen, not chosen), each by id.
    """
    ranked = sorted((get_distance(pos, location, moves), agent) for agent, pos in offers)
    chosen = sorted(agent for _, agent in ranked[:need])
    rest = sorted(agent for _, agent in ranked[need:])
    return chosen, rest


def compute_offer_choice(held: dict[int, tuple[Stamp, int]]) -> int | None:
    """R1322: a free agent offers to the held request with the smallest (stamp, requester).

    ``held`` maps requester -> (stamp, attempt).  None when no request is held.
    """
    if not held:
        return None
    return min(held, key=lambda r: (held[r][0], r))


def get_default_timeout(scenario: Scenario) -> int:
    """R1332: the default timeout: one reach plus one carry across the area, plus 4 latencies."""
    return 2 * get_diameter(scenario.area, scenario.moves) + 4 * scenario.latency


def get_default_backoff(scenario: Scenario) -> int:
    """R1332: the default back-off unit: 4 latencies (longer than one offer round trip)."""
    return 4 * scenario.latency


def compute_backoff(agent: int, attempt: int, base: int) -> int:
    """R1332: after the k-th timeout (``attempt`` k >= 1) of its request agent j backs off for
    ``base * (j + k)`` steps: agents timing out together back off for distinct times."""
    return base * (agent + attempt)


def is_task_done(agents: int, found_counts: dict[int, int], delivered: int) -> bool:
    """R1340: an agent knows the task is done once it knows every agent's found count
    (search_done from all N) and has counted that many deliveries."""
    return is_task_done_by_counts(agents, len(found_counts), sum(found_counts.values()), delivered)


def is_task_done_by_counts(agents: int, known: int, found: int, delivered: int) -> bool:
    """R1340: the same from the counts: ``known`` found counts known, ``found`` their sum.

    >>> is_task_done_by_counts(3, 3, 5, 5), is_task_done_by_counts(3, 2, 5, 5)
    (True, False)
    """
    return known == agents and delivered == found


def compute_wait_for_graph(requesters: dict[int, set[int]], blocked_by: dict[int, int]) -> nx.DiGraph:
    """R1335: the wait-for graph: requester R -> requester Z when an agent outside R's group is
    held in Z's group (Z itself, or a partner accepted by Z) and so cannot offer to R.

    ``requesters`` maps each requester still short of partners to its group (itself and its
    accepted partners); ``blocked_by`` maps every agent that cannot offer to the requester whose
    group holds it.
    """
    g = nx.DiGraph()
    g.add_nodes_from(sorted(requesters))
    for r in sorted(requesters):
        for agent in sorted(blocked_by):
            z = blocked_by[agent]
            if agent not in requesters[r] and z != r:
                g.add_edge(r, z)
    return g


def compute_deadlock_cycle(graph: nx.DiGraph) -> list[int] | None:
    """R1335: the cycle reported: found from the smallest node that lies on one, rotated to start
    at its smallest agent.  None if the graph has no cycle.

    >>> compute_deadlock_cycle(nx.DiGraph([(3, 1), (1, 3), (2, 1)]))
    [1, 3]
    """
    for start in sorted(graph.nodes):
        try:
            edges = nx.find_cycle(graph, source=start)
        except nx.NetworkXNoCycle:
            continue
        cycle = [u for u, _ in edges]
        k = cycle.index(min(cycle))
        return cycle[k:] + cycle[:k]
    return None


def compute_hcp_bound(scenario: Scenario, timeout: int = 0, backoff: int = 0) -> int:
    """R1350: a generous (not proven) bound on an HCP run: the longest uninterrupted sweep, then
    per object one request round (2 latencies), a reach, a carry and a return (a diameter each),
    plus each scheme's waiting (a timeout and the largest back-off), and one latency to learn the end."""
    d, lat, m, n = get_diameter(scenario.area, scenario.moves), scenario.latency, len(scenario.objects), scenario.agents
    sweep = max(get_path_length(scenario.get_start(j), p, scenario.moves) for j, p in enumerate(scenario.sweep_paths))
    per_object = 3 * d + 4 * lat + timeout + backoff * (n + m)
    return sweep + m * per_object + lat


def compute_hcp_step_budget(scenario: Scenario, timeout: int = 0, backoff: int = 0) -> int:
    """R1350: HCP's step budget: twice the bound plus 64; a run past it does not terminate."""
    return 2 * compute_hcp_bound(scenario, timeout, backoff) + 64
