"""Termination: the step budget and the predicted timeline of a CCP run (SPEC.md chapters 9-10).

>>> from ostlab.spec.scenario import get_default_scenario
>>> s = get_default_scenario()
>>> get_search_end(s, 0), compute_step_budget(s) > compute_ccp_bound(s)
(3397, True)
"""

from __future__ import annotations

from .scenario import Scenario
from .search import get_path_length
from .world import get_diameter

__all__ = ["get_search_end", "compute_ccp_bound", "compute_step_budget", "get_coordination_start"]


def get_search_end(scenario: Scenario, agent: int) -> int:
    """R405: T_j, the step in which agent j's search completes: its base-to-end path length."""
    ends = scenario.get_derived("search_ends", lambda: [get_path_length(scenario.get_start(j), p, scenario.moves)
                                                        for j, p in enumerate(scenario.sweep_paths)])
    return ends[agent]


def get_coordination_start(scenario: Scenario) -> int:
    """R702: S = max_j T_j + latency, the step in which every agent starts coordinating."""
    return max(get_search_end(scenario, j) for j in range(scenario.agents)) + scenario.latency


def compute_ccp_bound(scenario: Scenario) -> int:
    """R902: an upper bound on a fault-free CCP makespan.

    S + M * latency (coordination), then each object adds at most one reach and one carry,
    each at most the area's diameter.
    """
    m = len(scenario.objects)
    return get_coordination_start(scenario) + m * scenario.latency + 2 * m * get_diameter(scenario.area, scenario.moves)


def compute_step_budget(scenario: Scenario, factor: int = 2) -> int:
    """R903: the step budget: ``factor`` times the CCP bound plus 64; a run past it does not terminate."""
    return factor * compute_ccp_bound(scenario) + 64
