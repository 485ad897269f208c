"""Reading JSON text strictly, the one way every input is decoded (SPEC.md R020-R026).

>>> parse_json_text('{"agents": 2}')
{'agents': 2}
>>> parse_json_text('{"agents": 2, "agents": 3}', source="s.json")
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: s.json: duplicate key "agents" (R021)
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from .errors import InputError

__all__ = ["MAX_JSON_DEPTH", "MAX_INT_DIGITS", "parse_json_text", "get_json_depth", "get_json_type_name",
           "get_json_text"]

#: R022: the deepest nesting of arrays and objects any input may have.
MAX_JSON_DEPTH = 100
#: R023: the most digits an integer literal may have.
MAX_INT_DIGITS = 1000

_STRING = re.compile(rb'"[^"]*"')
_ESCAPE = re.compile(rb"\\.", re.DOTALL)
_KEEP = bytes(range(256)).translate(None, b'"[]{}')
_PARENS = bytes.maketrans(b"[]{}", b"()()")
_OPEN_RUN = re.compile(rb"\(+")
_LONG_DIGITS = re.compile(rb"[0-9]{%d,}" % (MAX_INT_DIGITS + 1))


def get_json_type_name(value: Any) -> str:
    """R025: the JSON name of a decoded value's type (null, boolean, integer, number, string, array, object)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "array"
    if isinstance(value, dict):
        return "object"
    return type(value).__name__


def get_json_text(value: Any, limit: int = 40) -> str:
    """R025: a decoded value as JSON text (``null``, ``true``, ``[1, 2]``) for a message, cut at ``limit``."""
    try:
        text = json.dumps(value, ensure_ascii=False, allow_nan=False)
    except (TypeError, ValueError):
        text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def get_json_depth(data: bytes, limit: int | None = None) -> int:
    """R022: the deepest nesting of ``[`` and ``{`` in JSON text (brackets inside strings do not count).

    With ``limit``, counting stops once the depth is known to pass it (the result is then ``limit + 1``).

    >>> get_json_depth(b'{"a": [1, [2]], "b": "[[["}')
    3
    """
    return _get_depth(_get_structure(data), limit)


def _get_structure(data: bytes) -> bytes:
    """The brackets of JSON text outside strings (escapes dropped first, then everything else)."""
    if b"\\" in data:
        data = _ESCAPE.sub(b"", data)
    return _STRING.sub(b"", data.translate(None, _KEEP))


def _get_depth(bare: bytes, limit: int | None = None) -> int:
    """Peel innermost bracket pairs, one nesting level per pass (no per-character Python loop)."""
    s = bare.translate(_PARENS)
    depth = 0
    while s:
        if limit is not None and depth > limit:
            return limit + 1
        t = s.replace(b"()", b"")
        if t == s:  # unbalanced brackets (malformed JSON): the longest run of openers still nests
            runs = [len(m) for m in _OPEN_RUN.findall(s)]
            return depth + max(runs, default=0)
        s, depth = t, depth + 1
    return depth


def _pairs(pairs: list[tuple[str, Any]]) -> dict:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set = set()
        for key, _ in pairs:
            if key in seen:
                raise InputError(f"duplicate key {json.dumps(key)[:60]} (R021)")
            seen.add(key)
    return out


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise InputError(f"the number {text[:40]} is out of range (R024)")
    return value


def _constant(text: str) -> float:
    raise InputError(f"{text} is not JSON (R024)")


def parse_json_text(data: str | bytes, source: str | None = None) -> Any:
    """R020-R024: decode JSON text strictly: UTF-8, no duplicate keys, bounded depth and integers, finite numbers."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text", source=source) from None
    depth = _get_depth(_get_structure(raw), MAX_JSON_DEPTH)
    if depth > MAX_JSON_DEPTH:
        raise InputError(f"JSON nested more than {MAX_JSON_DEPTH} levels deep (R022)", source=source)
    long = _LONG_DIGITS.search(raw)
    if long is not None:  # (rare: look again with the strings taken out)
        bare = re.sub(rb'"[^"]*"', b'""', _ESCAPE.sub(b"", raw))
        long = _LONG_DIGITS.search(bare)
    if long is not None:
        digits = re.match(rb"[0-9]*", bare[long.start():]).end()
        raise InputError(f"a number of {digits} digits is too large (at most {MAX_INT_DIGITS} digits, R023)",
                         source=source)
    try:
        return json.loads(text, object_pairs_hook=_pairs, parse_float=_float,
                          parse_constant=_constant)
    except InputError as err:
        raise err.with_source(source) if source else err
    except json.JSONDecodeError as err:
        raise InputError(f"malformed JSON at line {err.lineno} column {err.colno}: {err.msg}", source=source) from None
    except (RecursionError, ValueError) as err:  # defence in depth: R022/R023 should have caught it
        raise InputError(f"unreadable JSON: {' '.join(str(err).split())[:120]}", source=source) from None
