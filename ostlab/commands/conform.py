"""Conformance commands: ``conform``, ``serve``, ``vectors build``, ``vectors coverage`` (spec/CONFORMANCE.md)."""

from __future__ import annotations

import sys

import click

from ..cli import dump_json
from ..progress import progress_option
from ..spec.errors import InputError

__all__ = ["COMMANDS", "conform_cmd", "serve_cmd", "vectors_group"]

#: R2251: what a command that needs the corpus says when this ostlab carries none
NO_CORPUS = "this ostlab carries no vector corpus (neither installed nor in its source tree); pass --vectors DIR"


def _write(path: str, data: bytes, force: bool = False) -> None:
    """R2201-R2204: an atomic write that refuses to overwrite the user's file."""
    from ..outputs import write_output

    write_output(path, data, force=force)


def check_finite(ctx, param, value):
    """R2211: a number option must be a finite number (NaN and infinity are refused, naming the option)."""
    import math

    if value is not None and not math.isfinite(value):
        raise InputError(f"must be a finite number, got {value}", field=f"--{param.name.replace('_', '-')}")
    return value


@click.command("conform", context_settings={"ignore_unknown_options": False})
@click.option("--level", "levels", multiple=True, type=click.Choice(["schedule", "run", "agent"]),
              help="Run only this level (repeatable; default: every level).")
@click.option("--vectors", "vectors_dir", type=click.Path(file_okay=False), default=None,
              help="The vector corpus folder (default: the corpus this ostlab carries; `ostlab vectors path`).")
@click.option("--timeout", default=10.0, show_default=True, type=click.FloatRange(0.01, 3600),
              callback=check_finite, help="Seconds the implementation may take to answer one request.")
@click.option("--junit", "junit_path", type=click.Path(dir_okay=False), help="Also write JUnit XML here.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, allow_dash=True),
              help="Also write the JSON report here ('-' prints it instead of the table).")
@click.option("--failures-only", is_flag=True, help="List only the vectors that did not pass.")
@click.option("--force", is_flag=True, help="Overwrite --junit/--json files that ostlab did not write (R2201).")
@progress_option("vectors checked")
@click.argument("command", nargs=-1, required=True, type=click.UNPROCESSED)
def conform_cmd(levels, vectors_dir, timeout, junit_path, json_path, failures_only, force, progress, command):
    """Check the implementation started by COMMAND (after --) against the vector corpus.

    Exit status: 0 every vector passed, 1 some failed or were not consumed, 2 usage or bad input.
    """
    from ..harness import get_default_corpus_dir, load_corpus, run_suite
    from ..harness.report import format_table, to_junit_xml
    from ..harness.wire import LEVELS

    if vectors_dir is None:
        default = get_default_corpus_dir()
        if default is None:
            raise InputError(NO_CORPUS, field="--vectors")
        vectors_dir = str(default)
    from ..outputs import check_outputs

    check_outputs([p for p in (junit_path, json_path) if p and p != "-"], force=force)  # R2202: before the run
    corpus = load_corpus(vectors_dir)
    selected = tuple(lv for lv in LEVELS if not levels or lv in levels)
    total = sum(1 for v in corpus.vectors if v.level in selected)
    from ..progress import make_bar

    with make_bar(total, "conform", "vector", progress) as bar:  # R2215
        report = run_suite(list(command), corpus, levels=selected, timeout=timeout,
                           progress=lambda r: bar.update(1))
    if json_path and json_path != "-":
        _write(json_path, (dump_json(report.to_json()) + "\n").encode("utf-8"), force=force)
    if junit_path:
        _write(junit_path, to_junit_xml(report), force=force)
    if json_path == "-":
        click.echo(dump_json(report.to_json()))
    else:
        click.echo(format_table(report, all_rows=not failures_only))
    sys.exit(0 if report.ok else 1)  # (click.exceptions.Exit is swallowed under standalone_mode=False)


