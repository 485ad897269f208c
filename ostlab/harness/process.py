"""Running the implementation under test safely (spec/CONFORMANCE.md R1808-R1810).

The command is started from an argument list (never a shell), in a process group of its own,
with pipes on stdin, stdout and stderr.  Every read has a deadline and a size bound; a hang, a
crash, garbage or an oversized reply becomes a :class:`~ostlab.harness.wire.WireError`, and the
whole process group is killed so nothing is left running.
"""

from __future__ import annotations

import collections
import json
import os
import re
import selectors
import signal
import subprocess
import threading
import time
from typing import Any

from ..spec.errors import InputError
from ..spec.jsontext import parse_json_text
from .wire import REQUEST_TYPES, WireError, check_reply, check_request, quote

__all__ = ["MAX_REPLY_BYTES", "STDERR_LINES", "ImplProcess", "get_group_members", "is_cause_line"]

#: R1809: the longest reply line the harness reads; longer output is a failure, not an allocation.
MAX_REPLY_BYTES = 4 * 1024 * 1024
#: R1809: how many of the implementation's last stderr lines a crash report quotes.
STDERR_LINES = 8
_STDERR_LINE_LIMIT = 300
#: SPEC.md R2254: a stderr line that states why a program stopped: ``NameError: ...``, ``Error: ...``,
#: ``java.lang.IllegalStateException: ...``, ``error: ...``, ``fatal: ...``, ``panic: ...``
_CAUSE = re.compile(r"^\s*(?:Uncaught\s+|Exception in thread \"[^\"]*\"\s+)?"
                    r"(?:(?:[A-Za-z_$][\w$]*\.)*[A-Za-z_$]*(?:Error|Exception)|error|fatal|panic|ERROR|FATAL|PANIC)"
                    r"(?:\s*\[[^\]]*\])?:\s*\S")


def is_cause_line(line: str) -> bool:
    """SPEC.md R2254: whether a stderr line names the cause of a failure (an error's name and message).

    >>> is_cause_line("Error: Cannot find module '@mcap/core'")
    True
    >>> is_cause_line("ModuleNotFoundError: No module named 'numpy'")
    True
    >>> is_cause_line("    at Module._load (node:internal/modules/cjs/loader:1038:27)")
    False
    >>> is_cause_line("Node.js v20.20.2")
    False
    """
    return bool(_CAUSE.match(line))


def get_group_members(pgid: int) -> list[int]:
    """R1810: the live (non-zombie) processes of process group ``pgid``, from /proc where present."""
    if not os.path.isdir("/proc"):
        try:
            os.killpg(pgid, 0)
        except (ProcessLookupError, PermissionError):
            return []
        return [pgid]
    out = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as fh:
                stat = fh.read().decode("ascii", "replace")
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if len(fields) > 2 and fields[0] != "Z" and int(fields[2]) == pgid:
            out.append(int(name))
    return sorted(out)


