"""Reading input bytes with a bound, from regular files only (SPEC.md R027-R030).

Every byte ostlab reads from a file or a stream goes through :func:`read_input_file` or
:func:`read_stream`: a limit per kind of input is checked before anything is allocated (a regular
file's size first, then every read stops at the limit plus one byte), and a path that names a FIFO,
a device, a socket or a folder is refused at once, without waiting for a writer.

>>> import os, tempfile
>>> d = tempfile.mkdtemp()
>>> p = os.path.join(d, "s.json")
>>> _ = open(p, "wb").write(b'{"agents": 2}')
>>> read_input_file(p, 100)
b'{"agents": 2}'
>>> read_input_file(p, 5)
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: ...s.json: is larger than 5 bytes, the limit for this input (R027)
>>> read_input_file(d, 100)
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: ...: is a folder, not a regular file (R028)
"""

from __future__ import annotations

import os
import stat
from typing import IO, Any

from .errors import InputError

__all__ = [
    "MAX_DOCUMENT_BYTES",
    "MAX_REQUEST_LINE_BYTES",
    "MAX_EVENTS_FILE_BYTES",
    "MAX_CACHE_BYTES",
    "MAX_LEDGER_LINE_BYTES",
    "get_file_kind",
    "open_input_file",
    "read_input_file",
    "read_stream",
    "read_line",
    "load_json_file",
]

#: R027: a scenario, problem, fault schedule, mutants file or standard input ('-'): 32 MiB (the
#: largest scenario R205 allows, 100,000 objects, is 8.6 MB canonical and 22.8 MB indented by 4).
MAX_DOCUMENT_BYTES = 32 << 20
#: R027, R030: one request line of ``ostlab serve`` (a run request carries a whole scenario).
MAX_REQUEST_LINE_BYTES = 32 << 20
#: R027: the interim JSON-lines event file of ``check-trace FILE.jsonl``.
MAX_EVENTS_FILE_BYTES = 64 << 20
#: R027, R029: one cached result of a sweep (R1921).
MAX_CACHE_BYTES = 16 << 20
#: R029: one line of the ledger of files ostlab wrote (R2205): a real path and a digest.
MAX_LEDGER_LINE_BYTES = 64 << 10

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
_CHUNK = 1 << 20


def get_file_kind(mode: int) -> str:
    """R028: what a non-regular file is, in words (a folder, a FIFO, a device, a socket)."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _too_large(limit: int, source: str | None, what: str) -> InputError:
    return InputError(f"is larger than {limit:,} bytes, the limit for {what} (R027)", source=source)


def open_input_file(path: str | os.PathLike, source: str | None = None) -> IO[bytes]:
    """R028: open a regular file for reading; anything else is refused at once (a FIFO is never waited on)."""
    name = source if source is not None else os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise InputError(f"cannot read: {err.strerror or err}", source=name) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise InputError(f"is {get_file_kind(mode)}, not a regular file (R028)", source=name)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_stream(stream: Any, limit: int, source: str | None = "<stdin>", what: str = "this input",
                hint: int | None = None) -> bytes:
    """R027: every byte of the binary ``stream`` to its end, refused once it passes ``limit`` (at most limit + 1
    bytes are read; ``hint``, a file's size, makes the first read take it whole)."""
    parts: list[bytes] = []
    total = 0
    size = min(limit + 1, (hint + 1) if hint is not None else _CHUNK)
    try:
        while True:
            chunk = stream.read(max(1, min(size, limit + 1 - total)))
            if not chunk:
                break
            parts.append(chunk)
            total += len(chunk)
            if total > limit:
                raise _too_large(limit, source, what)
            size = _CHUNK
    except OSError as err:
        raise InputError(f"cannot read: {err.strerror or err}", source=source) from None
    return parts[0] if len(parts) == 1 else b"".join(parts)


def read_input_file(path: str | os.PathLike, limit: int, source: str | None = None,
                    what: str = "this input") -> bytes:
    """R027-R028: the bytes of the regular file at ``path``, refused before reading when over ``limit``."""
    name = source if source is not None else os.fspath(path)
    with open_input_file(path, name) as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > limit:
            raise _too_large(limit, name, what)
        return read_stream(fh, limit, name, what, hint=size)


def read_line(stream: Any, limit: int) -> tuple[bytes, bool]:
    """R030: the next line of ``stream`` (b"" at the end) and whether it was longer than ``limit``.

    A longer line is read on to its end in pieces and dropped, so it never occupies more than
    ``limit`` + 1 MiB.
    """
    line = stream.readline(limit + 1)
    if len(line) <= limit or line.endswith(b"\n"):
        return line, False
    while line and not line.endswith(b"\n"):
        line = stream.readline(_CHUNK)
    return b"", True


def load_json_file(path: str | os.PathLike, limit: int = MAX_DOCUMENT_BYTES, source: str | None = None,
                   what: str = "this input") -> Any:
    """R020, R027-R028: a JSON file read with its bound and decoded by the strict reader."""
    from .jsontext import parse_json_text

    name = source if source is not None else os.fspath(path)
    return parse_json_text(read_input_file(path, limit, name, what), source=name)
