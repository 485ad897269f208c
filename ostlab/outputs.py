"""Writing the user's files safely (SPEC.md chapter 22, R2201-R2206).

Every file an ostlab command writes goes through this module:

* it never deletes or overwrites a file that ostlab did not create, unless the user passes
  ``--force`` (R2201); the refusal names every file it would touch (R2202);
* each output is written to a temporary file beside its target and renamed into place only when
  complete, so an interrupted write leaves no torn file (R2203);
* a write that fails (no space, no permission, no such folder, a directory in the way) is bad
  input: one line, exit 2 (R2204).

Which files ostlab created is kept in a ledger (R2205): one JSON line per file written, with its
absolute path and SHA-256, in ``$OSTLAB_STATE_DIR`` (default ``$XDG_STATE_HOME/ostlab``, else
``~/.local/state/ostlab``).  A file counts as ostlab's while its content still has a digest the
ledger (or a manifest that lists it, such as a vector corpus's ``MANIFEST.json``) records for it:
a file the user edited afterwards is theirs again.

>>> import os, tempfile
>>> d = tempfile.mkdtemp()
>>> p = os.path.join(d, "out.txt")
>>> _ = write_output(p, "one\\n")                     # new file: written
>>> _ = write_output(p, "two\\n")                     # ostlab's own file: may be replaced
>>> open(p, "w").write("mine\\n")                     # the user edits it: now it is theirs
5
>>> write_output(p, "three\\n")
Traceback (most recent call last):
    ...
ostlab.spec.errors.InputError: ...out.txt: exists and was not written by ostlab (or was edited since); pass --force to overwrite it
>>> _ = write_output(p, "three\\n", force=True)
>>> open(p).read()
'three\\n'
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import stat
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator, Mapping

from .spec.errors import InputError

__all__ = [
    "check_outputs",
    "compute_file_digest",
    "get_ledger_path",
    "is_ostlab_file",
    "open_output",
    "record_output",
    "remove_output",
    "write_output",
]

#: R2202: how many paths a refusal names before it says "and N more".
MAX_NAMED = 5


def get_ledger_path() -> Path:
    """R2205: the ledger of files ostlab wrote."""
    base = os.environ.get("OSTLAB_STATE_DIR")
    if not base:
        xdg = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
        base = os.path.join(xdg, "ostlab")
    return Path(base) / "outputs.jsonl"


def compute_file_digest(path: str | os.PathLike) -> str | None:
    """SHA-256 of a regular file's bytes, or None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _key(path: str | os.PathLike) -> str:
    return os.path.realpath(os.fspath(path))


def _read_ledger() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    try:
        with open(get_ledger_path(), encoding="utf-8") as fh:
            for line in fh:
                try:
                    entry = json.loads(line)
                    out.setdefault(str(entry["path"]), set()).add(str(entry["sha256"]))
                except (ValueError, KeyError, TypeError):
                    continue  # a torn or foreign line never makes a file ostlab's
    except OSError:
        pass
    return out


def record_output(path: str | os.PathLike, digest: str | None = None) -> None:
    """R2205: note in the ledger that ostlab wrote ``path`` (best effort: never fails the command)."""
    key = _key(path)
    digest = digest or compute_file_digest(key)
    if digest is None:
        return
    ledger = get_ledger_path()
    try:
        ledger.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"path": key, "sha256": digest}, sort_keys=True, separators=(",", ":")) + "\n"
        fd = os.open(ledger, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode("utf-8"))  # one write of one short line: appends do not interleave
        finally:
            os.close(fd)
    except OSError:
        pass


def is_ostlab_file(path: str | os.PathLike, known: Mapping[str, str] | None = None,
                   ledger: dict[str, set[str]] | None = None) -> bool:
    """R2205: whether the file at ``path`` still holds content ostlab wrote there.

    ``known`` maps real paths to digests from a manifest the command owns (a corpus's MANIFEST.json).
    """
    key = _key(path)
    digest = compute_file_digest(key)
    if digest is None:
        return False
    if known is not None and known.get(key) == digest:
        return True
    ledger = _read_ledger() if ledger is None else ledger
    return digest in ledger.get(key, ())


def _describe(paths: list[str]) -> str:
    shown = ", ".join(paths[:MAX_NAMED])
    more = len(paths) - MAX_NAMED
    return shown + (f" and {more} more" if more > 0 else "")