class ImplProcess:
    """R1808: one running instance of the implementation under test, spoken to line by line."""

    def __init__(self, argv: list[str], *, timeout: float, cwd: str | None = None,
                 env: dict[str, str] | None = None):
        if not argv:
            raise ValueError("the implementation command is empty")
        self.argv = list(argv)
        self.timeout = timeout
        self.next_id = 0
        self.last_request: dict | None = None  # R1807: the request a content failure quotes
        self.last_reply: dict | None = None  # ... and what came back
        self._buffer = b""
        self._stderr: collections.deque[str] = collections.deque(maxlen=STDERR_LINES)
        self._cause: str | None = None  # R2254: the last stderr line naming a cause, however early it came
        try:
            self.proc = subprocess.Popen(
                self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                cwd=cwd, env=env, start_new_session=True, bufsize=0,
            )
        except OSError as err:
            raise WireError("start", f"cannot start {quote(self.argv[0])}: {err.strerror or err}") from None
        self.pgid = self.proc.pid
        os.set_blocking(self.proc.stdout.fileno(), False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self.proc.stdout, selectors.EVENT_READ)
        self._stderr_thread = threading.Thread(target=self._drain_stderr, daemon=True)
        self._stderr_thread.start()

    # -- stderr: the implementation's log, kept as its last lines ---------------------------------
    def _drain_stderr(self) -> None:
        pending = b""
        stream = self.proc.stderr
        while True:
            try:
                chunk = stream.read1(65536) if hasattr(stream, "read1") else os.read(stream.fileno(), 65536)
            except (OSError, ValueError):
                return
            if not chunk:
                if pending:
                    self._keep_stderr_line(pending)
                return
            pending += chunk
            *lines, pending = pending.split(b"\n")
            for line in lines:
                self._keep_stderr_line(line)
            pending = pending[-_STDERR_LINE_LIMIT * 4:]

    def _keep_stderr_line(self, raw: bytes) -> None:
        line = raw[:_STDERR_LINE_LIMIT].decode("utf-8", "replace").rstrip("\r")
        self._stderr.append(line)
        if is_cause_line(line):
            self._cause = line.strip()

    def stderr_cause(self) -> str | None:
        """SPEC.md R2254: the last stderr line that names the cause of a failure, or None."""
        self.stderr_tail()
        return self._cause

    def stderr_tail(self) -> list[str]:
        """The implementation's last stderr lines (R1809)."""
        if self.proc.poll() is not None:
            self._stderr_thread.join(timeout=0.2)  # let the last lines arrive
        return list(self._stderr)

    # -- requests and replies -------------------------------------------------------------------
    def request(self, body: dict, timeout: float | None = None) -> dict:
        """R1804-R1809: send one request (its id is assigned here) and return its checked reply."""
        request = {"id": self.next_id, **body}
        self.next_id += 1
        self.last_request = request
        check_request(request)
        line = (json.dumps(request, sort_keys=True, separators=(",", ":")) + "\n").encode("utf-8")
        try:
            self.proc.stdin.write(line)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            raise self._crashed(request) from None
        raw = self._read_line(request, self.timeout if timeout is None else timeout)
        try:
            reply = parse_json_text(raw, source="reply")
        except InputError as err:  # R020: replies are read as strictly as any input
            raise WireError("not_json", f"stdout line is not strict JSON ({err.reason}): {quote(raw)}", sent=request,
                            expected=f"one JSON {REQUEST_TYPES[request['type']]} reply line") from None
        self.last_reply = check_reply(reply, request["id"], REQUEST_TYPES[request["type"]])
        return self.last_reply

    def _read_line(self, request: dict, timeout: float) -> bytes:
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buffer:
            if len(self._buffer) > MAX_REPLY_BYTES:
                self.kill()
                raise WireError("too_long", f"reply line longer than {MAX_REPLY_BYTES} bytes; process group killed",
                                sent=request, got=self._buffer[:120])
            left = deadline - time.monotonic()
            if left <= 0:
                self.kill()
                raise WireError("timeout", f"no reply within {timeout:g} s; process group killed", sent=request)
            if not self._selector.select(left):
                continue
            try:
                chunk = os.read(self.proc.stdout.fileno(), 1 << 16)
            except BlockingIOError:
                continue
            except OSError:
                chunk = b""
            if not chunk:
                raise self._crashed(request)
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        if len(line) > MAX_REPLY_BYTES:
            self.kill()
            raise WireError("too_long", f"reply line longer than {MAX_REPLY_BYTES} bytes; process group killed",
                            sent=request, got=line[:120])
        return line.rstrip(b"\r")

    def _crashed(self, request: dict) -> WireError:
        try:
            status = self.proc.wait(timeout=min(self.timeout, 2.0))
        except subprocess.TimeoutExpired:
            status = None
        self.kill()
        tail = self.stderr_tail()
        how = ("closed its stdout" if status is None else
               f"exited with status {status}" if status >= 0 else f"was killed by signal {-status}")
        cause = self.stderr_cause()
        if cause is not None:  # R2254: the cause, not the tail of a stack trace
            return WireError("crash", f"implementation {how} before replying; stderr: {cause}", sent=request)
        last = " | ".join(tail[-3:]) if tail else "(stderr empty)"
        return WireError("crash", f"implementation {how} before replying; last stderr: {last}", sent=request)

    # -- ending -----------------------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """R1810: kill the whole process group (the command and anything it started)."""
        try:
            os.killpg(self.pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL cannot be ignored
            pass
        self._close_pipes()

    def _close_pipes(self) -> None:
        for stream in (self.proc.stdin, self.proc.stdout):
            try:
                stream.close()
            except OSError:
                pass
        try:
            self._selector.close()
        except (OSError, ValueError):
            pass

    def shutdown(self) -> list[str]:
        """R1810: ask the implementation to exit; return problems (no clean exit, leftover processes)."""
        problems: list[str] = []
        if self.alive:
            try:
                self.request({"type": "shutdown"}, timeout=min(self.timeout, 5.0))
            except WireError as err:
                problems.append(f"shutdown: {err}")
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            limit = min(self.timeout, 5.0)  # R1810: 5 s, or --timeout if shorter
            try:
                self.proc.wait(timeout=limit)
            except subprocess.TimeoutExpired:
                problems.append(f"did not exit within {limit:g} s after shutdown; killed")
        left = [p for p in get_group_members(self.pgid) if p != self.proc.pid]
        if left:
            problems.append(f"left {len(left)} process(es) of its group running after exit "
                            f"(pids {', '.join(map(str, left[:5]))}); killed")
        self.kill()
        return problems
