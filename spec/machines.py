"""State machines as data, parsed from SPEC.md's tables (SPEC.md chapter 6, R601-R619).

SPEC.md is the one source of every protocol's tables (R615): each table there follows a marker
line ``<!-- table: NAME -->`` and is read here with the ``markdown-it-py`` parser (CommonMark with
GitHub-flavoured tables).  This module holds the data classes, the loader that builds one
:class:`Protocol` per row of SPEC.md's ``protocols`` table (variants apply their ``changes``
tables to their base's rows, R618), and the helpers that draw a table.  Nothing is parsed at
import: the first :func:`get_protocol` (or any use of ``PROTOCOLS``, ``CCP``, ...) parses
SPEC.md once and caches the result.

>>> motion = get_protocol("ccp").module("motion")
>>> motion.initial, motion.outgoing("WAITING")[0].target
('SWEEPING', 'MOVING')
>>> [t.realizes for t in get_protocol("ccp").module("comm").outgoing("SELECTING")]
[None, 'round_closed']
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
from collections.abc import Iterator, Mapping, MutableMapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .errors import InterpreterBug

__all__ = [
    "NameMeaning",
    "RecordPattern",
    "Transition",
    "Machine",
    "ProjectionRule",
    "Protocol",
    "SpecTable",
    "SpecTableError",
    "CCP_GLOBAL",
    "CCP_SEARCH",
    "CCP_COMM",
    "CCP_MOTION",
    "CCP_PROJECTION",
    "CCP",
    "HCP_GLOBAL",
    "HCP_SEARCH",
    "HCP_MOTION",
    "HCP_COMM",
    "HCP_PROJECTION",
    "HCP",
    "CCP_COORDINATOR_GLOBAL",
    "CCP_COORDINATOR_COMM",
    "CCP_COORDINATOR",
    "CCP_BATCH_GLOBAL",
    "CCP_BATCH_COMM",
    "CCP_BATCH_MOTION",
    "CCP_BATCH_PROJECTION",
    "CCP_BATCH",
    "PROTOCOLS",
    "get_protocol",
    "get_protocols",
    "get_spec_tables",
    "parse_spec_tables",
    "compute_protocols",
    "compute_protocols_json",
    "compute_global_state",
    "is_records_match",
    "machine_to_graph",
    "machine_to_dot",
]


@dataclass(frozen=True, slots=True)
class RecordPattern:
    """R617: one item of a row's ``records`` cell: a topic, its kinds, and how many.

    ``kinds`` are the ``kind`` of a ``message_sent`` record or the ``event`` of an ``object``
    record (empty: any); ``count`` is ``""`` (exactly one), ``"?"`` (at most one), ``"*"`` (any
    number) or ``"+"`` (at least one).
    """

    topic: str
    kinds: tuple[str, ...] = ()
    count: str = ""


@dataclass(frozen=True, slots=True)
class Transition:
    """R602: one row: in ``source`` on ``event``, if ``guard``, do ``action`` and enter ``target``.

    ``realizes`` names the global (Fig. 2) event this module row realizes, if any (R605, R619);
    ``records`` what the row's action reports besides its ``fsa`` record (R617).
    """

    source: str
    event: str
    target: str
    guard: str | None = None
    action: str | None = None
    realizes: str | None = None
    records: tuple[RecordPattern, ...] = ()


@dataclass(frozen=True)
class Machine:
    """R601: a finite state automaton given as a table; rows are tried in table order (R603)."""

    name: str
    states: tuple[str, ...]
    initial: str
    final: tuple[str, ...]
    transitions: tuple[Transition, ...]
    activities: tuple[tuple[str, str], ...] = ()  # (state, activity performed in the move phase)

    def outgoing(self, state: str) -> tuple[Transition, ...]:
        """The rows leaving ``state``, in table order."""
        return tuple(t for t in self.transitions if t.source == state)

    def activity(self, state: str) -> str | None:
        """R604: the activity a module performs in ``state`` during the move phase."""
        return dict(self.activities).get(state)

    @property
    def events(self) -> tuple[str, ...]:
        return tuple(sorted({t.event for t in self.transitions}))

    def allows(self, source: str, event: str, target: str) -> bool:
        """Whether some row goes from ``source`` on ``event`` to ``target`` (trace validation)."""
        return any(t.source == source and t.event == event and t.target == target for t in self.transitions)


@dataclass(frozen=True, slots=True)
class ProjectionRule:
    """R605: module states (``None`` = any) that project onto a global state; first match wins."""

    search: str | None
    comm: str | None
    motion: str | None
    state: str


@dataclass(frozen=True, slots=True)
class NameMeaning:
    """R620: what one name of a protocol's tables means (``module`` empty: in every module using it)."""

    name: str
    kind: str  # event, guard, action or activity
    module: str
    meaning: str
    rules: str


