"""How much memory a run needs, computed from its scenario and options before it starts (SPEC.md R1995).

A run's memory is dominated by a few counts that the scenario fixes: the agents N, the objects M,
the sweeps' waypoints P (R403), the carrier slots S = sum of n_i (the schedule), and, where every
agent keeps its own tables of the others (the step engine, a faulty run, ccp-batch), N^2 and N M.
:func:`compute_memory_need` adds them with the constants of R1995, measured by
``ostlab bench scale --memory`` and rounded up, so the figure is an estimate from above of the
run's peak resident memory; ``ostlab run`` refuses a run whose need exceeds the limit (R210).

>>> from ostlab.spec.scenario import get_default_scenario
>>> need = compute_memory_need(get_default_scenario(), engine="fast")
>>> need.shared, need.total < 128 * 2**20
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from ..spec.scenario import Scenario
from ..spec.search import get_sweep_waypoint_count
from .channel import PerfectChannel
from .configuration import RunOptions
from .faults import make_channel

__all__ = ["MemoryNeed", "compute_memory_need", "is_fleet_shared", "get_regime", "format_bytes", "get_waypoint_count",
           "MEMORY_CONSTANTS", "PAIR_CONSTANTS"]

#: R1995: bytes per unit of each count (measured by ``ostlab bench scale --memory``, rounded up)
MEMORY_CONSTANTS = {
    "base": 80 << 20,  # the interpreter, numpy and ostlab loaded, with a run's fixed parts
    "agent": 4096,  # an agent: its body, modules, knowledge, sense plan, wake-ups
    "object": 3072,  # an object: the scenario's, the world's, its rounds, messages and plans
    "waypoint": 160,  # a sweep waypoint (R403): the path, its copy and its arrival step
    "carrier": 128,  # a carrier slot (sum of n_i): the schedule, the tasks and the summary
    "trace_base": 16 << 20,  # a recorded run: the trace writer's fixed part ...
    "trace_agent": 48 << 10,  # ... per agent (keyframes, pictures) ...
    "trace_object": 32 << 10,  # ... and per object
}

#: R1995: bytes per agent pair (N^2) and per agent-object pair (N M) where agents keep their own tables
#: of the others, by protocol and regime: the step engine; under faults (either engine: the copies
#: are per recipient and replicas may differ); the fast engine over the perfect channel (0 where the
#: fleet's tables hold the broadcasts, R1988)
PAIR_CONSTANTS = {
    "ccp": {"step": (320, 768), "faults": (768, 768), "fast": (0, 0)},
    "ccp-coordinator": {"step": (320, 768), "faults": (768, 768), "fast": (0, 0)},
    "ccp-batch": {"step": (320, 768), "faults": (768, 768), "fast": (160, 256)},
    "hcp": {"step": (64, 64), "faults": (128, 256), "fast": (0, 0)},
}


def get_regime(options: RunOptions, engine: str) -> str:
    """R1995: ``faults`` for a run with a fault schedule or a fault-tolerance option, else the engine's name
    (a protocol the fast engine lacks runs on the step engine, R1906)."""
    if type(make_channel(options)) is not PerfectChannel:
        return "faults"
    if engine == "fast":
        from .fast.engine import is_fast_supported

        return "fast" if is_fast_supported(options.protocol) else "step"
    return "step"


@dataclass(frozen=True)
class MemoryNeed:
    """R1995: a run's memory need (bytes) and what it is made of."""

    total: int
    terms: tuple[tuple[str, int], ...]  # (count name, bytes), the largest first
    shared: bool  # whether the fleet's tables hold the broadcasts and no pair term applies (R1988)

    def describe(self) -> str:
        """The need and its two largest parts, for a one-line message."""
        parts = ", ".join(f"{name} {format_bytes(b)}" for name, b in self.terms[:2] if b)
        return f"about {format_bytes(self.total)} ({parts})"


def format_bytes(n: float) -> str:
    """A size in binary units: ``format_bytes(3 << 30) == '3.0 GiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def is_fleet_shared(options: RunOptions, engine: str) -> bool:
    """R1988, R1995: whether the run is on the fast engine over the perfect channel (no fault schedule,
    no fault-tolerance option), where broadcasts are filed once for the fleet."""
    return get_regime(options, engine) == "fast"


def get_waypoint_count(scenario: Scenario) -> int:
    """R403: the waypoints of every agent's sweep, counted without building the sweeps."""
    r, sweep = scenario.sensor_range, scenario.sweep
    counts: dict[tuple[int, int], int] = {}
    total = 0
    for rect in scenario.subareas:  # at most four shapes of subarea (R402), each counted once
        shape = (rect.width, rect.height)
        if shape not in counts:
            counts[shape] = get_sweep_waypoint_count(rect, r, sweep)
        total += counts[shape]
    return total


def compute_memory_need(scenario: Scenario, options: RunOptions = RunOptions(), engine: str = "fast",
                        recording: bool = False) -> MemoryNeed:
    """R1995: the memory a run needs, from its scenario, options and engine, before it starts.

    ``recording``: a sink records the events into a trace (the writer's part is added).
    """
    c = MEMORY_CONSTANTS
    n, m = scenario.agents, len(scenario.objects)
    regime = get_regime(options, engine)
    pair, object_pair = PAIR_CONSTANTS.get(options.protocol, PAIR_CONSTANTS["ccp"])[regime]
    terms = {"agents": n * c["agent"], "objects": m * c["object"],
             "waypoints": get_waypoint_count(scenario) * c["waypoint"],
             "carrier slots": sum(o.agents_needed for o in scenario.objects) * c["carrier"],
             "agent pairs": n * n * pair, "agent-object pairs": n * m * object_pair}
    if recording:
        terms["trace"] = c["trace_base"] + n * c["trace_agent"] + m * c["trace_object"]
    ordered = tuple(sorted(terms.items(), key=lambda t: (-t[1], t[0])))
    return MemoryNeed(c["base"] + sum(terms.values()), ordered, regime == "fast" and pair == 0)
