"""Checking each trace record against its channel's schema on read (spec/TRACE.md R1234-R1236).

A record of an event channel (keyframe, fsa, object, ...) is checked, once decoded, against the JSON
Schema of its topic, ``spec/schemas/<topic>.json``, the same file the writer registers (R1204).  A
record of the wrong shape (a field of the wrong type, a missing field, a negative id) is an input
error naming the file, the channel, the step and the field, so no later stage ever sees it.

The schemas are compiled once per process by ``fastjsonschema`` into plain Python (a few
microseconds per record; ``jsonschema`` takes about 20 times as long).  They are compiled with
draft-04 semantics, where an integer is a number without a fraction (SPEC.md R005: ``1.0`` is not an
integer), and every integer gets the bound 2^63 - 1 (R205: what every reader can hold).

>>> check_record({"step": 3, "agent": 0, "module": "search", "from": "A", "event": "e", "to": "B"}, "fsa", 3, "t.mcap")
>>> check_record({"step": 3, "agent": None, "module": "search", "from": "A", "event": "e", "to": "B"},
...              "fsa", 3, "t.mcap")
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: t.mcap: corrupt: fsa record at step 3: agent: must be integer, got null (R1234)
"""

from __future__ import annotations

import copy
import json
from typing import Any, Callable

from ..spec.errors import InputError, InterpreterBug
from ..spec.jsontext import get_json_text

__all__ = ["check_record", "get_record_problem", "get_record_validator", "SCHEMA_KEYWORDS"]

#: R1235: the JSON Schema keywords the event schemas may use (draft-04 meaning); a schema with any
#: other keyword is refused when compiled, so a new keyword is never silently ignored.
SCHEMA_KEYWORDS = frozenset({
    "$id", "$schema", "title", "description", "type", "properties", "required", "additionalProperties",
    "items", "minItems", "maxItems", "enum", "const", "minimum", "maximum", "minLength", "maxLength",
    "minProperties", "maxProperties", "uniqueItems", "anyOf", "oneOf", "allOf", "not",
})
#: R1235: the largest integer a record may hold (R205).
MAX_RECORD_INTEGER = 2**63 - 1
_DRAFT04 = "http://json-schema.org/draft-04/schema#"
_VALIDATORS: dict[str, Callable[[Any], Any] | None] = {}
_SUBSCHEMA_LISTS = ("anyOf", "oneOf", "allOf")


def _prepare(node: Any, topic: str) -> Any:
    """R1235: a schema node in draft-04 form: keywords checked, ``const`` as a one-value ``enum``,
    integers bounded by 2^63 - 1."""
    if not isinstance(node, dict):
        return node
    unknown = sorted(set(node) - SCHEMA_KEYWORDS)
    if unknown:
        raise InterpreterBug(f"spec/schemas/{topic}.json uses {', '.join(unknown)}, which traces/records.py "
                             "does not check (R1235): add it to SCHEMA_KEYWORDS with its meaning")
    out = dict(node)
    if "const" in out:
        out["enum"] = [out.pop("const")]
    if "properties" in out:
        out["properties"] = {k: _prepare(v, topic) for k, v in out["properties"].items()}
    for key in ("items", "additionalProperties", "not"):
        if isinstance(out.get(key), dict):
            out[key] = _prepare(out[key], topic)
    for key in _SUBSCHEMA_LISTS:
        if key in out:
            out[key] = [_prepare(v, topic) for v in out[key]]
    types = out.get("type")
    if (types == "integer" or isinstance(types, list) and "integer" in types) and "maximum" not in out:
        out["maximum"] = MAX_RECORD_INTEGER
    return out


def get_record_validator(topic: str) -> Callable[[Any], Any] | None:
    """R1234: the compiled check of ``topic``'s schema (None for a topic without one), cached per process."""
    if topic not in _VALIDATORS:
        import fastjsonschema

        from .format import SCHEMA_DIR

        path = SCHEMA_DIR / f"{topic}.json"
        if not path.is_file() or topic.startswith(("foxglove.", "/")):
            _VALIDATORS[topic] = None
        else:
            schema = _prepare(copy.deepcopy(json.loads(path.read_bytes())), topic)
            schema["$schema"] = _DRAFT04
            schema.pop("$id", None)
            _VALIDATORS[topic] = fastjsonschema.compile(schema, detailed_exceptions=True)
    return _VALIDATORS[topic]


def _describe(err: Any) -> tuple[str, str]:
    """The field (R001's form, ``agents[0].position``) and what is wrong with it (R025's words)."""
    name = str(getattr(err, "name", "") or "data")
    field = name[4:].lstrip(".") if name.startswith("data") else name
    rule = getattr(err, "rule", None)
    value = getattr(err, "value", None)
    if rule == "required":
        definition = getattr(err, "definition", {}) or {}
        missing = sorted(set(definition.get("required", ())) - set(value or ()))
        return field, f"lacks the field {', '.join(missing) or '?'}"
    message = str(getattr(err, "message", "")).strip()
    if message.startswith(name):
        message = message[len(name):].strip()
    return field, f"{message}, got {get_json_text(value)}"


def get_record_problem(record: Any, topic: str) -> tuple[str, str] | None:
    """R1234: None when ``record`` has the shape of ``topic``'s schema, else (field, what is wrong)."""
    validate = get_record_validator(topic)
    if validate is None:
        return None
    try:
        validate(record)
    except Exception as err:  # noqa: BLE001 - fastjsonschema's JsonSchemaValueException (and nothing else)
        if type(err).__name__ not in ("JsonSchemaValueException", "JsonSchemaValuesException"):
            raise
        return _describe(err)
    return None


def check_record(record: Any, topic: str, step: int | None, source: str) -> None:
    """R1234: raise an input error naming file, channel, step and field when ``record`` is not of its schema."""
    validate = _VALIDATORS.get(topic) if topic in _VALIDATORS else get_record_validator(topic)
    if validate is None:
        return
    try:
        validate(record)
        return
    except Exception:  # noqa: BLE001 - described below
        pass
    problem = get_record_problem(record, topic)
    if problem is None:  # pragma: no cover - the same validator twice
        return
    field, what = problem
    where = f"{topic} record" + (f" at step {step}" if step is not None else "")
    raise InputError(f"corrupt: {where}: {field + ': ' if field else ''}{what} (R1234)", source=source)