@dataclass(frozen=True)
class Protocol:
    """A protocol's tables: the global FSA, one FSA per module, and the projection between them."""

    name: str
    global_machine: Machine
    modules: tuple[Machine, ...]  # in the order a step runs them (R606): search, motion, comm
    projection: tuple[ProjectionRule, ...]
    names: tuple[NameMeaning, ...] = ()  # R620: what each event, guard, action and activity name means

    def module(self, name: str) -> Machine:
        return next(m for m in self.modules if m.name == name)

    def meaning(self, kind: str, name: str, module: str) -> NameMeaning | None:
        """R620: the entry that says what ``name`` means in ``module`` (a module's own entry first)."""
        found = {(n.kind, n.name, n.module): n for n in self.names}
        return found.get((kind, name, module)) or found.get((kind, name, ""))


# -- reading SPEC.md's tables (R615-R618) --------------------------------------------------------

#: R615: marked tables that are not protocol tables (read by tests and tools, not by the loader): R1114's
#: messages and R2403's formats.
OTHER_TABLES = ("messages", "formats")

#: R615: the line that introduces a normative table.
TABLE_MARKER = re.compile(r"^<!--\s*table:\s*(?P<name>[a-z0-9 -]+?)\s*-->\s*$")


class SpecTableError(InterpreterBug):
    """R615: SPEC.md's tables are malformed (the packaged spec itself is broken, never bad input)."""


@dataclass(frozen=True)
class SpecTable:
    """R615: one normative table of SPEC.md: its name, column names and cell texts, by row."""

    name: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    line: int  # 1-based line of its marker in SPEC.md

    def records(self) -> list[dict[str, str]]:
        """The rows as ``{column: cell text}`` dicts, in table order."""
        return [dict(zip(self.columns, row)) for row in self.rows]


def _cell_text(inline) -> str:
    """The plain text of one cell: code spans lose their backticks, escapes are resolved."""
    out = []
    for tok in inline.children or ():
        if tok.type in ("text", "code_inline"):
            out.append(tok.content)
        elif tok.type in ("softbreak", "hardbreak"):
            out.append(" ")
    return " ".join("".join(out).split())


def parse_spec_tables(text: str) -> dict[str, SpecTable]:
    """R615: every marked table of a Markdown text, by name (markdown-it-py, GFM tables).

    >>> t = parse_spec_tables("<!-- table: demo -->\\n| a | b |\\n|---|---|\\n| `x` | |\\n")
    >>> t["demo"].columns, t["demo"].rows
    (('a', 'b'), (('x', ''),))
    """
    from markdown_it import MarkdownIt  # imported here: only the first get_protocol pays for it

    # Pass 1, block structure only (fast): the markers and the line ranges of the tables they mark.
    tokens = MarkdownIt("commonmark", {"html": True}).enable("table").disable("inline").parse(text)
    found: list[tuple[str, int, tuple[int, int]]] = []
    pending: tuple[str, int] | None = None
    for tok in tokens:
        if tok.type == "html_block" and "table:" in tok.content:
            match = TABLE_MARKER.match(tok.content.strip())
            if match is None:
                raise SpecTableError(f"SPEC.md:{tok.map[0] + 1}: malformed table marker {tok.content.strip()!r}")
            if pending is not None:
                raise SpecTableError(f"SPEC.md:{pending[1]}: marker {pending[0]!r} is not followed by a table")
            pending = (match["name"], tok.map[0] + 1)
        elif pending is not None and tok.nesting >= 0 and tok.level == 0:
            if tok.type != "table_open":
                raise SpecTableError(f"SPEC.md:{pending[1]}: marker {pending[0]!r} is not followed by a table")
            found.append((pending[0], pending[1], tuple(tok.map)))
            pending = None
    if pending is not None:
        raise SpecTableError(f"SPEC.md:{pending[1]}: marker {pending[0]!r} is not followed by a table")
    # Pass 2, the marked tables alone with inline parsing, so each cell's text is plain text.
    lines = text.splitlines()
    snippet = "\n\n".join("\n".join(lines[a:b]) for _, _, (a, b) in found)
    parsed = MarkdownIt("commonmark").enable("table").parse(snippet)
    tables: dict[str, SpecTable] = {}
    grids: list[list[tuple[str, ...]]] = []
    row: list[str] = []
    for tok in parsed:
        if tok.type == "table_open":
            grids.append([])
        elif tok.type == "tr_open":
            row = []
        elif tok.type == "inline":
            row.append(_cell_text(tok))
        elif tok.type == "tr_close":
            grids[-1].append(tuple(row))
    if len(grids) != len(found):
        raise SpecTableError(f"SPEC.md: {len(found)} marked tables, but {len(grids)} parsed")
    for (name, line, _), grid in zip(found, grids):
        if name in tables:
            raise SpecTableError(f"SPEC.md:{line}: table {name!r} is defined twice")
        tables[name] = SpecTable(name, grid[0], tuple(grid[1:]), line)
    return tables


