"""Checking each trace record against its channel's schema on read (spec/TRACE.md R1234-R1237).

A record of an event channel (keyframe, fsa, object, ...) is checked, once decoded, against the JSON
Schema of its topic, ``spec/schemas/<topic>.json``, the same file the writer registers (R1204).  A
record of the wrong shape (a field of the wrong type, a missing field, a negative id) is an input
error naming the file, the channel, the step and the field, so no later stage ever sees it.

A record that has its schema's shape is then checked against the run (R1236): the agents, objects
and cells it names exist (N, M and the area of the trace's scenario), a keyframe lists every agent
and object in order with the protocol's modules.

The schemas are compiled once per process by ``fastjsonschema`` into plain Python (``jsonschema``
takes about 20 times as long), with draft-04 semantics, where an integer is a number without a
fraction (SPEC.md R005: ``1.0`` is not an integer), and every integer gets the bound 2^63 - 1 (R205:
what every reader can hold).  A straight-line acceptor generated from the same schema (R1237) says
yes to the valid records first; only a refused record goes to ``fastjsonschema``, which names the field.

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
from dataclasses import dataclass
from typing import Any, Callable

from ..spec.errors import InputError, InterpreterBug
from ..spec.jsontext import get_json_text

__all__ = ["check_record", "get_record_problem", "get_record_validator", "get_run_world", "get_value_problem",
           "RunWorld", "SCHEMA_KEYWORDS"]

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


_FAST_KEYWORDS = frozenset({"$id", "$schema", "title", "description", "type", "properties", "required",
                            "additionalProperties", "items", "minItems", "maxItems", "enum", "minimum", "maximum"})
_TYPE_TESTS = {"integer": "type({v}) is int", "number": "type({v}) in (int, float)", "string": "type({v}) is str",
               "boolean": "type({v}) is bool", "null": "{v} is None", "array": "type({v}) is list",
               "object": "type({v}) is dict"}


class _NoFastPath(Exception):
    """A schema node the fast acceptor does not cover (fastjsonschema alone judges it)."""


def _emit(node: Any, v: str, lines: list[str], pad: str, consts: dict, depth: int) -> None:
    """R1237: lines that ``return False`` when the value named ``v`` breaks ``node``."""
    if not isinstance(node, dict) or set(node) - _FAST_KEYWORDS:
        raise _NoFastPath()
    types = node.get("type")
    if types is not None:
        names = [types] if isinstance(types, str) else list(types)
        if any(t not in _TYPE_TESTS for t in names):
            raise _NoFastPath()
        lines.append(f"{pad}if not ({' or '.join(_TYPE_TESTS[t].format(v=v) for t in names)}): return False")
    if "enum" in node:
        if not all(isinstance(e, str) for e in node["enum"]):
            raise _NoFastPath()
        name = f"E{len(consts)}"
        consts[name] = frozenset(node["enum"])
        lines.append(f"{pad}if not (type({v}) is str and {v} in {name}): return False")
    for key, op in (("minimum", "<"), ("maximum", ">")):
        if key in node:
            lines.append(f"{pad}if type({v}) in (int, float) and {v} {op} {node[key]!r}: return False")
    if "items" in node or "minItems" in node or "maxItems" in node:
        lines.append(f"{pad}if type({v}) is list:")
        inner = pad + "    "
        if "minItems" in node:
            lines.append(f"{inner}if len({v}) < {int(node['minItems'])}: return False")
        if "maxItems" in node:
            lines.append(f"{inner}if len({v}) > {int(node['maxItems'])}: return False")
        if isinstance(node.get("items"), dict):
            item = f"v{depth + 1}"
            lines.append(f"{inner}for {item} in {v}:")
            _emit(node["items"], item, lines, inner + "    ", consts, depth + 1)
        elif "items" in node:
            raise _NoFastPath()
        lines.append(f"{inner}pass")
    if "properties" in node or "required" in node or "additionalProperties" in node:
        lines.append(f"{pad}if type({v}) is dict:")
        inner = pad + "    "
        if node.get("required"):
            name = f"R{len(consts)}"
            consts[name] = frozenset(node["required"])
            lines.append(f"{inner}if not {name} <= {v}.keys(): return False")
        props = node.get("properties", {})
        for key, sub in props.items():
            item = f"v{depth + 1}"
            lines.append(f"{inner}{item} = {v}.get({key!r}, MISSING)")
            lines.append(f"{inner}if {item} is not MISSING:")
            _emit(sub, item, lines, inner + "    ", consts, depth + 1)
            lines.append(f"{inner}    pass")
        extra = node.get("additionalProperties", True)
        if extra is False:
            name = f"P{len(consts)}"
            consts[name] = frozenset(props)
            lines.append(f"{inner}if not {v}.keys() <= {name}: return False")
        elif isinstance(extra, dict):
            name = f"P{len(consts)}"
            consts[name] = frozenset(props)
            item = f"v{depth + 1}"
            lines.append(f"{inner}for k{depth + 1}, {item} in {v}.items():")
            lines.append(f"{inner}    if k{depth + 1} in {name}: continue")
            _emit(extra, item, lines, inner + "    ", consts, depth + 1)
        elif extra is not True:
            raise _NoFastPath()
        lines.append(f"{inner}pass")


def _compile_acceptor(schema: dict) -> Callable[[Any], bool] | None:
    """R1237: a fast test that is True exactly when ``schema`` (prepared, R1235) accepts a
    value, generated as straight Python (``type(v) is int`` tests); None where a keyword is not covered."""
    lines: list[str] = []
    consts: dict[str, Any] = {"MISSING": object()}
    try:
        _emit(schema, "v0", lines, "    ", consts, 0)
    except _NoFastPath:
        return None
    source = "def accept(v0):\n" + "\n".join(lines) + "\n    return True\n"
    namespace = dict(consts)
    exec(compile(source, "<ostlab record acceptor>", "exec"), namespace)  # noqa: S102 - our own schema's code
    return namespace["accept"]


_ACCEPTORS: dict[str, Callable[[Any], bool] | None] = {}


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
            _ACCEPTORS[topic] = _compile_acceptor(schema)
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


@dataclass(frozen=True)
class RunWorld:
    """R1236: what a trace's records are checked against: N agents, M objects, the area, the protocol's modules."""

    agents: int
    objects: int
    width: int
    height: int
    modules: frozenset[str] | None


def get_run_world(scenario: Any, run_config: Any) -> RunWorld | None:
    """R1236: the world of a trace's scenario attachment and run configuration (None when they are not
    well formed: then the scenario is refused where it is parsed, R202)."""
    try:
        n = scenario["agents"]
        m = len(scenario["objects"])
        area = scenario.get("area", {"width": 500, "height": 200})
        w, h = area["width"], area["height"]
    except (KeyError, TypeError, AttributeError):
        return None
    if not all(type(v) is int for v in (n, w, h)):
        return None
    modules = None
    protocol = run_config.get("protocol") if isinstance(run_config, dict) else None
    if isinstance(protocol, str):
        try:
            from ..spec.machines import get_protocol

            modules = frozenset(mod.name for mod in get_protocol(protocol).modules)
        except Exception:  # noqa: BLE001 - a protocol this ostlab does not know: its modules are not checked
            modules = None
    return RunWorld(n, m, w, h, modules)


_AGENT, _OBJECT, _CELL = "agent", "object", "cell"
#: R1236: the fields of each channel that name an agent, an object or a cell of the run.
VALUE_FIELDS: dict[str, tuple[tuple[tuple[str, ...], str], ...]] = {
    "fsa": ((("agent",), _AGENT), (("target",), _OBJECT)),
    "object": ((("object",), _OBJECT), (("agents", "*"), _AGENT), (("position",), _CELL)),
    "message_sent": ((("from",), _AGENT), (("to", "*"), _AGENT)),
    "message_delivered": ((("from",), _AGENT), (("to",), _AGENT)),
    "decision": ((("agent",), _AGENT),),
    "schedule": ((("agent",), _AGENT), (("schedule", "*", "object"), _OBJECT),
                 (("schedule", "*", "agents", "*"), _AGENT)),
    "fault": ((("agent",), _AGENT), (("from",), _AGENT), (("to",), _AGENT), (("suspected",), _AGENT),
              (("object",), _OBJECT)),  # a delay's `by` counts steps (R2015), it names no agent
    "summary": ((("agents", "*", "id"), _AGENT),),
    "keyframe": ((("agents", "*", "position"), _CELL), (("agents", "*", "target"), _OBJECT),
                 (("objects", "*", "position"), _CELL)),
}


def _walk(value: Any, path: tuple[str, ...], at: str) -> Any:
    """The values at ``path`` (``*``: every item) with their field names (R001's form)."""
    if not path:
        yield at, value
        return
    head, rest = path[0], path[1:]
    if head == "*":
        if isinstance(value, list):
            for i, item in enumerate(value):
                yield from _walk(item, rest, f"{at}[{i}]")
    elif isinstance(value, dict) and head in value:
        yield from _walk(value[head], rest, f"{at}.{head}" if at else head)


def _get_value_issue(value: Any, kind: str, world: RunWorld) -> str | None:
    if value is None:
        return None
    if kind == _AGENT:
        return None if 0 <= value < world.agents else f"{value} is not an agent of this run (N = {world.agents})"
    if kind == _OBJECT:
        return None if 0 <= value < world.objects else f"{value} is not an object of this run (M = {world.objects})"
    x, y = value
    if 0 <= x < world.width and 0 <= y < world.height:
        return None
    return f"{get_json_text(value)} is outside the {world.width} x {world.height} area"


def _is_keyframe_sound(record: dict, world: RunWorld) -> bool:
    """R1236, fast path: whether a keyframe's ids, cells, targets and modules all fit the run (one pass)."""
    agents, objects = record["agents"], record["objects"]
    if len(agents) != world.agents or len(objects) != world.objects:
        return False
    w, h, m, modules = world.width, world.height, world.objects, world.modules
    for i, a in enumerate(agents):
        x, y = a["position"]
        t = a["target"]
        if (a["id"] != i or not (x < w and y < h) or (t is not None and t >= m)
                or (modules is not None and a["modules"].keys() != modules)):
            return False
    for i, o in enumerate(objects):
        x, y = o["position"]
        if o["id"] != i or not (x < w and y < h):
            return False
    return True


def _is_sound(record: dict, topic: str, world: RunWorld) -> bool:
    """R1236, fast path for the frequent channels (the schema has already made every id a non-negative integer)."""
    if topic == "fsa":
        t = record.get("target")
        return record["agent"] < world.agents and (t is None or t < world.objects)
    if topic == "message_delivered":
        return record["from"] < world.agents and record["to"] < world.agents
    if topic == "message_sent":
        n = world.agents
        return record["from"] < n and all(j < n for j in record["to"])
    if topic == "keyframe":
        return _is_keyframe_sound(record, world)
    return False


def get_value_problem(record: dict, topic: str, world: RunWorld) -> tuple[str, str] | None:
    """R1236: None when every agent, object and cell a (schema-valid) record names exists in the run, else
    (field, what is wrong); a keyframe lists the agents 0..N-1 and objects 0..M-1 in order, each agent with
    the protocol's modules."""
    if _is_sound(record, topic, world):
        return None
    for path, kind in VALUE_FIELDS.get(topic, ()):
        for field, value in _walk(record, path, ""):
            issue = _get_value_issue(value, kind, world)
            if issue is not None:
                return field, issue
    if topic == "keyframe":
        for key, count in (("agents", world.agents), ("objects", world.objects)):
            items = record[key]
            if len(items) != count or any(item["id"] != i for i, item in enumerate(items)):
                return key, f"must list ids 0..{count - 1} in order, one each (R1106)"
        if world.modules is not None:
            for i, agent in enumerate(record["agents"]):
                if set(agent["modules"]) != world.modules:
                    return (f"agents[{i}].modules", f"must have the modules {', '.join(sorted(world.modules))} "
                            "of the run's protocol")
    return None


def check_record(record: Any, topic: str, step: int | None, source: str, world: RunWorld | None = None) -> None:
    """R1234, R1236: raise an input error naming file, channel, step and field when ``record`` is not of its
    schema or names an agent, object or cell that the run (``world``) does not have."""
    validate = _VALIDATORS.get(topic) if topic in _VALIDATORS else get_record_validator(topic)
    if validate is None:
        return
    accept = _ACCEPTORS.get(topic)
    try:
        if accept is None or not accept(record):
            validate(record)  # (the fast acceptor said no: fastjsonschema names the field)
    except Exception:  # noqa: BLE001 - the validator's own error; get_record_problem names the field
        problem, rule = get_record_problem(record, topic), "R1234"
        if problem is None:  # pragma: no cover - the same validator twice
            return
    else:  # (outside the try: the value check of a schema-valid record never falls back to the schema alone)
        problem, rule = (get_value_problem(record, topic, world) if world is not None else None), "R1236"
        if problem is None:
            return
    field, what = problem
    where = f"{topic} record" + (f" at step {step}" if step is not None else "")
    raise InputError(f"corrupt: {where}: {field + ': ' if field else ''}{what} ({rule})", source=source)
