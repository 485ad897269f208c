"""``ostlab serve``: ostlab itself speaking ``ostlab-conform/2`` on stdin/stdout (CONFORMANCE.md R1850).

The harness checks the reference through exactly the path any other implementation takes.

>>> Server().handle({"id": 0, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule"]})["type"]
'init_ok'
"""

from __future__ import annotations

import json
import os
import stat
import sys
from typing import IO, Any

from ..spec import SPEC_VERSION
from ..spec.coordination import compute_schedule, parse_problem, schedule_to_json
from ..spec.errors import InputError
from ..spec.jsontext import parse_json_text
from ..spec.reading import MAX_REQUEST_LINE_BYTES, get_file_kind, read_line
from .player import PLAYERS, CCPAgentPlayer
from .wire import LEVELS, PROTOCOL

__all__ = ["Server", "serve", "SERVE_LEVELS"]

#: The levels ``ostlab serve`` answers (run joins when the trace writer is present).
SERVE_LEVELS = LEVELS
#: R1869: the protocols ``ostlab serve`` runs, each offered as the feature ``protocol:<name>``.
RUN_PROTOCOLS = ("ccp", "ccp-batch", "ccp-coordinator", "hcp")
#: R1869: the protocols its agent player plays at the agent level.
AGENT_PROTOCOLS = tuple(PLAYERS)


class _Refusal(Exception):
    def __init__(self, code: str, message: str):
        self.code = code
        super().__init__(message)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("ostlab")
    except Exception:  # noqa: BLE001 - running from a source tree
        return "0.0.0"


def _run_levels() -> tuple[str, ...]:
    try:
        from .run_level import write_reference_trace  # noqa: F401
    except ImportError:
        return tuple(lv for lv in SERVE_LEVELS if lv != "run")
    return SERVE_LEVELS


class Server:
    """R1850: the request handlers; one instance per process."""

    def __init__(self) -> None:
        self.players: dict[tuple[int, int], CCPAgentPlayer] = {}

    def handle(self, req: Any) -> dict:
        rid = req.get("id") if isinstance(req, dict) and isinstance(req.get("id"), int) else 0
        try:
            if not isinstance(req, dict) or not isinstance(req.get("type"), str):
                raise _Refusal("bad_input", "a request is a JSON object with a string type")
            handler = getattr(self, f"do_{req['type']}", None)
            if handler is None:
                raise _Refusal("unsupported", f"unknown request type {req['type']!r}")
            body = handler(req)
            return {"in_reply_to": rid, "type": req["type"] + "_ok", **body}
        except _Refusal as r:
            return {"in_reply_to": rid, "type": "error", "code": r.code, "message": str(r)}
        except InputError as err:
            return {"in_reply_to": rid, "type": "error", "code": "bad_input", "message": err.one_line()}
        except KeyError as err:
            return {"in_reply_to": rid, "type": "error", "code": "bad_input",
                    "message": f"the request lacks the field {err}"[:500]}
        except (TypeError, ValueError, IndexError, RecursionError, AttributeError) as err:
            return {"in_reply_to": rid, "type": "error", "code": "bad_input",
                    "message": f"the request is malformed: {' '.join(str(err).split())}"[:500]}
        except Exception as err:  # noqa: BLE001 - R2212: one bad request never ends the session
            return {"in_reply_to": rid, "type": "error", "code": "internal",
                    "message": f"internal error (a bug in ostlab): {type(err).__name__}: {err}"[:500]}

    def do_init(self, req: dict) -> dict:
        if req.get("protocol") != PROTOCOL:
            raise _Refusal("unsupported", f"this implementation speaks {PROTOCOL}")
        return {"protocol": PROTOCOL, "spec_version": SPEC_VERSION,  # R2409: the version it targets
                "implementation": {"name": "ostlab", "version": _version()},
                "levels": list(_run_levels()),
                "features": [f"protocol:{p}" for p in RUN_PROTOCOLS] + [f"agent:{p}" for p in AGENT_PROTOCOLS]}

    def do_shutdown(self, req: dict) -> dict:
        return {}

    def do_schedule(self, req: dict) -> dict:
        """R1811: parse the problem (R711) and compute its schedule (R704-R706)."""
        return schedule_to_json(compute_schedule(parse_problem(req["problem"])))

    def do_run(self, req: dict) -> dict:
        from .run_level import write_reference_trace

        options = req["options"]
        if options.get("protocol") not in RUN_PROTOCOLS:
            raise _Refusal("unsupported", f"protocol {options.get('protocol')!r} is not implemented")
        trace = req["trace"]
        if not isinstance(trace, str) or not trace:
            raise _Refusal("bad_input", "trace must be a file name (a non-empty string)")
        try:
            mode = os.stat(trace).st_mode
        except OSError:
            mode = None
        if mode is not None and not stat.S_ISREG(mode):  # R2234: a FIFO or device is never waited on
            raise _Refusal("bad_input", f"{trace}: is {get_file_kind(mode)}, not a regular file (R2234)")
        write_reference_trace(req["scenario"], options, trace)
        return {"trace": trace}

    def do_agent_start(self, req: dict) -> dict:
        if req["protocol"] not in PLAYERS:
            raise _Refusal("unsupported", f"protocol {req['protocol']!r} is not implemented at the agent level")
        world = dict(req["world"], protocol_options=req.get("protocol_options") or {})
        self.players[(req["session"], req["agent"])] = PLAYERS[req["protocol"]](req["agent"], world)
        return {}

    def _player(self, req: dict) -> CCPAgentPlayer:
        try:
            return self.players[(req["session"], req["agent"])]
        except KeyError:
            raise _Refusal("bad_input", f"no agent {req['agent']} started in session {req['session']}") from None

    def do_agent_step(self, req: dict) -> dict:
        return self._player(req).step(req)

    def do_agent_settle(self, req: dict) -> dict:
        return self._player(req).settle(req)

    def do_agent_end(self, req: dict) -> dict:
        self.players.pop((req["session"], req["agent"]), None)
        return {}


def serve(stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> int:
    """R1850: answer one request per input line until ``shutdown`` or end of input."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    server = Server()
    source = getattr(stdin, "buffer", stdin)  # R2212: bytes, so a line that is not UTF-8 is refused, not fatal
    while True:
        line, too_long = read_line(source, MAX_REQUEST_LINE_BYTES)  # R030: bounded before it is kept
        if not line and not too_long:
            break
        if not too_long and not line.strip():
            continue
        try:
            if too_long:
                raise InputError(f"the line is longer than {MAX_REQUEST_LINE_BYTES:,} bytes, the limit for a "
                                 "request (R030)", source="request")
            req = parse_json_text(line, source="request")
        except InputError as err:  # R026: a bad line is refused; the session goes on
            req = None
            reply = {"in_reply_to": 0, "type": "error", "code": "bad_input", "message": err.one_line()}
        else:
            reply = server.handle(req)
        stdout.write(json.dumps(reply, sort_keys=True, separators=(",", ":")) + "\n")
        stdout.flush()
        if isinstance(req, dict) and req.get("type") == "shutdown":
            break
    return 0
