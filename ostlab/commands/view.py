"""``ostlab view``: one self-contained HTML page of a trace, or of two side by side (SPEC.md chapter 23)."""

from __future__ import annotations

import os

import click

from ..progress import progress_option

__all__ = ["COMMANDS", "view_cmd", "get_default_page_path"]


def get_default_page_path(a: str, b: str | None) -> str:
    """R2306: the page's default path: beside TRACE, ``<stem>.html`` (``<stemA>-vs-<stemB>.html`` for two)."""
    stem = os.path.splitext(a)[0]
    if b is not None:
        stem += "-vs-" + os.path.splitext(os.path.basename(b))[0]
    return stem + ".html"


@click.command("view")
@click.argument("trace", type=click.Path(dir_okay=False))
@click.argument("trace_b", required=False, type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(dir_okay=False),
              help="The HTML file to write (default: beside TRACE, TRACE.html or A-vs-B.html).")
@click.option("--force", is_flag=True, help="Overwrite an existing file that ostlab did not write.")
@progress_option("steps reconstructed")
def view_cmd(trace, trace_b, out, force, progress):
    """Write an interactive HTML viewer of TRACE (or of TRACE and TRACE_B side by side)."""
    from ..outputs import check_outputs, write_output
    from ..progress import make_bar
    from ..spec.errors import InputError
    from ..traces import open_trace
    from ..traces.view import compute_view_page, get_last_step

    out = out or get_default_page_path(trace, trace_b)
    if not out.lower().endswith((".html", ".htm")):
        raise InputError("the page is HTML: give --out a name ending in .html", source=out, field="--out")
    check_outputs([out], force=force)
    total = 0
    for path in (trace,) if trace_b is None else (trace, trace_b):
        with open_trace(path) as reader:
            total += get_last_step(reader) + 1
    with make_bar(total, "ostlab view: steps reconstructed", "step", progress) as bar:
        page = compute_view_page(trace, trace_b, progress=bar.update)
    write_output(out, page, force=force, checked=True)
    click.echo(f"ostlab: wrote {out} ({len(page.encode('utf-8')) / 1e6:.2f} MB)", err=True)


COMMANDS = [view_cmd]