#: R615: the cache file format of the parsed tables (bump it when SpecTable changes).
TABLE_CACHE_FORMAT = "ostlab-spec-tables/1"


def get_table_cache_path(key: str) -> Path | None:
    """R615: where the parsed tables of one SPEC.md are cached: ``$OSTLAB_CACHE_DIR``, else the user cache."""
    root = os.environ.get("OSTLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "ostlab")
    return Path(root) / f"spec-tables-{key[:32]}.json" if root else None


def _read_table_cache(path: Path, key: str) -> dict[str, SpecTable] | None:
    try:
        data = json.loads(path.read_bytes())
        if data.get("format") != TABLE_CACHE_FORMAT or data.get("key") != key:
            return None
        return {t["name"]: SpecTable(t["name"], tuple(t["columns"]), tuple(tuple(r) for r in t["rows"]), t["line"])
                for t in data["tables"]}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # no cache, or a damaged one: parse instead


def _write_table_cache(path: Path, key: str, tables: dict[str, SpecTable]) -> None:
    data = {"format": TABLE_CACHE_FORMAT, "key": key,
            "tables": [{"name": t.name, "columns": list(t.columns), "rows": [list(r) for r in t.rows],
                        "line": t.line} for t in tables.values()]}
    import tempfile  # imported here: only a process that parses pays for it

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=path.name, suffix=".tmp",
                                         delete=False) as fh:
            fh.write(json.dumps(data, sort_keys=True, separators=(",", ":")).encode("utf-8"))
        os.replace(fh.name, path)  # atomic: a concurrent reader sees the old file or the new one
    except OSError:
        pass  # a cache that cannot be written only costs the next process a parse


@functools.cache
def get_spec_tables() -> dict[str, SpecTable]:
    """R615: the marked tables of the packaged SPEC.md, parsed once per process and cached on disk.

    The cache is keyed by the SHA-256 of SPEC.md and of this module, so editing either reparses.
    """
    package = resources.files(__package__)
    raw = package.joinpath("SPEC.md").read_bytes()
    try:
        loader = package.joinpath("machines.py").read_bytes()
    except OSError:  # installed without its source: no key to trust, so no cache
        return parse_spec_tables(raw.decode("utf-8"))
    key = hashlib.sha256(raw + b"\0" + loader).hexdigest()
    path = get_table_cache_path(key)
    cached = _read_table_cache(path, key) if path is not None else None
    if cached is not None:
        return cached
    tables = parse_spec_tables(raw.decode("utf-8"))
    if path is not None:
        _write_table_cache(path, key, tables)
    return tables


