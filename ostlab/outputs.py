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
ledger records for it: a file the user edited afterwards is theirs again.  Nothing a folder holds
(a manifest, say) ever vouches for a file (R2227).

The last step of a write never replaces what appeared after the check (R2228): a new file is put in
place with an atomic no-replace rename (``renameat2(RENAME_NOREPLACE)``, else a hard link), and an
existing file of ostlab's is swapped out atomically (``RENAME_EXCHANGE``) and checked once it is out
of the way, so the file replaced is exactly the one judged.  Deletion never follows a symlink and
moves the file aside before judging it (R2229).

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
import ctypes
import errno
import hashlib
import json
import os
import stat
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator, Mapping

from .spec.errors import InputError
from .spec.jsontext import parse_json_text
from .spec.reading import MAX_LEDGER_LINE_BYTES, open_input_file, read_line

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
    """R2205, R029: the ledger's entries; a line that is torn, foreign, over its bound or not strict JSON is
    skipped (it never makes a file ostlab's), and a ledger that is no regular file counts as empty."""
    out: dict[str, set[str]] = {}
    try:
        with open_input_file(get_ledger_path()) as fh:
            while True:
                line, too_long = read_line(fh, MAX_LEDGER_LINE_BYTES)
                if not line and not too_long:
                    break
                try:
                    entry = parse_json_text(line)
                    path, digest = entry["path"], entry["sha256"]
                except (InputError, KeyError, TypeError):
                    continue
                if isinstance(path, str) and isinstance(digest, str):
                    out.setdefault(path, set()).add(digest)
    except (InputError, OSError):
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
        fd = os.open(ledger, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NONBLOCK", 0), 0o644)  # R029
        try:
            if stat.S_ISREG(os.fstat(fd).st_mode):  # R029: a ledger that is a FIFO or device is never fed
                os.write(fd, line.encode("utf-8"))  # one write of one short line: appends do not interleave
        finally:
            os.close(fd)
    except OSError:
        pass


def is_ostlab_file(path: str | os.PathLike, ledger: dict[str, set[str]] | None = None) -> bool:
    """R2205: whether the file at ``path`` still holds content the ledger says ostlab wrote there."""
    key = _key(path)
    digest = compute_file_digest(key)
    if digest is None:
        return False
    ledger = _read_ledger() if ledger is None else ledger
    return digest in ledger.get(key, ())


def _describe(paths: list[str]) -> str:
    shown = ", ".join(paths[:MAX_NAMED])
    more = len(paths) - MAX_NAMED
    return shown + (f" and {more} more" if more > 0 else "")


def _check_file_name(target: str) -> None:
    """R2235: a file output whose name ends in a separator names a folder: refused, never written as a file."""
    if target.endswith(("/", os.sep) + ((os.altsep,) if os.altsep else ())):
        raise InputError("ends in a separator, so it names a folder; give a file name (R2235)", source=target)


def check_outputs(targets: Iterable[str | os.PathLike] | Mapping[str, bytes | str], *,
                  force: bool = False) -> None:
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
        _check_file_name(target)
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
        if not is_ostlab_file(target, ledger):
            foreign.append(target)
    if foreign:
        verb = "exists" if len(foreign) == 1 else "exist"
        raise InputError(f"{verb} and {'was' if len(foreign) == 1 else 'were'} not written by ostlab "
                         f"(or {'was' if len(foreign) == 1 else 'were'} edited since); pass --force to "
                         f"overwrite {'it' if len(foreign) == 1 else 'them'}", source=_describe(foreign))


# --- R2228-R2229: atomic no-replace and exchange renames -------------------------------------------

_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2          # Linux renameat2(2) flags
_MAC_RENAME_SWAP, _MAC_RENAME_EXCL = 0x2, 0x4        # macOS renamex_np(2) flags
_UNSUPPORTED = {getattr(errno, n) for n in ("ENOSYS", "EINVAL", "ENOTSUP", "EOPNOTSUPP") if hasattr(errno, n)}
_libc = None


def _get_libc():
    global _libc
    if _libc is None:
        try:
            _libc = ctypes.CDLL(None, use_errno=True)
        except OSError:  # pragma: no cover - a Python without a C library handle
            _libc = False
    return _libc


def _rename_flagged(src: str, dst: str, exchange: bool) -> bool:
    """Rename ``src`` to ``dst`` atomically without replacing (or, with ``exchange``, swapping) it.

    Returns False when neither ``renameat2`` (Linux) nor ``renamex_np`` (macOS) can do it here (the
    call is missing or the file system refuses the flag); raises the OSError of any other failure
    (``FileExistsError`` when ``dst`` exists and nothing may be replaced).
    """
    libc = _get_libc()
    if not libc:
        return False
    a, b = os.fsencode(src), os.fsencode(dst)
    if hasattr(libc, "renameat2"):
        rc = libc.renameat2(-100, a, -100, b, _RENAME_EXCHANGE if exchange else _RENAME_NOREPLACE)  # AT_FDCWD
    elif hasattr(libc, "renamex_np"):
        rc = libc.renamex_np(a, b, _MAC_RENAME_SWAP if exchange else _MAC_RENAME_EXCL)
    else:
        return False
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in _UNSUPPORTED:
        return False
    raise OSError(err, os.strerror(err), dst)


def _place_new(src: str, dst: str) -> None:
    """R2228: put ``src`` at ``dst`` only if nothing is there (FileExistsError otherwise), atomically."""
    if _rename_flagged(src, dst, exchange=False):
        return
    os.link(src, dst)  # link(2) never replaces: EEXIST is FileExistsError
    os.unlink(src)


def _is_replaceable(path: str, key: str, new_digest: str) -> bool:
    """R2201, R2228: whether the regular file now at ``path`` may be lost: ostlab wrote it at ``key``
    (the ledger) or it holds exactly the new bytes."""
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return False
    except OSError:
        return False
    digest = compute_file_digest(path)
    return digest is not None and (digest == new_digest or digest in _read_ledger().get(key, ()))


def _get_kept_name(real: str) -> str:
    """R2228: the name a finished output is saved under when a file appeared at its target."""
    stem, ext = os.path.splitext(real)
    return f"{stem}.ostlab-new{ext}"


def _commit(tmp: str, real: str, force: bool, shown: str) -> str:
    """R2228: move the finished temporary file ``tmp`` to ``real``; return the path it ends at.

    With ``force`` whatever is there is replaced.  Otherwise a free target is taken without replacing
    anything, and a file found there is swapped out atomically and kept (swapped back) unless it is
    ostlab's own; the new output is then saved beside it under a free name and the error says so.
    """
    if force:
        os.replace(tmp, real)
        return real
    new_digest = compute_file_digest(tmp) or ""
    for _ in range(8):  # a file that keeps appearing and vanishing cannot keep us here forever
        try:
            _place_new(tmp, real)
            return real
        except FileExistsError:
            pass
        if _rename_flagged(tmp, real, exchange=True):  # tmp now holds what was at real
            if _is_replaceable(tmp, real, new_digest):
                os.unlink(tmp)
                return real
            _rename_flagged(tmp, real, exchange=True)  # swap back: the file is the user's
            return _save_beside(tmp, real, shown)
        # no atomic exchange here: move the old file aside (atomic), judge it, then place ours
        aside = tmp + ".old"
        try:
            os.rename(real, aside)
        except FileNotFoundError:
            continue  # it vanished: take the free target
        if not _is_replaceable(aside, real, new_digest):
            with contextlib.suppress(FileExistsError):
                _place_new(aside, real)  # put the user's file back where it was
            return _save_beside(tmp, real, shown)
        try:
            _place_new(tmp, real)
        except FileExistsError:  # yet another file appeared meanwhile: keep it; ours goes beside
            os.unlink(aside)
            return _save_beside(tmp, real, shown)
        os.unlink(aside)
        return real
    return _save_beside(tmp, real, shown)


#: R2233: the signals held back while a final step swaps files (delivered once it is done).
_HELD_SIGNALS = tuple(getattr(__import__("signal"), n) for n in ("SIGTERM", "SIGHUP", "SIGINT")
                      if hasattr(__import__("signal"), n))
#: R2233: how many held steps are under way, and the signals that arrived meanwhile (first first).
_held = [0]
_pending: list[int] = []


def defer_signal(signum: int) -> bool:
    """R2233: whether a termination signal must wait (a held step is under way); it is kept to land after."""
    if _held[0]:
        _pending.append(signum)
        return True
    return False


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """R2233: a termination signal waits until the files being swapped are where they belong, so unwinding
    never removes a user's file that is, for an instant, under the temporary name.

    Two layers: the signal mask holds the kernel's delivery to this thread, and :func:`defer_signal`
    holds the Python handler, which the interpreter runs in the main thread even when another thread
    (numpy's BLAS pool) took the signal.
    """
    import signal

    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - no sigmask on this platform
        old = None
    _held[0] += 1
    try:
        yield
    finally:
        _held[0] -= 1
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if not _held[0] and _pending:
            signum = _pending[0]
            _pending.clear()
            handler = signal.getsignal(signum)
            if callable(handler):
                handler(signum, None)  # (the command's handler: it unwinds from here, R2233)


def _save_beside(tmp: str, real: str, shown: str) -> str:
    """R2228: keep a finished output whose target was taken meanwhile; raise the error naming both."""
    base = _get_kept_name(real)
    stem, ext = os.path.splitext(base)
    for n in range(1, 1000):
        cand = base if n == 1 else f"{stem}-{n}{ext}"
        try:
            _place_new(tmp, cand)
        except FileExistsError:
            continue
        record_output(cand)
        saved = os.path.join(os.path.dirname(shown), os.path.basename(cand))
        raise InputError(f"a file appeared here while ostlab was writing; it was kept, and the new output "
                         f"was saved as {saved}", source=shown)
    raise InputError("a file appeared here while ostlab was writing; it was kept, and no free name was "
                     "found for the new output", source=shown)


def _open_device(real: str, target: str, mode: str, encoding: str | None) -> IO:
    """R2234: an existing device or FIFO, opened for writing without waiting: a FIFO nobody reads is refused."""
    flags = os.O_WRONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(real, flags)
    except OSError as err:
        if err.errno == errno.ENXIO:
            raise InputError("cannot write: it is a FIFO that no process is reading (R2234)", source=target) from None
        raise _os_error(err, target) from None
    try:
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise InputError("is a directory; give a file name", source=target)
        os.set_blocking(fd, True)
        return os.fdopen(fd, mode, encoding=encoding)
    except BaseException:
        os.close(fd)
        raise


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
    _check_file_name(target)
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
        fh = _open_device(real, target, mode, encoding if text else None)
        try:
            with fh:
                yield fh
                fh.flush()
        except OSError as err:
            raise _os_error(err, target) from None
        return
    folder = os.path.dirname(real) or "."
    tmp, done = None, False
    try:
        with _signals_held():  # R2233: a signal lands only once ``tmp`` names the file, inside this try
            try:
                fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(real) + ".",
                                           suffix=".ostlab-tmp")
            except OSError as err:
                raise _os_error(err, target) from None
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
        try:
            with _signals_held():
                _commit(tmp, real, force, target)
        finally:
            done = not os.path.lexists(tmp)
    except OSError as err:
        raise _os_error(err, target) from None
    finally:
        if tmp is not None and not done:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    record_output(real)


