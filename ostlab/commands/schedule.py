"""The ``schedule`` command: the coordination algorithm alone (R711, R712), quick to start (R1951)."""

from __future__ import annotations

import click

from ..cli import dump_json
from ..inputs import load_problem

__all__ = ["COMMANDS", "schedule_cmd", "is_small_problem", "SMALL_PROBLEM_WORK"]


@click.command("schedule")
@click.argument("problem", type=click.Path(dir_okay=False, allow_dash=True))
def schedule_cmd(problem):
    """Run the coordination algorithm (paper 3.1) alone on PROBLEM.json and print the schedule."""
    from ..spec.coordination import compute_schedule, schedule_to_json

    p = load_problem(problem)
    if is_small_problem(p):  # R1951: the spec's algorithm, without loading numpy
        schedule = compute_schedule(p)
    else:
        from ..refimpl.fast.coord import compute_schedule_fast

        schedule = compute_schedule_fast(p)  # R1506: equals compute_schedule
    click.echo(dump_json(schedule_to_json(schedule)))


#: R1951: ``ostlab schedule`` uses the spec's compute_schedule when M * N * (M + N) is at most this
SMALL_PROBLEM_WORK = 100_000


def is_small_problem(problem) -> bool:
    """R1951: a problem small enough that the spec's algorithm beats loading numpy for the fast one."""
    m, n = len(problem.objects), len(problem.agents)
    return m * n * (m + n) <= SMALL_PROBLEM_WORK


COMMANDS = [schedule_cmd]
