"""``ostlab experiment``: reproducible experiments run as resumable sweeps (SPEC.md ch. 19)."""

from __future__ import annotations

import os
import sys
import time

import click

from ..progress import progress_option
from ..spec.errors import InputError

__all__ = ["COMMANDS", "experiment_group", "parse_int_list", "parse_options"]


def parse_int_list(text: str | None, field: str) -> tuple[int, ...] | None:
    """R1974: ``"10,50"`` -> (10, 50); a one-line error for anything else."""
    if text is None:
        return None
    try:
        out = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"must be comma-separated integers, got {text!r:.60}", field=field) from None
    if not out or any(v < 1 for v in out):
        raise InputError(f"must be integers >= 1, got {text!r:.60}", field=field)
    return out


def parse_options(pairs: tuple[str, ...]) -> tuple[tuple[str, object], ...]:
    """R1970: ``--option key=value`` pairs checked against the scenario options (sorted by key)."""
    from ..experiments.methods import BASES, SCENARIO_OPTIONS
    from ..spec.scenario import NDISTS
    from ..spec.search import SWEEPS
    from ..spec.world import MOVES

    allowed = {"sensor_range": None, "base": BASES, "moves": MOVES, "sweep": SWEEPS, "ndist": NDISTS}
    out = {}
    for p in pairs:
        key, sep, raw = p.partition("=")
        if not sep or key not in SCENARIO_OPTIONS:
            raise InputError(f"must be KEY=VALUE with KEY one of {', '.join(SCENARIO_OPTIONS)}, got {p!r:.60}",
                             field="--option")
        val: object = raw
        if key in ("sensor_range", "moves"):
            try:
                val = int(raw)
            except ValueError:
                raise InputError(f"{key} must be an integer, got {raw!r:.40}", field="--option") from None
            if key == "sensor_range" and not 0 <= val <= 1000:
                raise InputError(f"sensor_range must be in 0..1000, got {val}", field="--option")
        if allowed[key] is not None and val not in allowed[key]:
            raise InputError(f"{key} must be one of {', '.join(map(str, allowed[key]))}, got {raw!r:.40}",
                             field="--option")
        out[key] = val
    return tuple(sorted(out.items()))


def _jobs(jobs, scheduler):
    from ..experiments.sweep import check_scheduler_address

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
    return jobs


def _check_folder(out_dir) -> None:
    """R2204: an unwritable report folder is bad input, found before any work."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create the folder: {err.strerror or err}", source=out_dir) from None


def _fail(report, out_dir):
    if report.failures:
        first = report.failures[0]
        click.echo(f"ostlab: error: {len(report.failures)} of {len(report.results)} tasks failed (first: "
                   f"{first[1][:200]}); finished results are kept in {os.path.join(out_dir, 'tasks')}, rerun to "
                   "resume", err=True)
        raise click.exceptions.Exit(1)


@click.group("experiment")
def experiment_group():
    """Reproduce the paper's experiments (results kept per task; reruns resume)."""


@experiment_group.command("paper", short_help="Section 5 of the paper: Fig. 5, Table 1, Fig. 6, the claims, "
                                               "and optimality gaps.")
@click.option("--quick", is_flag=True, help="The reduced design (about a minute; used in CI).")
@click.option("--out", "out_dir", default="ostlab-runs/paper", show_default=True,
              type=click.Path(file_okay=False), help="Report folder (results per task kept in OUT/tasks).")
@click.option("--jobs", "-j", default=None, type=int, help="Local worker processes (default: CPU count).")
@click.option("--scheduler", default=None, help="Run on a Dask cluster: tcp://HOST:PORT of its scheduler.")
@click.option("--agents", default=None, help="Only these N (comma-separated): rerun or extend one cell.")
@click.option("--objects", default=None, help="Only these M (comma-separated).")
@click.option("--sets", default=None, type=int, help="Object sets per M (more extends the cells; cached sets reused).")
@click.option("--methods", default=None, help="Only these methods (comma-separated, e.g. C,H).")
@click.option("--option", "options", multiple=True, help="A scenario option KEY=VALUE (sensor_range, base, moves, "
              "sweep, ndist); repeatable.")
@click.option("--formats", default="png,svg,pdf", show_default=True, help="Figure formats.")
@click.option("--store", default=None, type=click.Path(file_okay=False),
              help="The per-task result cache (default OUT/tasks); share one between report folders.")
