"""Small, strict JSON field checkers shared by every input format (SPEC.md R002, R202).

Each checker raises :class:`InputError` naming the field path and what is wrong.
"""

from __future__ import annotations

from typing import Any

from .errors import InputError, format_field
from .jsontext import get_json_text, get_json_type_name

__all__ = ["check_object", "check_int", "check_cell", "check_list", "Path"]

Path = tuple[str | int, ...]


def _fail(path: Path, message: str) -> InputError:
    return InputError(message, field=format_field(path))


def _describe(value: Any) -> str:
    """R025: a value as JSON text (null, true, [1, 2]), cut at 40 characters."""
    return get_json_text(value)


def check_object(value: Any, path: Path, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """A JSON object with exactly the ``required`` keys and possibly the ``optional`` ones."""
    if not isinstance(value, dict):
        raise _fail(path, f"must be an object, got {get_json_type_name(value)}")
    for key in required:
        if key not in value:
            raise _fail(path + (key,), "is missing")
    allowed = set(required) | set(optional)
    for key in sorted(k for k in value if k not in allowed):
        raise _fail(path + (key,), "is not a known field")
    return value


def check_int(value: Any, path: Path, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (never a bool or float) within ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(path, f"must be an integer, got {_describe(value)}")
    if minimum is not None and value < minimum:
        raise _fail(path, f"must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise _fail(path, f"must be <= {maximum}, got {value}")
    return value


def check_list(value: Any, path: Path, *, max_length: int | None = None) -> list:
    """A JSON array, at most ``max_length`` long."""
    if not isinstance(value, list):
        raise _fail(path, f"must be an array, got {get_json_type_name(value)}")
    if max_length is not None and len(value) > max_length:
        raise _fail(path, f"has {len(value)} entries, more than the limit {max_length}")
    return value


def check_cell(value: Any, path: Path, *, width: int | None = None, height: int | None = None) -> tuple[int, int]:
    """A cell ``[x, y]`` of non-negative integers, inside the area when its size is given."""
    if not isinstance(value, list) or len(value) != 2:
        raise _fail(path, f"must be [x, y], got {_describe(value)}")
    x = check_int(value[0], path + (0,), minimum=0)
    y = check_int(value[1], path + (1,), minimum=0)
    if width is not None and height is not None and (x >= width or y >= height):
        raise _fail(path, f"[{x}, {y}] is outside the {width} x {height} area")
    return (x, y)