def check_outputs(targets: Iterable[str | os.PathLike] | Mapping[str, bytes | str], *, force: bool = False,
                  known: Mapping[str, str] | None = None) -> None:
    """R2201-R2202: refuse, before anything is written, targets that would overwrite the user's files.

    ``targets`` is a list of paths, or a mapping path -> the new content (a file that already holds
    exactly the new bytes may be rewritten: nothing is lost).  Directories in the way are refused even
    with ``force``.  The error names every file it would touch.
    """
    items = targets.items() if isinstance(targets, Mapping) else ((t, None) for t in targets)
    ledger = None
    foreign: list[str] = []
    for target, data in items:
        target = os.fspath(target)
        if target == "-":
            continue
        try:
            st = os.stat(target)
        except FileNotFoundError:
            continue
        except OSError as err:
            raise InputError(f"cannot write: {err.strerror or err}", source=target) from None
        if stat.S_ISDIR(st.st_mode):
            raise InputError("is a directory; give a file name", source=target)
        if not stat.S_ISREG(st.st_mode) or force:
            continue  # a device or pipe is written through (R2204); --force overrides the ledger
        if data is not None:
            new = data.encode("utf-8") if isinstance(data, str) else bytes(data)
            if compute_file_digest(target) == hashlib.sha256(new).hexdigest():
                continue
        if ledger is None:
            ledger = _read_ledger()
        if not is_ostlab_file(target, known, ledger):
            foreign.append(target)
    if foreign:
        verb = "exists" if len(foreign) == 1 else "exist"
        raise InputError(f"{verb} and {'was' if len(foreign) == 1 else 'were'} not written by ostlab "
                         f"(or {'was' if len(foreign) == 1 else 'were'} edited since); pass --force to "
                         f"overwrite {'it' if len(foreign) == 1 else 'them'}", source=_describe(foreign))


def _os_error(err: OSError, target: str) -> InputError:
    return InputError(f"cannot write: {err.strerror or err}", source=target)


@contextlib.contextmanager
def open_output(path: str | os.PathLike, mode: str = "wb", *, force: bool = False, checked: bool = False,
                encoding: str | None = "utf-8") -> Iterator[IO]:
    """R2203: a handle to a temporary file beside ``path``, renamed into place when the block succeeds.

    ``-`` is standard output.  An existing device or pipe (``/dev/null``, ``/dev/full``) is written
    directly and its errors surface (R2204).  ``checked=True`` when the caller already ran
    :func:`check_outputs` on this path.  On any failure the temporary file is removed and the target
    is untouched.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"open_output mode must be 'wb' or 'w', not {mode!r}")
    target = os.fspath(path)
    text = mode == "w"
    if target == "-":
        stream = sys.stdout if text else sys.stdout.buffer
        yield stream
        try:
            stream.flush()
        except OSError as err:
            raise _os_error(err, "<stdout>") from None
        return
    if not checked:
        check_outputs([target], force=force)
    real = _key(target)
    try:
        st = os.stat(real)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise _os_error(err, target) from None
    if st is not None and not stat.S_ISREG(st.st_mode):  # a device or a pipe: no rename possible
        try:
            fh = open(real, mode, encoding=encoding if text else None)
        except OSError as err:
            raise _os_error(err, target) from None
        try:
            with fh:
                yield fh
                fh.flush()
        except OSError as err:
            raise _os_error(err, target) from None
        return
    folder = os.path.dirname(real) or "."
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(real) + ".", suffix=".ostlab-tmp")
    except OSError as err:
        raise _os_error(err, target) from None
    done = False
    try:
        with os.fdopen(fd, mode, encoding=encoding if text else None) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if st is not None:
            os.chmod(tmp, stat.S_IMODE(st.st_mode))
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, real)
        done = True
    except OSError as err:
        raise _os_error(err, target) from None
    finally:
        if not done:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    record_output(real)


def write_output(path: str | os.PathLike, data: bytes | str, *, force: bool = False,
                 checked: bool = False) -> Path:
    """R2201-R2204: write ``data`` to ``path`` atomically, refusing to overwrite the user's file."""
    if not checked:
        check_outputs({os.fspath(path): data}, force=force)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with open_output(path, "wb", checked=True) as fh:
        fh.write(raw)
    return Path(path)


def remove_output(path: str | os.PathLike, known: Mapping[str, str] | None = None) -> bool:
    """R2201: delete ``path`` only if ostlab wrote its current content; return whether it was removed."""
    if not is_ostlab_file(path, known):
        return False
    try:
        os.unlink(path)
    except OSError as err:
        raise InputError(f"cannot remove: {err.strerror or err}", source=os.fspath(path)) from None
    return True
