"""``ostlab experiment``: reproducible experiments run as resumable sweeps (SPEC.md ch. 19)."""

from __future__ import annotations

import sys
import time

import click

from .spec.errors import InputError

__all__ = ["COMMANDS", "experiment_group"]


@click.group("experiment")
def experiment_group():
    """Reproduce the paper's experiments (results kept per task; reruns resume)."""


@experiment_group.command("paper", short_help="Section 5 of the paper: Fig. 5, Table 1, Fig. 6, the claims, "
                                               "and optimality gaps.")
@click.option("--quick", is_flag=True, help="The reduced design (about a minute; used in CI).")
@click.option("--out", "out_dir", default="ostlab-runs/paper", show_default=True,
              type=click.Path(file_okay=False), help="Report folder (results per task kept in OUT/tasks).")
@click.option("--jobs", "-j", default=None, type=int, help="Local worker processes, 1..1024 (default: CPU count).")
@click.option("--scheduler", default=None, help="Run on a Dask cluster: tcp://HOST:PORT of its scheduler.")
@click.option("--no-progress", is_flag=True, help="No progress bar on standard error.")
@click.option("--force", is_flag=True, help="Overwrite report files in OUT that ostlab did not write (R2201).")
def paper_cmd(quick, out_dir, jobs, scheduler, no_progress, force):
    """Section 5 of the paper: Fig. 5, Table 1, Fig. 6, the claims, and optimality gaps."""
    import os

    from .experiments.paper import run_paper_experiment
    from .experiments.sweep import check_scheduler_address

    if jobs is None:
        jobs = os.cpu_count() or 1
    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", field="--jobs")
    if jobs > 1024:  # R2211: more workers than any machine has would only exhaust this one
        raise InputError(f"must be at most 1024, got {jobs}", field="--jobs")
    if scheduler is not None:
        check_scheduler_address(scheduler)
        if "--jobs" in sys.argv or "-j" in sys.argv:
            raise InputError("cannot be combined with --scheduler (the cluster decides)", field="--jobs")
    try:
        os.makedirs(out_dir, exist_ok=True)  # R2204: an unwritable report folder is bad input, found first
    except OSError as err:
        raise InputError(f"cannot create the folder: {err.strerror or err}", source=out_dir) from None
    t0 = time.perf_counter()
    report, analysis = run_paper_experiment(out_dir, quick=quick, jobs=jobs, scheduler=scheduler,
                                            progress=not no_progress, force=force)
    elapsed = time.perf_counter() - t0
    click.echo(f"{os.path.join(out_dir, 'REPORT.md')}: {len(report.results)} tasks, {report.computed} computed, "
               f"{report.reused} reused from {os.path.join(out_dir, 'tasks')}")
    for c in analysis["claims"]:
        state = ("n/a" if c.get("unavailable") else
                 {True: "supported", False: "NOT supported", None: "undecided"}[c["supported"]])
        click.echo(f"  {c['id']:<10} {state}")
    click.echo(f"(wall time {elapsed:.1f} s; not part of the results)", err=True)
    if report.failures:
        first = report.failures[0]
        click.echo(f"ostlab: error: {len(report.failures)} of {len(report.results)} tasks failed (first: "
                   f"{first[1][:200]}); finished results are kept in {os.path.join(out_dir, 'tasks')}, rerun to resume",
                   err=True)
        raise click.exceptions.Exit(1)


COMMANDS = [experiment_group]
