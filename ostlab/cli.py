"""The ``ostlab`` command line (click).

Exit status (R002): 0 success, 1 a negative verdict where a command defines one (diverged,
different, violations), 2 bad input or usage, 3 an internal error (a bug in ostlab).
No traceback reaches a user unless ``OSTLAB_DEBUG=1`` is set.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import click

from .spec.errors import InputError, InterpreterBug

__all__ = ["main", "cli", "dump_json", "fail"]

EXIT_INPUT = 2
EXIT_BUG = 3


def dump_json(data: Any) -> str:
    """Canonical JSON text: sorted keys, compact separators (R1109: byte-identical outputs)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def fail(message: str) -> "click.exceptions.Exit":
    """Print a one-line error and exit with status 2."""
    click.echo(f"ostlab: error: {' '.join(message.split())}", err=True)
    raise click.exceptions.Exit(EXIT_INPUT)


class OstlabGroup(click.Group):
    """A click group that turns every failure into a one-line message and an exit status."""

    def main(self, *args: Any, **kwargs: Any) -> Any:  # noqa: D401
        kwargs.setdefault("standalone_mode", True)
        try:
            rv = super().main(*args, **{**kwargs, "standalone_mode": False})
            # without standalone mode click returns the code of ``raise click.exceptions.Exit(n)``
            if isinstance(rv, int) and not isinstance(rv, bool):
                sys.exit(rv)
            return rv
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            click.echo("ostlab: aborted", err=True)
            sys.exit(130)
        except click.ClickException as e:
            msg = " ".join(e.format_message().split())
            click.echo(f"ostlab: error: {msg}", err=True)
            sys.exit(EXIT_INPUT if isinstance(e, click.UsageError) or e.exit_code == 2 else e.exit_code)
        except InputError as e:
            click.echo(f"ostlab: error: {e.one_line()}", err=True)
            sys.exit(EXIT_INPUT)
        except BrokenPipeError:
            sys.exit(0)
        except KeyboardInterrupt:
            click.echo("ostlab: interrupted", err=True)
            sys.exit(130)
        except (InterpreterBug, Exception) as e:  # noqa: BLE001 - the last line of defence
            if os.environ.get("OSTLAB_DEBUG"):
                raise
            kind = "internal error (a bug in ostlab, please report it)"
            click.echo(f"ostlab: {kind}: {type(e).__name__}: {' '.join(str(e).split())[:300]}", err=True)
            sys.exit(EXIT_BUG)


@click.group(cls=OstlabGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="ostlab", prog_name="ostlab")
def cli() -> None:
    """ostlab: the Object-Sorting Task and its cooperation protocols, executable and checkable."""


def _register() -> None:
    """Add the commands of every ``ostlab/cmd_*.py`` module (each exports ``COMMANDS``), in name order."""
    import importlib
    import pkgutil

    from . import __path__ as package_path

    for info in sorted(pkgutil.iter_modules(package_path), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            for command in importlib.import_module(f"{__package__}.{info.name}").COMMANDS:
                cli.add_command(command)


_register()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``ostlab`` console script."""
    cli.main(args=argv, prog_name="ostlab")


if __name__ == "__main__":  # pragma: no cover
    main()