@click.option("--force", is_flag=True, help="Overwrite report files ostlab did not write.")
@progress_option("tasks done")
def paper_cmd(quick, out_dir, jobs, scheduler, agents, objects, sets, methods, options, formats, store, force,
              progress):
    """Section 5 of the paper: Fig. 5, Table 1, Fig. 6, the claims, and optimality gaps.

    With --agents, --objects, --sets or --methods the run is a cell run (R1974): only those tasks are
    computed (or read from OUT/tasks), each cell's statistics are printed, and the report folder is
    left as it is.
    """
    import dataclasses

    from ..experiments.methods import METHOD_NAMES
    from ..experiments.paper import PAPER, QUICK, run_cells, run_paper_experiment

    jobs = _jobs(jobs, scheduler)
    fmts = tuple(f for f in formats.split(",") if f)
    if not fmts or any(f not in ("png", "svg", "pdf") for f in fmts):
        raise InputError(f"must be a comma-separated subset of png,svg,pdf, got {formats!r:.60}", field="--formats")
    design = QUICK if quick else PAPER
    ag, ob = parse_int_list(agents, "--agents"), parse_int_list(objects, "--objects")
    meths = None
    if methods is not None:
        meths = tuple(m for m in methods.split(",") if m)
        bad = [m for m in meths if m not in METHOD_NAMES]
        if not meths or bad:
            raise InputError(f"unknown method {bad[0] if bad else methods!r}; known: {', '.join(METHOD_NAMES)}",
                             field="--methods")
    if sets is not None and not 1 <= sets <= 999:
        raise InputError(f"must be in 1..999, got {sets}", field="--sets")
    opts = parse_options(options)
    design = dataclasses.replace(design, options=opts, sets=sets or design.sets)
    _check_folder(out_dir)
    t0 = time.perf_counter()
    if ag or ob or meths:
        design = dataclasses.replace(design, agents=ag or design.agents, objects=ob or design.objects,
                                     methods=meths, gap_instances=0)
        report, lines = run_cells(out_dir, design, jobs=jobs, scheduler=scheduler, progress=progress,
                                  store=store)
        for line in lines:
            click.echo(line)
        click.echo(f"(wall time {time.perf_counter() - t0:.1f} s; not part of the results)", err=True)
        _fail(report, out_dir)
        return
    report, analysis = run_paper_experiment(out_dir, jobs=jobs, scheduler=scheduler, progress=progress,
                                            design=design, force=force, formats=fmts, store=store)
    elapsed = time.perf_counter() - t0
    click.echo(f"{os.path.join(out_dir, 'REPORT.md')}: {len(report.results)} tasks, {report.computed} computed, "
               f"{report.reused} reused from {out_dir}/tasks")
    for c in analysis["claims"]:
        p = "" if c["probability"] is None else f" (P = {c['probability']})"
        click.echo(f"  {c['id']:<10} {c['verdict']}{p}")
    click.echo(f"(wall time {elapsed:.1f} s; not part of the results)", err=True)
    _fail(report, out_dir)


@experiment_group.command("sensitivity", short_help="Vary each choice the paper leaves open, one at a "
                                                     "time; report which claims survive.")
@click.option("--quick", is_flag=True, help="The reduced design (tests and CI).")
@click.option("--out", "out_dir", default="ostlab-runs/sensitivity", show_default=True,
              type=click.Path(file_okay=False), help="Report folder (results per task kept in OUT/tasks).")
@click.option("--sets", default=None, type=int, help="Object sets per M (default 5; 10 is the full study).")
@click.option("--no-search", is_flag=True, help="Skip the search for a configuration matching the paper.")
@click.option("--jobs", "-j", default=None, type=int, help="Local worker processes (default: CPU count).")
@click.option("--scheduler", default=None, help="Run on a Dask cluster: tcp://HOST:PORT of its scheduler.")
@click.option("--store", default=None, type=click.Path(file_okay=False),
              help="The per-task result cache (default OUT/tasks; the paper's cache serves the baseline).")
@click.option("--force", is_flag=True, help="Overwrite report files ostlab did not write.")
@progress_option("tasks done")
def sensitivity_cmd(quick, out_dir, sets, no_search, jobs, scheduler, store, force, progress):
    """Vary each choice the paper leaves open, one at a time; report which claims survive (R1982-R1986)."""
    from ..experiments.sensitivity import run_sensitivity

    jobs = _jobs(jobs, scheduler)
    if sets is not None and not 1 <= sets <= 999:
        raise InputError(f"must be in 1..999, got {sets}", field="--sets")
    _check_folder(out_dir)
    t0 = time.perf_counter()
    report, doc = run_sensitivity(out_dir, quick=quick, sets=sets, jobs=jobs, scheduler=scheduler,
                                  progress=progress, search=not no_search, force=force, store=store)
    click.echo(f"{os.path.join(out_dir, 'SENSITIVITY.md')}: {len(report.results)} tasks, {report.computed} computed, "
               f"{report.reused} reused")
    click.echo(f"(wall time {time.perf_counter() - t0:.1f} s; not part of the results)", err=True)
    _fail(report, out_dir)


COMMANDS = [experiment_group]