_RECORD_ITEM = re.compile(r"^(?P<topic>[a-z_]+)(?: (?P<kinds>[a-z_]+(?:\|[a-z_]+)*))?(?: (?P<count>[?*+]))?$")
_STATE_COLUMNS = ("state", "role", "activity")
_ROW_COLUMNS = ("source", "event", "guard", "action", "target", "realizes", "records")
_CHANGE_COLUMNS = ("change", "at") + _ROW_COLUMNS
_PROJECTION_COLUMNS = ("search", "comm", "motion", "state")


def _parse_records(cell: str, where: str) -> tuple[RecordPattern, ...]:
    """R617: a ``records`` cell: comma-separated ``topic [kind|kind...] [?|*|+]`` items."""
    if not cell:
        return ()
    out = []
    for item in cell.split(","):
        match = _RECORD_ITEM.match(item.strip())
        if match is None:
            raise SpecTableError(f"{where}: records item {item.strip()!r} is not 'topic [kinds] [?*+]'")
        kinds = tuple(match["kinds"].split("|")) if match["kinds"] else ()
        out.append(RecordPattern(match["topic"], kinds, match["count"] or ""))
    return tuple(out)


def _check_columns(table: SpecTable, allowed: tuple[str, ...], required: tuple[str, ...]) -> None:
    unknown = [c for c in table.columns if c not in allowed]
    missing = [c for c in required if c not in table.columns]
    if unknown or missing:
        raise SpecTableError(f"SPEC.md:{table.line}: table {table.name!r}: unknown columns {unknown}, "
                             f"missing columns {missing}")


def _parse_row(cells: dict[str, str], where: str) -> Transition:
    """R616: one row of a ``rows`` (or ``changes``) table; a blank cell is no name."""
    if not cells.get("source") or not cells.get("event") or not cells.get("target"):
        raise SpecTableError(f"{where}: a row needs a source, an event and a target")
    return Transition(cells["source"], cells["event"], cells["target"], cells.get("guard") or None,
                      cells.get("action") or None, cells.get("realizes") or None,
                      _parse_records(cells.get("records", ""), where))


def _parse_states(table: SpecTable) -> tuple[tuple[str, ...], str, tuple[str, ...], tuple[tuple[str, str], ...]]:
    """R616: a ``states`` table: the states in order, the initial one, the final ones, the activities."""
    _check_columns(table, _STATE_COLUMNS, ("state", "role"))
    states, initial, final, activities = [], [], [], []
    for k, cells in enumerate(table.records()):
        s, role = cells["state"], cells["role"]
        if not s or role not in ("", "initial", "final"):
            raise SpecTableError(f"SPEC.md:{table.line}: table {table.name!r} row {k + 1}: bad state or role")
        states.append(s)
        if role == "initial":
            initial.append(s)
        elif role == "final":
            final.append(s)
        if cells.get("activity"):
            activities.append((s, cells["activity"]))
    if len(initial) != 1 or not final:
        raise SpecTableError(f"SPEC.md:{table.line}: table {table.name!r} needs one initial and a final state")
    return tuple(states), initial[0], tuple(final), tuple(activities)


def _apply_changes(rows: list[Transition], table: SpecTable) -> list[Transition]:
    """R618: a variant's ``changes`` table applied, in table order, to its base's rows."""
    _check_columns(table, _CHANGE_COLUMNS, ("change", "at", "source", "event", "target"))
    rows = list(rows)
    for k, cells in enumerate(table.records()):
        where = f"SPEC.md:{table.line}: table {table.name!r} row {k + 1}"
        change, at = cells["change"], cells["at"]
        if change == "append":
            if at:
                raise SpecTableError(f"{where}: append takes no 'at'")
            rows.append(_parse_row(cells, where))
            continue
        hits = [n for n, t in enumerate(rows) if f"{t.source} {t.event}" == at]
        if len(hits) != 1:
            raise SpecTableError(f"{where}: 'at' {at!r} names {len(hits)} rows of the base, not one")
        n = hits[0]
        if change == "remove":
            if any(cells.get(c) for c in _ROW_COLUMNS):
                raise SpecTableError(f"{where}: remove takes only 'at'")
            del rows[n]
        elif change == "replace":
            rows[n] = _parse_row(cells, where)
        elif change == "insert":
            rows.insert(n, _parse_row(cells, where))
        else:
            raise SpecTableError(f"{where}: change {change!r} is not append, insert, remove or replace")
    return rows


