"""The ``schedule`` command: the coordination algorithm alone (R711, R712), quick to start (R1951)."""

from __future__ import annotations

import click

from ..cli import dump_json
from ..inputs import load_problem

__all__ = ["COMMANDS", "schedule_cmd", "is_small_problem", "SMALL_PROBLEM_WORK", "format_schedule_result"]


def format_schedule_result(result: dict, head: list[tuple[str, str]] = ()) -> str:
    """R2283: a schedule for people: name-value lines (``head``, then the makespan), then one row per
    task in the order the algorithm fixed them (object, start, finish, agents)."""
    rows = list(head) + [("makespan", "-" if result.get("makespan") is None else str(result["makespan"]))]
    lines = [f"{name:<9} {value}" for name, value in rows]
    if "schedule" in result:
        lines.append(f"{'object':>6} {'start':>6} {'finish':>7}  agents")
        for a in result["schedule"]:
            lines.append(f"{a['object']:>6} {a['start']:>6} {a['finish']:>7}  {' '.join(map(str, a['agents']))}")
    return "\n".join(lines)


@click.command("schedule")
@click.argument("problem", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--json", "as_json", is_flag=True, help="Print R712's JSON object instead of the table.")
def schedule_cmd(problem, as_json):
    """Run the coordination algorithm (paper 3.1) alone on PROBLEM.json and print the schedule.

    A table for people; --json prints R712's JSON object for programs (R2283).
    """
    from ..spec.coordination import compute_schedule, schedule_to_json

    p = load_problem(problem)
    if is_small_problem(p):  # R1951: the spec's algorithm, without loading numpy
        schedule = compute_schedule(p)
    else:
        from ..refimpl.fast.coord import compute_schedule_fast

        schedule = compute_schedule_fast(p)  # R1506: equals compute_schedule
    result = schedule_to_json(schedule)
    click.echo(dump_json(result) if as_json else format_schedule_result(result))  # R2283


#: R1951: ``ostlab schedule`` uses the spec's compute_schedule when M * N * (M + N) is at most this
SMALL_PROBLEM_WORK = 100_000


def is_small_problem(problem) -> bool:
    """R1951: a problem small enough that the spec's algorithm beats loading numpy for the fast one."""
    m, n = len(problem.objects), len(problem.agents)
    return m * n * (m + n) <= SMALL_PROBLEM_WORK


COMMANDS = [schedule_cmd]
