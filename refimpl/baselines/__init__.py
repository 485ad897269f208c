"""The paper's baselines (§2.1, §5) and provable bounds, as pure functions (SPEC.md chapter 15).

- :mod:`.decode`: the coordination cost model applied to an object order (R1510-R1513).
- :mod:`.ga`: G, the centralized genetic algorithm (R1520-R1525).
- :mod:`.optimal`: Optimal-OST with branch and bound (R1530-R1535).
- :mod:`.bounds`: provable lower bounds on the makespan (R1540-R1546).
- :mod:`.estimate`: L, the paper's estimated lower bound (R1550-R1556).
"""

from .bounds import (
    compute_any_protocol_lower_bound,
    compute_problem_lower_bound,
    compute_scenario_lower_bound,
    get_ccp_problem,
)
from .decode import compute_explicit_schedule, compute_order_makespan, compute_order_schedule
from .estimate import compute_estimated_lower_bound
from .ga import GAResult, compute_ga_schedule
from .optimal import OptimalResult, compute_optimal_schedule

__all__ = [
    "compute_order_schedule",
    "compute_order_makespan",
    "compute_explicit_schedule",
    "compute_ga_schedule",
    "GAResult",
    "compute_optimal_schedule",
    "OptimalResult",
    "compute_problem_lower_bound",
    "compute_scenario_lower_bound",
    "compute_any_protocol_lower_bound",
    "get_ccp_problem",
    "compute_estimated_lower_bound",
]