def _parse_projection(table: SpecTable) -> tuple[ProjectionRule, ...]:
    """R605, R616: a ``projection`` table; a blank module cell matches any state."""
    _check_columns(table, _PROJECTION_COLUMNS, _PROJECTION_COLUMNS)
    return tuple(ProjectionRule(c["search"] or None, c["comm"] or None, c["motion"] or None, c["state"])
                 for c in table.records())


_NAME_COLUMNS = ("name", "kind", "module", "meaning", "rules")
_NAME_KINDS = ("event", "guard", "action", "activity")


def _parse_names(table: SpecTable, base: tuple[NameMeaning, ...]) -> tuple[NameMeaning, ...]:
    """R620: a ``names`` table over the base's entries (an entry with the same name, kind, module replaces it)."""
    _check_columns(table, _NAME_COLUMNS, _NAME_COLUMNS)
    out = {(n.kind, n.name, n.module): n for n in base}
    own = set()
    for k, c in enumerate(table.records()):
        key = (c["kind"], c["name"], c["module"])
        if c["kind"] not in _NAME_KINDS or not c["name"] or not c["meaning"] or key in own:
            raise SpecTableError(f"SPEC.md:{table.line}: table {table.name!r} row {k + 1}: bad or repeated entry")
        own.add(key)
        out[key] = NameMeaning(c["name"], c["kind"], c["module"], c["meaning"], c["rules"])
    return tuple(out.values())


def _check_names(p: Protocol, own: set[tuple[str, str, str]], line: int) -> None:
    """R620: every name of the protocol's module rows has a meaning; every entry of its own table is used."""
    used = set()
    for m in p.modules:
        uses = [(kind, name) for t in m.transitions
                for kind, name in (("event", t.event), ("guard", t.guard), ("action", t.action)) if name]
        uses += [("activity", a) for _, a in m.activities]
        for kind, name in uses:
            n = p.meaning(kind, name, m.name)
            if n is None:
                raise SpecTableError(f"SPEC.md:{line}: protocol {p.name!r}: the {kind} {name!r} of its {m.name} "
                                     f"rows has no entry in a names table (R620)")
            used.add((n.kind, n.name, n.module))
    unused = sorted(own - used)
    if unused:
        raise SpecTableError(f"SPEC.md:{line}: protocol {p.name!r}: names entries no row uses: {unused} (R620)")


