"""The wire protocol ``ostlab-conform/2`` (spec/CONFORMANCE.md R1801-R1810): names, schemas, checks.

>>> check_reply({"in_reply_to": 3, "type": "error", "code": "bad_input", "message": "n_i > N"}, 3, "schedule_ok")
{'in_reply_to': 3, 'type': 'error', 'code': 'bad_input', 'message': 'n_i > N'}
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # jsonschema loads on first use: ``ostlab serve`` never needs it
    import jsonschema

__all__ = [
    "PROTOCOL",
    "LEVELS",
    "ERROR_CODES",
    "REQUEST_TYPES",
    "REPLY_TYPES",
    "WireError",
    "get_schema",
    "check_request",
    "check_reply",
    "quote",
]

#: R1801: the protocol version this harness speaks.
PROTOCOL = "ostlab-conform/2"
#: R1802: the conformance levels, in the order the harness runs them.
LEVELS = ("schedule", "run", "agent")
#: R1806: the error codes a rejection carries.
ERROR_CODES = ("bad_input", "unsupported", "internal")
#: R1804: each request type and the reply type that answers it.
REQUEST_TYPES = {
    "init": "init_ok",
    "schedule": "schedule_ok",
    "run": "run_ok",
    "agent_start": "agent_start_ok",
    "agent_step": "agent_step_ok",
    "agent_settle": "agent_settle_ok",
    "agent_end": "agent_end_ok",
    "shutdown": "shutdown_ok",
}
REPLY_TYPES = tuple(REQUEST_TYPES.values()) + ("error",)


class WireError(Exception):
    """R1807: a reply that breaks the protocol; ``kind`` names which way, the message says how."""

    def __init__(self, kind: str, message: str, *, sent: Any = None, expected: str | None = None,
                 got: Any = None):
        self.kind = kind
        self.sent = sent
        self.expected = expected
        self.got = got
        super().__init__(" ".join(str(message).split()))

    def explain(self) -> str:
        """The failure as 'reason; sent ...; expected ...; got ...' (R1807)."""
        parts = [str(self)]
        if isinstance(self.sent, dict) and "type" in self.sent:
            parts.append(f"sent {self.sent['type']} request {self.sent.get('id')}: {quote(self.sent)}")
        elif self.sent is not None:
            parts.append(f"sent {quote(self.sent)}")
        if self.expected is not None:
            parts.append(f"expected {self.expected}")
        if self.got is not None:
            parts.append(f"got {quote(self.got)}")
        return "; ".join(parts)


def quote(value: Any, limit: int = 200) -> str:
    """A value as short one-line text: JSON for data, repr for raw lines, cut at ``limit``."""
    if isinstance(value, (bytes, str)):
        text = repr(value if isinstance(value, str) else value.decode("utf-8", "replace"))
    else:
        text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return text if len(text) <= limit else text[: limit - 3] + "..."


@lru_cache(maxsize=None)
def _load(name: str) -> dict:
    text = resources.files("ostlab.spec").joinpath("schemas", "conformance", name).read_text(encoding="utf-8")
    return json.loads(text)


@lru_cache(maxsize=None)
def get_schema(direction: str, name: str) -> "jsonschema.protocols.Validator":
    """R1803: the validator for request or reply ``name``, built from the published schema file."""
    import jsonschema

    root = _load({"request": "requests.json", "reply": "replies.json"}[direction])
    if name not in root["$defs"]:
        raise KeyError(f"no {direction} schema {name!r}")
    schema = dict(root)
    schema.pop("required", None)
    schema.pop("properties", None)
    schema["$ref"] = f"#/$defs/{name}"
    return jsonschema.Draft202012Validator(schema)


def _first_error(validator: "jsonschema.protocols.Validator", data: Any) -> str | None:
    errors = sorted(validator.iter_errors(data), key=lambda e: (list(e.absolute_path), e.message))
    if not errors:
        return None
    e = errors[0]
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path) or "<root>"
    message = e.message
    if e.validator == "type":  # R025: JSON's names, not Python's reprs (None, True, 'x')
        from ..spec.jsontext import get_json_text

        message = f"{get_json_text(e.instance)} is not of type {json.dumps(e.validator_value)}"
    return f"{where.lstrip('.')}: {message[:200]}"


def check_request(request: dict) -> dict:
    """R1803: the harness's own request must match its schema (a failure is a bug in the harness)."""
    problem = _first_error(get_schema("request", request.get("type", "?")), request)
    if problem:
        raise AssertionError(f"harness built a bad {request.get('type')} request: {problem}")
    return request


def check_reply(reply: Any, request_id: int, expected: str) -> dict:
    """R1805-R1807: a decoded reply answers request ``request_id`` with ``expected`` or ``error``."""
    want = f"a {expected} or error reply to request {request_id}"
    if not isinstance(reply, dict):
        raise WireError("schema", "reply is not a JSON object", expected=want, got=reply)
    rid = reply.get("in_reply_to")
    if rid != request_id:
        raise WireError("wrong_reply", f"reply is for request {quote(rid)}, not for request {request_id}",
                        expected=want, got=reply)
    kind = reply.get("type")
    if kind not in (expected, "error"):
        raise WireError("wrong_reply", f"reply type {quote(kind)} does not answer this request",
                        expected=want, got=reply)
    problem = _first_error(get_schema("reply", kind), reply)
    if problem:
        raise WireError("schema", f"{kind} reply violates replies.json: {problem}", expected=want, got=reply)
    return reply
