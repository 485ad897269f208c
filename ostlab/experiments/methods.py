"""The compared methods as sweep tasks (R1930-R1934), and which of them this build provides.

Every method maps a scenario (given by its generator arguments, R206) to a makespan in steps:

- ``C``: CCP simulated by the fast engine (R1901); the run's makespan.
- ``H``: HCP simulated (protocol ``hcp``), when this build has it.
- ``G``: the GA (paper §5 "G") on CCP's coordination problem, when the baselines are present.
- ``L``: the paper's estimated lower bound (an ideal model, *not* a bound), when present.
- ``LB``: the provable lower bound on every search-then-coordinate run (CCP with any schedule).
- ``LBA``: the provable lower bound on every run of every protocol (for H).
- ``OPT``: Optimal-OST on CCP's coordination problem (small instances only).
- ``CS``: CCP's coordination algorithm alone on that problem (for the optimality gap).

A method whose code is missing is reported as "not available yet" by :func:`get_unavailable`.
"""

from __future__ import annotations

from functools import lru_cache

from ..refimpl.engine import RunOptions
from ..spec.machines import PROTOCOLS
from ..spec.scenario import Scenario, generate_scenario
from ..spec.world import Area
from .registry import register_task

__all__ = ["METHOD_NAMES", "SCENARIO_OPTIONS", "BASES", "get_base_cell", "get_unavailable", "make_scenario",
           "compute_method", "estimate_method_cost"]

#: R1930: the methods and what they are.
METHOD_NAMES = {
    "C": "CCP (simulated, fast engine)",
    "H": "HCP (simulated)",
    "G": "GA on CCP's coordination problem",
    "L": "paper's estimated lower bound (ideal model)",
    "LB": "provable lower bound, search-then-coordinate runs",
    "LBA": "provable lower bound, any protocol",
    "OPT": "Optimal-OST on CCP's coordination problem",
    "CS": "CCP's coordination algorithm on its problem",
}


def get_unavailable() -> dict[str, str]:
    """R1931: method -> why it cannot run in this build (absent methods are available)."""
    out = {}
    if "hcp" not in PROTOCOLS:
        out["H"] = "not available yet: protocol 'hcp' is not in this build (issue 4, branch hcp)"
    try:
        from ..refimpl import baselines  # noqa: F401
    except ImportError:
        for m in ("G", "L", "LB", "LBA", "OPT"):
            out[m] = "not available yet: ostlab.refimpl.baselines is not in this build (issue 4, branch baselines)"
    return out


#: R1970: the scenario options a task may set, and their defaults (a default is left out of the task,
#: so the tasks of the main design keep their keys).
SCENARIO_OPTIONS = {"sensor_range": 1, "base": "corner", "moves": 8, "sweep": "long", "ndist": "uniform"}

#: R1970: where the agents start, by name: the corner (0, 0), the map's centre, or each in its subarea.
BASES = ("corner", "centre", "subarea")


def get_base_cell(base: str, width: int, height: int) -> tuple[int, int]:
    """R1970: the base cell of a named base: (0, 0), or the centre ((W - 1) // 2, (H - 1) // 2).

    >>> get_base_cell("centre", 500, 200)
    (249, 99)
    """
    return ((width - 1) // 2, (height - 1) // 2) if base == "centre" else (0, 0)


def make_scenario(task: dict) -> Scenario:
    """R1932, R1970: the scenario of a task: R206's generator with the task's arguments and options.

    The methods of one scenario are consecutive tasks, so the last few scenarios (and what they
    derive: sweeps, sensing steps, search ends) are kept for the tasks that follow in this process.
    """
    w, h = task.get("area", [500, 200])
    opts = tuple(task.get(k, v) for k, v in SCENARIO_OPTIONS.items())
    return _generate(task["agents"], task["objects"], task["seed"], task.get("nmax", 10), w, h, opts)


@lru_cache(maxsize=4)
def _generate(agents: int, objects: int, seed: int, nmax: int, width: int, height: int,
              opts: tuple = tuple(SCENARIO_OPTIONS.values())) -> Scenario:
    sensor_range, base, moves, sweep, ndist = opts
    if base not in BASES:
        raise ValueError(f"unknown base {base!r}")
    return generate_scenario(agents=agents, objects=objects, seed=seed, nmax=nmax, area=Area(width, height),
                             base=get_base_cell(base, width, height), sensor_range=sensor_range, ndist=ndist,
                             moves=moves, start="subarea" if base == "subarea" else "base", sweep=sweep)


def compute_method(method: str, scenario: Scenario, ga_seed: int = 0, ga: dict | None = None) -> dict:
    """R1933, R1975: the makespan (and what else the method reports) of ``method`` on ``scenario``.

    C also reports its time breakdown summed over the agents (R1975) and the coordination end.
    """
    if method in ("C", "H"):
        from ..refimpl.fast.engine import run_scenario_fast

        run = run_scenario_fast(scenario, RunOptions(protocol="ccp" if method == "C" else "hcp"))
        s = run.summary
        out = {"makespan": s["makespan"], "verdict": s["verdict"], "steps": s["steps"],
               "messages": s["messages"]["sent"]}
        if method == "C":
            from .breakdown import compute_breakdown, sum_parts

            b = compute_breakdown(scenario, run)
            if b is not None:
                out["breakdown"] = sum_parts(b)
                out["coordination_end"] = b["coordination_end"]
        return out
    if method == "CS":
        from ..spec.coordination import compute_schedule

        from ..refimpl.baselines import get_ccp_problem

        return {"makespan": compute_schedule(get_ccp_problem(scenario)).makespan}
    from ..refimpl import baselines as b

    if method == "G":
        if scenario.moves != 8:
            raise ValueError("G's decoder (R1510) is defined for 8-connected moves only")
        ga = ga or {}
        r = b.compute_ga_schedule(b.get_ccp_problem(scenario), seed=ga_seed, population=ga.get("population"),
                                  generations=ga.get("generations"))
        return {"makespan": r.makespan, "evaluations": r.evaluations}
    if method == "L":
        return {"makespan": b.compute_estimated_lower_bound(scenario).value}
    if method in ("LB", "LBA", "OPT") and (scenario.moves != 8 or scenario.start != "base"):
        raise ValueError(f"{method} is defined for 8-connected moves from a common base only")
    if method == "LB":
        return {"makespan": b.compute_scenario_lower_bound(scenario).value}
    if method == "LBA":
        return {"makespan": b.compute_any_protocol_lower_bound(scenario).value}
    if method == "OPT":
        r = b.compute_optimal_schedule(b.get_ccp_problem(scenario))
        return {"makespan": r.schedule.makespan, "proven": bool(r.proven)}
    raise ValueError(f"unknown method {method!r}")


def estimate_method_cost(task: dict) -> float:
    """A rough relative computing time of a method task (for scheduling only, R1922)."""
    m, n = task.get("objects", 1), task.get("agents", 1)
    if task.get("method") == "H":
        return m * (1 + n / 25)
    if task.get("method") in ("C", "G"):
        return m * 1.2
    return 5.0


@register_task("method")
def _method_task(task: dict) -> dict:
    """R1934: one method on one generated scenario."""
    return compute_method(task["method"], make_scenario(task), ga_seed=task.get("ga_seed", 0), ga=task.get("ga"))