def compute_protocols(tables: Mapping[str, SpecTable]) -> dict[str, Protocol]:
    """R615-R618: every protocol of the ``protocols`` table, built from the marked tables.

    Every table must be used: a marked table no protocol reads is an error (a misspelt name
    cannot pass silently).
    """
    used: set[str] = set()

    def get(name: str) -> SpecTable | None:
        if name in tables:
            used.add(name)
        return tables.get(name)

    index = get("protocols")
    if index is None:
        raise SpecTableError("SPEC.md has no 'protocols' table (R615)")
    _check_columns(index, ("protocol", "base", "modules", "rules"), ("protocol", "base", "modules"))
    out: dict[str, Protocol] = {}
    for cells in index.records():
        name, base_name = cells["protocol"], cells["base"] or None
        base = out.get(base_name) if base_name else None
        if base_name and base is None:
            raise SpecTableError(f"SPEC.md:{index.line}: protocol {name!r}: base {base_name!r} is not listed before it")
        module_names = tuple(m.strip() for m in cells["modules"].split(","))
        machines = []
        for part in ("global",) + module_names:
            label = name if part == "global" else part
            base_machine = None
            if base is not None:
                base_machine = base.global_machine if part == "global" else base.module(part)
            states_t, rows_t, changes_t = get(f"{name} {part} states"), get(f"{name} {part} rows"), \
                get(f"{name} {part} changes")
            if states_t is not None:
                states, initial, final, activities = _parse_states(states_t)
            elif base_machine is not None:
                states, initial, final, activities = (base_machine.states, base_machine.initial,
                                                      base_machine.final, base_machine.activities)
            else:
                raise SpecTableError(f"protocol {name!r}: no table '{name} {part} states' (R616)")
            if rows_t is not None and changes_t is not None:
                raise SpecTableError(f"protocol {name!r} {part}: both a rows and a changes table (R618)")
            if rows_t is not None:
                _check_columns(rows_t, _ROW_COLUMNS, ("source", "event", "guard", "action", "target"))
                rows = [_parse_row(c, f"SPEC.md:{rows_t.line}: table {rows_t.name!r} row {k + 1}")
                        for k, c in enumerate(rows_t.records())]
            elif base_machine is not None:
                rows = list(base_machine.transitions)
                if changes_t is not None:
                    rows = _apply_changes(rows, changes_t)
            else:
                raise SpecTableError(f"protocol {name!r}: no table '{name} {part} rows' (R616)")
            if (base_machine is not None and base_machine.name == label and states_t is None and rows_t is None
                    and changes_t is None):
                machines.append(base_machine)  # inherited unchanged: the base's very table (R618)
                continue
            for t in rows:
                if t.source not in states or t.target not in states:
                    raise SpecTableError(f"protocol {name!r} {part}: row {t.source} {t.event} names a state "
                                         f"not in its states table")
            machines.append(Machine(label, states, initial, final, tuple(rows), activities))
        projection_t = get(f"{name} projection")
        if projection_t is not None:
            projection = _parse_projection(projection_t)
        elif base is not None:
            projection = base.projection
        else:
            raise SpecTableError(f"protocol {name!r}: no table '{name} projection' (R616)")
        names_t = get(f"{name} names")
        names = base.names if base is not None else ()
        protocol = Protocol(name, machines[0], tuple(machines[1:]), projection,
                            _parse_names(names_t, names) if names_t is not None else names)
        if protocol.names:
            own = {(c["kind"], c["name"], c["module"]) for c in names_t.records()} if names_t is not None else set()
            _check_names(protocol, own, names_t.line if names_t is not None else index.line)
        out[name] = protocol
    unused = sorted(set(tables) - used - set(OTHER_TABLES))
    if unused:
        raise SpecTableError(f"SPEC.md: tables no protocol reads: {', '.join(unused)} (R615)")
    return out


def compute_protocols_json(protocols: Mapping[str, Protocol]) -> dict:
    """R615: the protocols' tables as plain JSON data (what ``tests/data/machines-frozen.json`` pins).

    >>> sorted(compute_protocols_json(PROTOCOLS)["ccp"])
    ['global_machine', 'modules', 'name', 'projection']
    """
    def machine(m: Machine) -> dict:
        return {"name": m.name, "states": list(m.states), "initial": m.initial, "final": list(m.final),
                "transitions": [{"source": t.source, "event": t.event, "guard": t.guard, "action": t.action,
                                 "target": t.target, "realizes": t.realizes} for t in m.transitions],
                "activities": [list(a) for a in m.activities]}

    return {name: {"name": p.name, "global_machine": machine(p.global_machine),
                   "modules": [machine(m) for m in p.modules],
                   "projection": [[r.search, r.comm, r.motion, r.state] for r in p.projection]}
            for name, p in protocols.items()}


@functools.cache
def get_protocols() -> dict[str, Protocol]:
    """R615: every protocol's tables, parsed from the packaged SPEC.md on first use."""
    return compute_protocols(get_spec_tables())


class _Protocols(MutableMapping):
    """``PROTOCOLS``: every protocol's tables by name, parsed from SPEC.md on first access.

    It can be added to, as the dict it replaces could (tests register a variant logic under a new
    name with the tables of an existing protocol); :func:`get_protocol` sees the additions.
    """

    def __getitem__(self, name: str) -> Protocol:
        return get_protocols()[name]

    def __setitem__(self, name: str, protocol: Protocol) -> None:
        get_protocols()[name] = protocol

    def __delitem__(self, name: str) -> None:
        del get_protocols()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(get_protocols())

    def __len__(self) -> int:
        return len(get_protocols())

    def __repr__(self) -> str:
        return f"PROTOCOLS({', '.join(self)})"


#: Every protocol's tables by name (a mapping filled from SPEC.md on first use).
PROTOCOLS: MutableMapping[str, Protocol] = _Protocols()

