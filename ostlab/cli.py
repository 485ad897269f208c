"""The ``ostlab`` command line (click).

Exit status (R002): 0 success, 1 a negative verdict where a command defines one (diverged,
different, violations), 2 bad input or usage, 3 an internal error (a bug in ostlab).
No traceback reaches a user unless ``OSTLAB_DEBUG=1`` is set.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
from typing import Any

import click

from .outputs import defer_signal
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


#: R2233: the signals that end a command cleanly (its temporary files removed), each with exit 128 + number.
CLEAN_SIGNALS = ("SIGTERM", "SIGHUP", "SIGINT")
#: R2231: the exit status when the reader of standard output has gone (128 + SIGPIPE, as a shell reports it).
EXIT_PIPE = 141


class Terminated(BaseException):
    """R2233: a termination signal arrived; unwinding runs every ``finally`` (temporary files go)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class PipeClosed(BaseException):
    """R2231: the reader of standard output went away (EPIPE); not an OSError, so click does not take it."""


class StreamError(InputError):
    """R2230: standard input or output failed (closed, full, an I/O error): one line, exit 2."""


def _stream_error(err: BaseException, name: str, verb: str) -> BaseException:
    if isinstance(err, BrokenPipeError) and name == "<stdout>":
        return PipeClosed()  # R2231: the reader went away
    reason = getattr(err, "strerror", None) or str(err) or type(err).__name__
    return StreamError(f"cannot {verb}: {reason} (R2230)", source=name)


class _GuardedStream:
    """R2230: a standard stream whose failures become one-line errors naming it; None is a closed stream."""

    def __init__(self, stream: Any, name: str, verb: str, quiet: bool = False):
        self._stream, self._name, self._verb, self._quiet = stream, name, verb, quiet
        self._buffer = None

    def _call(self, method: str, *args: Any) -> Any:
        if self._stream is None:
            if self._quiet or method == "flush":  # nothing was written: nothing lost
                return None
            what = "input" if self._name == "<stdin>" else "output"
            raise StreamError(f"cannot {self._verb}: standard {what} is closed (R2232)", source=self._name)
        try:
            return getattr(self._stream, method)(*args)
        except (OSError, ValueError) as err:  # ValueError: I/O on a closed file
            if self._quiet:
                return None
            raise _stream_error(err, self._name, self._verb) from None

    def write(self, data: Any) -> Any:
        return self._call("write", data)

    def flush(self) -> Any:
        return self._call("flush")

    def read(self, *args: Any) -> Any:
        return self._call("read", *args)

    def readline(self, *args: Any) -> Any:
        return self._call("readline", *args)

    def __iter__(self):
        return self

    def __next__(self):
        line = self.readline()
        if not line:
            raise StopIteration
        return line

    def isatty(self) -> bool:
        try:
            return self._stream is not None and bool(self._stream.isatty())
        except (OSError, ValueError):
            return False

    @property
    def buffer(self) -> "_GuardedStream":
        if self._buffer is None:
            inner = getattr(self._stream, "buffer", None) if self._stream is not None else None
            if inner is None and self._stream is not None:
                raise AttributeError("buffer")  # a text-only stream (StringIO): none, as without the guard
            self._buffer = _GuardedStream(inner, self._name, self._verb, self._quiet)
        return self._buffer

    def __getattr__(self, name: str) -> Any:
        if self._stream is None:
            if name in ("encoding", "errors"):
                return "utf-8" if name == "encoding" else "strict"
            raise AttributeError(name)
        return getattr(self._stream, name)


def _fill_closed_descriptors() -> None:
    """R2232: a closed descriptor 0, 1 or 2 is opened on /dev/null, so no file ostlab opens takes its number."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                got = os.open(os.devnull, os.O_RDWR)
            except OSError:
                return
            if got != fd:
                os.dup2(got, fd)
                os.close(got)


def _silence_stdout() -> None:
    """R2230-R2231: after standard output failed, the interpreter's last flush goes to /dev/null (no second
    message, no exit 120)."""
    out = sys.__stdout__
    if out is None or getattr(sys.stdout, "_stream", None) is not out:
        return  # not the process's own standard output (a test runner's stand-in): leave descriptor 1 alone
    try:
        fd = out.fileno() if out is not None else None
    except (OSError, ValueError):
        fd = None
    if fd is None:
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, fd)
        os.close(null)
    except OSError:
        pass


@contextlib.contextmanager
def _guard_streams():
    """R2230-R2232: standard input, output and error guarded for the command's duration."""
    saved = sys.stdin, sys.stdout, sys.stderr
    if sys.stdin is None or sys.stdout is None or sys.stderr is None:
        _fill_closed_descriptors()
    sys.stdin = _GuardedStream(sys.stdin, "<stdin>", "read")
    sys.stdout = _GuardedStream(sys.stdout, "<stdout>", "write")
    sys.stderr = _GuardedStream(sys.stderr, "<stderr>", "write", quiet=True)  # nowhere to report its failure
    try:
        yield
    finally:
        sys.stdin, sys.stdout, sys.stderr = saved


