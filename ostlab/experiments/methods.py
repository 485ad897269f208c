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

__all__ = ["METHOD_NAMES", "get_unavailable", "make_scenario", "compute_method", "estimate_method_cost"]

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


def make_scenario(task: dict) -> Scenario:
    """R1932: the scenario of a task: R206's generator with the task's arguments.

    The methods of one scenario are consecutive tasks, so the last few scenarios (and what they
    derive: sweeps, sensing steps, search ends) are kept for the tasks that follow in this process.
    """
    w, h = task.get("area", [500, 200])
    return _generate(task["agents"], task["objects"], task["seed"], task.get("nmax", 10), w, h)


@lru_cache(maxsize=4)
def _generate(agents: int, objects: int, seed: int, nmax: int, width: int, height: int) -> Scenario:
    return generate_scenario(agents=agents, objects=objects, seed=seed, nmax=nmax, area=Area(width, height))


def compute_method(method: str, scenario: Scenario, ga_seed: int = 0) -> dict:
    """R1933: the makespan (and what else the method reports) of ``method`` on ``scenario``."""
    if method in ("C", "H"):
        from ..refimpl.fastengine import run_scenario_fast

        s = run_scenario_fast(scenario, RunOptions(protocol="ccp" if method == "C" else "hcp")).summary
        return {"makespan": s["makespan"], "verdict": s["verdict"], "steps": s["steps"],
                "messages": s["messages"]["sent"]}
    if method == "CS":
        from ..spec.coordination import compute_schedule

        from ..refimpl.baselines import get_ccp_problem

        return {"makespan": compute_schedule(get_ccp_problem(scenario)).makespan}
    from ..refimpl import baselines as b

    if method == "G":
        r = b.compute_ga_schedule(b.get_ccp_problem(scenario), seed=ga_seed)
        return {"makespan": r.makespan, "evaluations": r.evaluations}
    if method == "L":
        return {"makespan": b.compute_estimated_lower_bound(scenario).value}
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
    return compute_method(task["method"], make_scenario(task), ga_seed=task.get("ga_seed", 0))