@click.command("serve")
def serve_cmd():
    """Speak the ostlab-conform/2 wire protocol on stdin/stdout (ostlab as an implementation under test)."""
    from ..harness.serve import serve

    sys.exit(serve())


@click.group("vectors")
def vectors_group():
    """The conformance vector corpus."""


@vectors_group.command("build")
@click.option("--out", "-o", "out_dir", default="vectors", show_default=True, type=click.Path(file_okay=False),
              help="Folder to write the corpus to. Files the folder's previous MANIFEST.json listed, that the new "
                   "corpus no longer has and that ostlab's ledger says ostlab wrote, are removed; nothing else is "
                   "deleted, and symlinks are never followed (R1844, R2229).")
@click.option("--force", is_flag=True, help="Overwrite files in the way that ostlab did not write (R2201).")
def vectors_build(out_dir, force):
    """Build the versioned vector corpus (deterministic, byte for byte)."""
    from ..harness.vectors import build_corpus, write_corpus

    import os

    try:
        os.makedirs(out_dir, exist_ok=True)  # R2204: an unwritable folder is bad input, found before the build
    except OSError as err:
        raise InputError(f"cannot create the folder: {err.strerror or err}", source=out_dir) from None
    files = build_corpus()
    report = write_corpus(out_dir, files, force=force)
    n = sum(1 for name in files if name.endswith(".json") and name != "MANIFEST.json")
    click.echo(f"wrote {n} vectors and MANIFEST.json to {out_dir} ({sum(map(len, files.values()))} bytes)")
    for path in report.removed:
        click.echo(f"removed stale vector {path}")
    for path in report.kept:
        click.echo(f"kept {path}: listed by the old manifest, but not a file ostlab recorded writing "
                   "(or edited since); remove it yourself or pass --force", err=True)


@vectors_group.command("path")
def vectors_path():
    """Print the folder of the vector corpus this ostlab carries (R2251)."""
    from ..harness import get_default_corpus_dir

    root = get_default_corpus_dir()
    if root is None:
        raise InputError(NO_CORPUS.replace("; pass --vectors DIR", ""), field="vectors path")
    click.echo(str(root))


@vectors_group.command("coverage")
@click.option("--vectors", "vectors_dir", type=click.Path(file_okay=False), default=None,
              help="The vector corpus folder (default: the vectors/ of this source tree).")
@click.option("--min", "minimum", default=2, show_default=True, type=click.IntRange(1, 1000),
              help="How many vectors each boundary needs (CONFORMANCE.md R1849).")
@click.option("--all", "show_all", is_flag=True, help="List every vector that reaches each boundary.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object: boundary -> rule, vectors.")
def vectors_coverage(vectors_dir, minimum, show_all, as_json):
    """Which boundary of each rule's parameters the corpus reaches, and with which vectors (R1847-R1849).

    Computed from the vectors and their reference runs. Exit status: 0 every boundary is reached by at
    least --min vectors, 1 some are not (listed), 2 an unreadable corpus.
    """
    from ..harness import get_default_corpus_dir, load_corpus
    from ..harness.boundaries import BOUNDARIES, format_boundary_report, get_boundary_gaps, get_boundary_report
    from ..harness.coverage import get_corpus_features

    if vectors_dir is None:
        default = get_default_corpus_dir()
        if default is None:
            raise InputError(NO_CORPUS, field="--vectors")
        vectors_dir = str(default)
    report = get_boundary_report(get_corpus_features(load_corpus(vectors_dir)))
    gaps = get_boundary_gaps(report, minimum)
    if as_json:
        rules = {b.id: b for b in BOUNDARIES}
        click.echo(dump_json({"minimum": minimum, "gaps": [b for b, _ in gaps],
                              "boundaries": {b: {"rule": rules[b].rule, "description": rules[b].description,
                                                 "vectors": v} for b, v in report.items()}}))
    else:
        click.echo(format_boundary_report(report, show=10**6 if show_all else 3, minimum=minimum))
    sys.exit(1 if gaps else 0)


COMMANDS = [conform_cmd, serve_cmd, vectors_group]
