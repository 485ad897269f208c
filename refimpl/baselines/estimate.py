"""L, the paper's "estimated lower bound" (§5): an idealised model, an estimate and not a bound (R1550-R1556).

Every agent sweeps its own subarea; helpers are always available, waiting at the centres of
their subareas; the finder picks the partners closest to the object; an agent's time is its
search time plus the processing time of the objects in its subarea; L is the largest agent time.

>>> from ostlab.spec.scenario import get_default_scenario
>>> s = get_default_scenario()
>>> e = compute_estimated_lower_bound(s)
>>> e.value == max(e.agent_times)
True
"""

from __future__ import annotations

from dataclasses import dataclass

from ...spec.scenario import Scenario
from ...spec.search import get_owner
from ...spec.termination import get_search_end
from ...spec.world import Cell, Rect, get_distance

__all__ = ["Estimate", "get_subarea_centre", "compute_processing_time", "compute_estimated_lower_bound"]


@dataclass(frozen=True)
class Estimate:
    """R1555: L and its parts: each agent's time, search time and per-object processing times."""

    value: int
    agent_times: tuple[int, ...]
    search_times: tuple[int, ...]
    processing: tuple[tuple[int, int, int], ...]  # (object id, finder, processing time)


def get_subarea_centre(rect: Rect) -> Cell:
    """R1551: the centre of a subarea, rounded down: ((x0 + x1) // 2, (y0 + y1) // 2)."""
    return ((rect.x0 + rect.x1) // 2, (rect.y0 + rect.y1) // 2)


def compute_processing_time(location: Cell, destination: Cell, agents_needed: int, finder: int,
                            centres: list[Cell], moves: int = 8) -> int:
    """R1552-R1553: the wait for the n_i - 1 closest helpers, the carry, and the finder's way back."""
    others = sorted((get_distance(c, location, moves), k) for k, c in enumerate(centres) if k != finder)
    wait = others[agents_needed - 2][0] if agents_needed >= 2 else 0
    carry = get_distance(location, destination, moves)
    return wait + carry + carry


def compute_estimated_lower_bound(scenario: Scenario) -> Estimate:
    """R1550-R1555: L = max_j (T_j + the processing times of the objects in agent j's subarea)."""
    cols, rows = scenario.partition_shape
    centres = [get_subarea_centre(r) for r in scenario.subareas]
    search = [get_search_end(scenario, j) for j in range(scenario.agents)]
    times = list(search)
    processing = []
    for o in scenario.objects:
        finder = get_owner(o.location, scenario.area, cols, rows)
        t = compute_processing_time(o.location, o.destination, o.agents_needed, finder, centres, scenario.moves)
        times[finder] += t
        processing.append((o.id, finder, t))
    return Estimate(max(times), tuple(times), tuple(search), tuple(processing))