def write_output(path: str | os.PathLike, data: bytes | str, *, force: bool = False,
                 checked: bool = False) -> Path:
    """R2201-R2204: write ``data`` to ``path`` atomically, refusing to overwrite the user's file."""
    if not checked:
        check_outputs({os.fspath(path): data}, force=force)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with open_output(path, "wb", force=force, checked=True) as fh:
        fh.write(raw)
    return Path(path)


def remove_output(path: str | os.PathLike, *, root: str | os.PathLike | None = None,
                  force: bool = False) -> bool:
    """R2229: delete ``path`` only if it is a regular file (never through a symlink) inside ``root``
    whose content the ledger says ostlab wrote (any regular file with ``force``); return whether it went.

    The file is first moved aside atomically, then judged, so what is deleted is exactly what was
    judged; a file that fails the test is put back.  Termination signals wait meanwhile (R2233).
    """
    with _signals_held():
        return _remove_output(path, root, force)


def _remove_output(path: str | os.PathLike, root: str | os.PathLike | None, force: bool) -> bool:
    target = os.fspath(path)
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return False
    except OSError as err:
        raise InputError(f"cannot remove: {err.strerror or err}", source=target) from None
    if not stat.S_ISREG(st.st_mode):
        return False  # a symlink, folder, device or pipe is never deleted
    key = _key(target)  # a regular file: its real path goes through the folders only
    if root is not None:
        top = _key(root)
        if os.path.commonpath([top, key]) != top:
            return False  # a folder symlink led outside ``root``
    folder = os.path.dirname(key) or "."
    aside = os.path.join(folder, f".{os.path.basename(key)}.{os.getpid()}.ostlab-rm")
    try:
        _place_new(target, aside)
    except FileNotFoundError:
        return False
    except OSError as err:
        raise InputError(f"cannot remove: {err.strerror or err}", source=target) from None
    digest = compute_file_digest(aside)
    ok = stat.S_ISREG(os.lstat(aside).st_mode) and (
        force or (digest is not None and digest in _read_ledger().get(key, ())))
    if ok:
        os.unlink(aside)
        return True
    try:
        _place_new(aside, key)
    except FileExistsError:  # a new file took its place meanwhile: keep both, say where ours is
        raise InputError(f"was replaced while ostlab was removing it; the old file is kept as {aside}",
                         source=target) from None
    return False
