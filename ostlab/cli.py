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


#: R1950: every command of ``ostlab``, so that ``ostlab --help`` lists them without importing any.
#: ``name: (modules, short help)``: the first module's ``COMMANDS`` defines the command, later
#: modules extend it (a group's subcommands); the help is the first paragraph of its docstring.
#: Add a line here with each new command; tests/test_cli_registry.py keeps this in step.
COMMAND_REGISTRY: dict[str, tuple[str | tuple[str, ...], str]] = {
    "bench": ("core",
              "Run benchmark NAME (no NAME lists them); extra arguments go to the benchmark (NAME --help: its options)."),
    "campaign": (("faults", "fuzz"), "Long randomized campaigns (not run in CI)."),
    "check": ("properties",
              "Explore every delivery order, delay and agent order of a small instance (SPEC.md chapter 17)."),
    "check-trace": ("properties", "Check a trace against the properties of SPEC.md chapter 16 and CONFORMANCE.md R1863 (valid)."),
    "conform": ("conform", "Check the implementation started by COMMAND (after --) against the vector corpus."),
    "diff": ("traces", "Compare traces A and B event by event; exit 0 equivalent, 1 different, 2 unreadable."),
    "export": ("traces", "Write a trace in a form other tools show: `export foxglove` adds the pictures Foxglove plays (R1270)."),
    "experiment": ("experiment", "Reproduce the paper's experiments (results kept per task; reruns resume)."),
    "replay": ("traces", "Inspect, verify, reconstruct or draw the run recorded in TRACE."),
    "run": ("core", "Run SCENARIO (default: the paper's map, N=10, M=20, seed 0; '-' reads stdin) to the end."),
    "scenario": ("core", "Make and inspect scenario files."),
    "schedule": ("schedule",
                 "Run the coordination algorithm (paper 3.1) alone on PROBLEM.json and print the schedule."),
    "serve": ("conform",
              "Speak the ostlab-conform/2 wire protocol on stdin/stdout (ostlab as an implementation under test)."),
    "solve": ("solve",
              "Solve PROBLEM.json (the ``ostlab schedule`` input) by CCP, the GA, Optimal-OST, or bound it."),
    "spec": ("core", "The specification's tables and rules."),
    "vectors": ("conform", "The conformance vector corpus."),
    "view": ("view", "Write an interactive HTML viewer of TRACE (or of TRACE and TRACE_B side by side)."),
}


def get_command_modules(name: str) -> tuple[str, ...]:
    """R1950: the ``ostlab/commands/*`` modules that define (first) and extend command ``name``."""
    modules = COMMAND_REGISTRY[name][0]
    return (modules,) if isinstance(modules, str) else tuple(modules)


class LazyGroup(OstlabGroup):
    """R1950: the top-level group; a command's module is imported only when that command runs."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(COMMAND_REGISTRY) | set(self.commands))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in self.commands and name in COMMAND_REGISTRY:
            import importlib

            first, *rest = [importlib.import_module(f"{__package__}.commands.{m}") for m in get_command_modules(name)]
            for command in first.COMMANDS:
                if command.name == name:
                    self.add_command(command)
                    break
            else:
                raise InterpreterBug(f"COMMAND_REGISTRY names {name!r} but {first.__name__} does not define it")
        return self.commands.get(name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list from the registry's short help, importing no command module."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = []
        for name in names:
            if name in COMMAND_REGISTRY:
                stand_in = click.Command(name, help=COMMAND_REGISTRY[name][1])  # abbreviated as click would
                rows.append((name, stand_in.get_short_help_str(limit)))
            elif not self.commands[name].hidden:
                rows.append((name, self.commands[name].get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="ostlab", prog_name="ostlab")
def cli() -> None:
    """ostlab: the Object-Sorting Task and its cooperation protocols, executable and checkable."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``ostlab`` console script."""
    cli.main(args=argv, prog_name="ostlab")


if __name__ == "__main__":  # pragma: no cover
    main()
