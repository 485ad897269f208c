"""Typed failures (SPEC.md chapter 0, R001-R003).

Two kinds of failure are kept apart, as in the WebAssembly reference interpreter:

* :class:`InputError` -- the *input* is wrong (a scenario, a problem, a trace, a reply from an
  implementation under test).  The CLI prints its one-line message and exits with status 2.
* :class:`InterpreterBug` -- the *reference itself* broke one of its own invariants.  It is never
  the user's fault and is never silenced.
"""

from __future__ import annotations

__all__ = ["InputError", "InterpreterBug", "format_field"]


def format_field(path: tuple[str | int, ...] | list[str | int]) -> str:
    """Render a field path such as ``("objects", 3, "location")`` as ``objects[3].location``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<root>"


class InputError(ValueError):
    """R001: bad input; carries the source (file), the field and what is wrong, on one line."""

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.reason = " ".join(str(message).split())  # always one line
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message exactly as the CLI prints it (R002)."""
        parts = [p for p in (self.source, self.field) if p]
        return ": ".join(parts + [self.reason])

    def with_source(self, source: str) -> "InputError":
        """Return the same error attributed to ``source`` (a file name) unless it already has one."""
        if self.source:
            return self
        return InputError(self.reason, source=source, field=self.field)


class InterpreterBug(AssertionError):
    """R003: the reference broke its own invariant; a bug in ostlab, not bad input."""
