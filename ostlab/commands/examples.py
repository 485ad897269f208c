"""The ``examples`` command: where the example input files are, and a copy of them (SPEC.md R2252)."""

from __future__ import annotations

import os
from pathlib import Path

import click

from ..spec.errors import InputError

__all__ = ["COMMANDS", "examples_group", "get_example_files"]

#: R2252: what is never copied: npm's and Python's installed or cached files
SKIPPED = ("node_modules", "__pycache__", ".hypothesis")


def _get_root() -> Path:
    from ..paths import get_examples_dir

    root = get_examples_dir()
    if root is None:
        raise InputError("this ostlab carries no example files (neither installed nor in its source tree)",
                         field="examples")
    return root


def get_example_files(root: Path) -> list[str]:
    """R2252: the example files under ``root``, as sorted relative paths (installed or cached files left out)."""
    out = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in SKIPPED)
        for name in files:
            if not name.endswith((".pyc", ".pyo")) and name != "__init__.py":
                out.append(Path(folder, name).relative_to(root).as_posix())
    return sorted(out)


@click.group("examples")
def examples_group():
    """The example input files: a problem, a scenario, a fault schedule, a JavaScript implementation."""


@examples_group.command("path")
def examples_path():
    """Print the folder of the example files this ostlab carries (R2252)."""
    click.echo(str(_get_root()))


@examples_group.command("copy")
@click.option("--out", "-o", "out_dir", default="examples", show_default=True, type=click.Path(file_okay=False),
              help="Folder to copy the example files into (the README's commands read them from examples/).")
@click.option("--force", is_flag=True, help="Overwrite files in the way that ostlab did not write (R2201).")
def examples_copy(out_dir, force):
    """Copy the example files into a folder, so the README's commands run anywhere (R2252)."""
    from ..outputs import check_outputs, write_output

    root = _get_root()
    files = {os.path.join(out_dir, rel): (root / rel).read_bytes() for rel in get_example_files(root)}
    check_outputs(files, force=force)  # R2202: every target before any write; identical bytes are not refused
    files = {p: d for p, d in files.items() if not _holds(p, d)}  # a file that already holds them stays as it is
    for path, data in files.items():
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
        except OSError as err:
            raise InputError(f"cannot create the folder: {err.strerror or err}", source=os.path.dirname(path)) from None
        write_output(path, data, force=force, checked=True)
    click.echo(f"ostlab: copied {len(files)} example files to {out_dir}", err=True)


def _holds(path: str, data: bytes) -> bool:
    """Whether ``path`` is a regular file (not a symlink) holding exactly ``data``."""
    try:
        return os.path.isfile(path) and not os.path.islink(path) and os.path.getsize(path) == len(data) and \
            Path(path).read_bytes() == data
    except OSError:
        return False


COMMANDS = [examples_group]
