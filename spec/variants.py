"""Rules of the CCP variants (SPEC.md chapter 14, R1401-R1499).

>>> COORDINATOR
0
>>> compute_batch_trigger(announced=5, batched=2, batch_size=3)
True
"""

from __future__ import annotations

from .coordination import CoordinationState, compute_assigned_agents, compute_threshold
from .world import get_distance

__all__ = ["COORDINATOR", "DEFAULT_BATCH_SIZE", "is_result_consistent", "compute_batch_trigger"]

#: R1410: the coordinator of ccp-coordinator is agent 0.
COORDINATOR = 0

#: R1420: the default batch size K of ccp-batch.
DEFAULT_BATCH_SIZE = 4


def is_result_consistent(state: CoordinationState, object_id: int, agents: tuple[int, ...], start: int,
                         finish: int) -> bool:
    """R1413: a result agrees with a replica when the replica would assign the same agents and times."""
    obj = state.objects[object_id]
    want_start = compute_threshold(state, object_id)
    return (compute_assigned_agents(state, object_id) == tuple(agents) and want_start == start
            and finish == start + get_distance(obj.location, obj.destination, state.moves))


def compute_batch_trigger(announced: int, batched: int, batch_size: int) -> bool:
    """R1421: a batch starts once at least K announced objects are not yet in a batch."""
    return announced - batched >= batch_size