def _on_signal(signum: int, frame: Any) -> None:
    """R2233: the first termination signal unwinds the command; later ones are ignored while it cleans up."""
    if defer_signal(signum):
        return  # R2233: a final step is swapping files; the signal lands when it is done
    for name in CLEAN_SIGNALS:
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    raise Terminated(signum)  # (not KeyboardInterrupt: click would print a blank line and abort)


@contextlib.contextmanager
def _clean_signals():
    """R2233: SIGTERM, SIGHUP and SIGINT end the command through its cleanup (then the old handlers return)."""
    import threading

    saved = {}
    if threading.current_thread() is threading.main_thread():
        for name in CLEAN_SIGNALS:
            num = getattr(signal, name, None)
            if num is None:
                continue
            old = signal.getsignal(num)
            if old is signal.SIG_IGN and name != "SIGINT":
                continue  # R2233: a signal ignored by whoever started us (nohup) stays ignored
            saved[num] = old
            signal.signal(num, _on_signal)
    try:
        yield
    finally:
        for num, old in saved.items():
            signal.signal(num, old if old is not None else signal.SIG_DFL)


#: R2206: click >= 8.2 raises this for a group named without a command (older clicks print the help)
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


class OstlabGroup(click.Group):
    """A click group that turns every failure into a one-line message and an exit status."""

    def main(self, *args: Any, **kwargs: Any) -> Any:  # noqa: D401
        kwargs.setdefault("standalone_mode", True)
        with _guard_streams(), _clean_signals():
            code = self._run(*args, **kwargs)
        sys.exit(code)

    def _run(self, *args: Any, **kwargs: Any) -> int:
        """R002, R2206, R2230-R2233: run the command; its exit status (standard output flushed first)."""
        try:
            try:
                rv = super().main(*args, **{**kwargs, "standalone_mode": False})
                # without standalone mode click returns the code of ``raise click.exceptions.Exit(n)``
                code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
            except click.exceptions.Exit as e:
                code = e.exit_code
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
                if not isinstance(e.code, (int, type(None))):
                    click.echo(str(e.code), err=True)
            sys.stdout.flush()  # R2230: a full device fails here, not in the interpreter's exit
            return code
        except click.exceptions.Abort:
            click.echo("ostlab: aborted", err=True)
            return 130
        except _NO_ARGS_IS_HELP as e:  # R2206: a group without a command shows its help, exit 0
            click.echo(e.ctx.get_help() if e.ctx is not None else e.format_message())
            sys.stdout.flush()
            return 0
        except click.ClickException as e:
            msg = " ".join(e.format_message().split())
            click.echo(f"ostlab: error: {msg}", err=True)
            return EXIT_INPUT if isinstance(e, click.UsageError) or e.exit_code == 2 else e.exit_code
        except InputError as e:
            if isinstance(e, StreamError) and e.source == "<stdout>":
                _silence_stdout()
            click.echo(f"ostlab: error: {e.one_line()}", err=True)
            return EXIT_INPUT
        except PipeClosed:
            _silence_stdout()  # R2231: the reader of standard output went away
            return EXIT_PIPE
        except KeyboardInterrupt:
            click.echo("ostlab: interrupted", err=True)
            return 128 + signal.SIGINT
        except Terminated as e:
            name = signal.Signals(e.signum).name
            click.echo("ostlab: interrupted" if name == "SIGINT" else f"ostlab: terminated by {name}", err=True)
            return 128 + e.signum
        except (InterpreterBug, Exception) as e:  # noqa: BLE001 - the last line of defence
            return self._bug(e)

    def _bug(self, e: BaseException) -> int:
        if os.environ.get("OSTLAB_DEBUG"):
            raise e
        kind = "internal error (a bug in ostlab, please report it)"
        click.echo(f"ostlab: {kind}: {type(e).__name__}: {' '.join(str(e).split())[:300]}", err=True)
        return EXIT_BUG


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
    "examples": ("examples",
                 "The example input files: a problem, a scenario, a fault schedule, a JavaScript implementation."),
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
