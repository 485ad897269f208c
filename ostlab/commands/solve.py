"""``ostlab solve``: a coordination problem solved by CCP, G (GA), Optimal-OST, or bounded (R1560-R1562)."""

from __future__ import annotations

import click

from ..cli import dump_json
from ..inputs import load_problem
from ..spec.errors import InputError

__all__ = ["COMMANDS", "solve_cmd", "solve_problem"]

METHODS = ("ccp", "ga", "optimal", "lower-bound")

#: R2217: the default GA work budget (decoded object-agent pairs); about a minute on one core.
GA_MAX_WORK = 100_000_000


def compute_ga_work(problem, population: int, generations: int) -> int:
    """R2217: the GA's work: decodings (population + children x generations) x objects x agents."""
    from ..refimpl.baselines.ga import GA_DEFAULTS

    children = population - min(GA_DEFAULTS["elite"], population)
    m, n = len(problem.objects), max(1, len(problem.agents))
    return (population + children * (generations if m >= 2 else 0)) * max(1, m) * n


def solve_problem(problem, method: str, seed: int | None = None, population: int | None = None,
                  generations: int | None = None, seed_with_ccp: bool = False, max_work: int | None = None,
                  progress: bool | None = False) -> dict:
    """R1560-R1561, R2217: the ``ostlab solve`` result record for ``problem``."""
    from ..refimpl.baselines import compute_ga_schedule, compute_optimal_schedule
    from ..refimpl.baselines.bounds import compute_problem_lower_bound_parts
    from ..refimpl.baselines.ga import GA_DEFAULTS
    from ..refimpl.fast.coord import compute_schedule_fast
    from ..spec.coordination import schedule_to_json

    if method != "ga":
        for name, value in (("--seed", seed), ("--population", population), ("--generations", generations)):
            if value is not None:
                raise InputError(f"applies only to --method ga, not {method}", field=name)
        if seed_with_ccp:
            raise InputError(f"applies only to --method ga, not {method}", field="--seed-with-ccp")
        if max_work is not None:
            raise InputError(f"applies only to --method ga, not {method}", field="--max-work")
    if method != "ccp" and problem.moves != 8:
        raise InputError(f"is 4, and --method {method} is defined for 8-connected moves only (R109, R713)", field="moves")
    out: dict = {"method": method}
    if method == "ccp":
        out.update(schedule_to_json(compute_schedule_fast(problem)))
    elif method == "ga":
        from ..progress import make_bar

        pop = GA_DEFAULTS["population"] if population is None else population
        gens = GA_DEFAULTS["generations"] if generations is None else generations
        limit = GA_MAX_WORK if max_work is None else max_work
        work = compute_ga_work(problem, pop, gens)
        if work > limit:  # R2217: a size budget, decided before any work (never a clock)
            raise InputError(f"the GA would decode {work:,} object-agent pairs ({pop} + {pop - min(2, pop)} x {gens} "
                             f"orders of {len(problem.objects)} objects x {len(problem.agents)} agents), more than "
                             f"the budget {limit:,}; lower --generations or --population, or raise --max-work",
                             field="--max-work")
        with make_bar(gens, "solve --method ga", "generation", progress) as bar:
            r = compute_ga_schedule(problem, seed=0 if seed is None else seed, population=population,
                                    generations=generations, seed_with_ccp=seed_with_ccp, progress=bar.update)
        out.update(schedule_to_json(r.schedule))
        out["ga"] = {"seed": 0 if seed is None else seed, "evaluations": r.evaluations,
                     "population": GA_DEFAULTS["population"] if population is None else population,
                     "generations": GA_DEFAULTS["generations"] if generations is None else generations,
                     "seed_with_ccp": seed_with_ccp}
    elif method == "optimal":
        r = compute_optimal_schedule(problem)
        out.update(schedule_to_json(r.schedule))
        out["proven"] = r.proven
        out["nodes"] = r.nodes
    else:
        b = compute_problem_lower_bound_parts(problem)
        out["makespan"] = b.value
        out["parts"] = dict(sorted(b.parts.items()))
    return out


def format_result(result: dict) -> str:
    """R2283: the readable form of a solve result, in ``ostlab schedule``'s table style."""
    from .schedule import format_schedule_result

    head = [("method", result["method"])]
    if "proven" in result:
        head.append(("proven", "yes" if result["proven"] else "no (node budget reached)"))
    if "parts" in result:
        head.append(("parts", ", ".join(f"{k}={v}" for k, v in result["parts"].items())))
    return format_schedule_result(result, head)


@click.command("solve")
@click.argument("problem", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--method", required=True, type=click.Choice(METHODS), help="Solver (R1560).")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=None, help="GA: PCG64 seed (default 0).")
@click.option("--population", type=click.IntRange(2, 100_000), default=None, help="GA: population size (default 40).")
@click.option("--generations", type=click.IntRange(0, 1_000_000), default=None,
              help="GA: number of generations (default 100).")
@click.option("--seed-with-ccp", is_flag=True, help="GA: put CCP's order in the initial population.")
@click.option("--max-work", type=click.IntRange(1, None), default=None,
              help=f"GA: the size budget, in decoded object-agent pairs: (population + children x generations) x "
                   f"M x N may not exceed it (default {GA_MAX_WORK:,}, about a minute; R2217).")
@click.option("--progress/--no-progress", default=None,
              help="GA generations on stderr (default: when stderr is a terminal).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (R1561) instead of the table.")
def solve_cmd(problem, method, seed, population, generations, seed_with_ccp, max_work, progress, as_json):
    """Solve PROBLEM.json (the ``ostlab schedule`` input) by CCP, the GA, Optimal-OST, or bound it.

    The GA refuses, before it starts, work beyond --max-work (R2217).
    """
    result = solve_problem(load_problem(problem), method, seed, population, generations, seed_with_ccp,
                           max_work, progress)
    click.echo(dump_json(result) if as_json else format_result(result))


COMMANDS = [solve_cmd]