#: The named tables kept for readers of the code: name -> (protocol, part).
_NAMED = {
    "CCP": ("ccp", None), "CCP_GLOBAL": ("ccp", "global"), "CCP_SEARCH": ("ccp", "search"),
    "CCP_COMM": ("ccp", "comm"), "CCP_MOTION": ("ccp", "motion"), "CCP_PROJECTION": ("ccp", "projection"),
    "HCP": ("hcp", None), "HCP_GLOBAL": ("hcp", "global"), "HCP_SEARCH": ("hcp", "search"),
    "HCP_MOTION": ("hcp", "motion"), "HCP_COMM": ("hcp", "comm"), "HCP_PROJECTION": ("hcp", "projection"),
    "CCP_COORDINATOR": ("ccp-coordinator", None), "CCP_COORDINATOR_GLOBAL": ("ccp-coordinator", "global"),
    "CCP_COORDINATOR_COMM": ("ccp-coordinator", "comm"),
    "CCP_BATCH": ("ccp-batch", None), "CCP_BATCH_GLOBAL": ("ccp-batch", "global"),
    "CCP_BATCH_COMM": ("ccp-batch", "comm"), "CCP_BATCH_MOTION": ("ccp-batch", "motion"),
    "CCP_BATCH_PROJECTION": ("ccp-batch", "projection"),
}


def __getattr__(name: str):
    """The named tables (``CCP``, ``CCP_MOTION``, ...), parsed on first use (PEP 562)."""
    if name not in _NAMED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    protocol, part = _NAMED[name]
    p = get_protocols()[protocol]
    if part is None:
        return p
    if part == "global":
        return p.global_machine
    if part == "projection":
        return p.projection
    return p.module(part)


def get_protocol(name: str) -> Protocol:
    """The tables of protocol ``name``."""
    try:
        return get_protocols()[name]
    except KeyError:
        raise KeyError(f"unknown protocol {name!r}; known: {', '.join(sorted(get_protocols()))}") from None


def compute_global_state(protocol: Protocol, search: str, comm: str, motion: str) -> str:
    """R605: the global state of an agent whose modules are in these states."""
    for rule in protocol.projection:
        if all(want is None or want == got for want, got in ((rule.search, search), (rule.comm, comm),
                                                             (rule.motion, motion))):
            return rule.state
    raise ValueError(f"no projection for ({search}, {comm}, {motion})")


def is_records_match(patterns: tuple[RecordPattern, ...], records: list[tuple[str, str | None]]) -> bool:
    """R617: whether reported records ``(topic, kind or event)``, in order, fit a row's ``records`` cell.

    >>> p = (RecordPattern("decision"), RecordPattern("message_sent", ("select",), "?"))
    >>> is_records_match(p, [("decision", None)]), is_records_match(p, [("message_sent", "select")])
    (True, False)
    """
    rx = "".join(
        "(?:" + re.escape(p.topic) + ":" + ("(?:" + "|".join(map(re.escape, p.kinds)) + ")" if p.kinds else "[^;]*")
        + ";)" + p.count for p in patterns)
    text = "".join(f"{topic}:{kind or ''};" for topic, kind in records)
    return re.fullmatch(rx, text) is not None


def machine_to_graph(machine: Machine) -> "nx.MultiDiGraph":
    """The table as a networkx multigraph; each edge carries its row's fields."""
    import networkx as nx  # imported here: the simulator itself never needs networkx

    g = nx.MultiDiGraph(name=machine.name)
    for s in machine.states:
        g.add_node(s, initial=(s == machine.initial), final=(s in machine.final))
    for k, t in enumerate(machine.transitions):
        g.add_edge(t.source, t.target, key=k, event=t.event, guard=t.guard, action=t.action)
    return g


def machine_to_dot(machine: Machine) -> str:
    """R601: the table as a Graphviz DOT digraph (deterministic text)."""
    lines = [f'digraph "{machine.name}" {{', "  rankdir=LR;", '  node [shape=circle, fontname="Helvetica"];']
    for s in machine.states:
        shape = "doublecircle" if s in machine.final else "circle"
        extra = ", style=bold" if s == machine.initial else ""
        lines.append(f'  "{s}" [shape={shape}{extra}];')
    for t in machine.transitions:
        label = t.event + (f" [{t.guard}]" if t.guard else "") + (f" / {t.action}" if t.action else "")
        lines.append(f'  "{t.source}" -> "{t.target}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"
