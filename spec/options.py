"""Protocol options: which protocol takes which option, and their values (SPEC.md R1302, R1403).

Options travel in ``RunOptions.extra`` as sorted ``(name, value)`` pairs.  An option that does
not apply to the chosen protocol, or a bad value, is an :class:`InputError` naming the flag.

>>> parse_protocol_options("hcp", {"deadlock": "timeout"})
(('deadlock', 'timeout'),)
>>> parse_protocol_options("ccp", {"batch_size": 3})
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: --batch-size: applies only to --protocol ccp-batch, not ccp
"""

from __future__ import annotations

from typing import Any

from .errors import InputError
from .jsontext import get_json_text

__all__ = ["PROTOCOL_OPTIONS", "get_flag", "parse_protocol_options"]

#: R1302, R1403: option name -> (the protocols it applies to, its kind, its allowed values).
PROTOCOL_OPTIONS: dict[str, tuple[tuple[str, ...], str, tuple[str, ...] | None]] = {
    "deadlock": (("hcp",), "choice", ("none", "priority", "timeout")),
    "timeout": (("hcp",), "positive", None),
    "backoff": (("hcp",), "positive", None),
    "batch_size": (("ccp-batch",), "positive", None),
}


def get_flag(name: str) -> str:
    """The command-line flag of option ``name`` (``batch_size`` -> ``--batch-size``)."""
    return "--" + name.replace("_", "-")


def parse_protocol_options(protocol: str, given: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """R1302, R1403: validate the options given for ``protocol``; return them as sorted pairs.

    ``timeout`` and ``backoff`` further require ``deadlock`` = ``timeout``.
    """
    out = []
    for name in sorted(given):
        value = given[name]
        flag = get_flag(name)
        if name not in PROTOCOL_OPTIONS:
            raise InputError(f"is not a known protocol option; known: "
                             f"{', '.join(get_flag(n) for n in sorted(PROTOCOL_OPTIONS))}", field=flag)
        protocols, kind, choices = PROTOCOL_OPTIONS[name]
        if protocol not in protocols:
            raise InputError(f"applies only to --protocol {'|'.join(protocols)}, not {protocol}", field=flag)
        if kind == "choice":
            if value not in choices:
                raise InputError(f"must be one of {', '.join(choices)}, got {get_json_text(value)}", field=flag)
        elif isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"must be an integer >= 1, got {get_json_text(value)}", field=flag)
        out.append((name, value))
    if protocol == "hcp":
        scheme = given.get("deadlock", "priority")
        for name in ("timeout", "backoff"):
            if name in given and scheme != "timeout":
                raise InputError(f"applies only with --deadlock timeout, not {scheme}", field=get_flag(name))
    return tuple(out)
