"""Scenarios: the ``ostlab-scenario/1`` JSON format, object identity, the generator (chapters 2-3).

>>> s = generate_scenario(agents=3, objects=4, seed=1, nmax=3, area=Area(20, 10))
>>> [o.id for o in s.objects]
[0, 1, 2, 3]
>>> parse_scenario(scenario_to_json(s)) == s
True
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Callable

from .errors import InputError
from .jsontext import get_json_text, parse_json_text
from .search import DEFAULT_SENSOR_RANGE, SWEEPS, compute_partition_shape, compute_subareas, compute_sweep_path
from .validate import check_cell, check_int, check_list, check_object
from .world import DEFAULT_AREA, MOVES, Area, Cell, Rect

__all__ = [
    "SCENARIO_FORMAT",
    "LIMITS",
    "ObjectKey",
    "ScenarioObject",
    "Scenario",
    "get_object_key",
    "compute_object_ids",
    "parse_scenario",
    "load_scenario",
    "scenario_to_json",
    "dump_scenario",
    "generate_scenario",
    "compute_distinct_object_count",
    "get_default_scenario",
]

#: R220: the n_i distributions of the generator.
NDISTS = ("uniform", "low", "high")

#: R201: the format tag this ostlab reads and writes.
SCENARIO_FORMAT = "ostlab-scenario/1"

#: R205: hard limits on input sizes, so no input can make the reference allocate without bound.
LIMITS = {"side": 100_000, "agents": 10_000, "objects": 100_000, "latency": 1_000, "sensor_range": 100_000,
          "seed": 2**63 - 1}

#: R301: an object's identity is its attribute tuple (lx, ly, dx, dy, n).
ObjectKey = tuple[int, int, int, int, int]


def get_object_key(location: Cell, destination: Cell, agents_needed: int) -> ObjectKey:
    """R301: the attribute tuple that identifies an object and orders object ids."""
    return (location[0], location[1], destination[0], destination[1], agents_needed)


@dataclass(frozen=True, slots=True)
class ScenarioObject:
    """R202: object i = (l_i, d_i, n_i) with its id (R301)."""

    id: int
    location: Cell
    destination: Cell
    agents_needed: int

    @property
    def key(self) -> ObjectKey:
        return get_object_key(self.location, self.destination, self.agents_needed)


@dataclass(frozen=True)
class Scenario:
    """R202: everything a run needs besides the protocol and its options."""

    agents: int
    objects: tuple[ScenarioObject, ...]
    area: Area = DEFAULT_AREA
    base: Cell = (0, 0)
    sensor_range: int = DEFAULT_SENSOR_RANGE
    latency: int = 1
    partition: tuple[int, int] | None = None
    seed: int | None = None
    nmax: int | None = None
    moves: int = 8  # R105: 8- or 4-connected moves
    start: str = "base"  # R221: every agent starts at the base, or in its subarea
    sweep: str = "long"  # R222: the sweep pattern
    _cache: dict = field(default_factory=dict, compare=False, repr=False, hash=False)

    @property
    def partition_shape(self) -> tuple[int, int]:
        """R401: the explicit partition, or the one closest to square."""
        return self.partition or compute_partition_shape(self.agents, self.area.width, self.area.height)

    def get_derived(self, key: Any, compute: Callable[[], Any]) -> Any:
        """A value that depends on this (frozen) scenario alone, computed once; callers must not mutate it."""
        try:
            return self._cache[key]
        except KeyError:
            value = self._cache[key] = compute()
            return value

    @property
    def subareas(self) -> list[Rect]:
        """R402: subarea j belongs to agent j."""
        return self.get_derived("subareas", lambda: compute_subareas(self.area, *self.partition_shape))

    @property
    def object_owners(self) -> list[int]:
        """R402: the agent whose subarea holds each object (in ``objects`` order), found by bisection."""
        return self.get_derived("owners", lambda: get_owners(self.subareas, self.partition_shape[0],
                                                             [o.location for o in self.objects]))

    @property
    def sweep_paths(self) -> list[list[Cell]]:
        """R403: agent j's waypoints."""
        return self.get_derived("paths", lambda: [compute_sweep_path(r, self.sensor_range, self.sweep)
                                                  for r in self.subareas])

    def get_start(self, agent: int) -> Cell:
        """R221: agent j's cell at step 0: the base, or (``start: "subarea"``) its sweep's first waypoint."""
        if self.start == "subarea":
            path = self.sweep_paths[agent]
            if path:
                return path[0]
        return self.base


def get_owners(subareas: list[Rect], cols: int, cells: list[Cell]) -> list[int]:
    """R402: for each cell, the first subarea (in agent order) that contains it.

    The subareas are R402's grid (row-major, ``cols`` columns), so a cell's column and row are found
    by bisecting the column and row starts; a cell outside every subarea raises ``InputError``.
    """
    from bisect import bisect_right

    xs = [r.x0 for r in subareas[:cols]]
    ys = [r.y0 for r in subareas[::cols]]
    out = []
    for cell in cells:
        j = (bisect_right(ys, cell[1]) - 1) * cols + bisect_right(xs, cell[0]) - 1
        if not (0 <= j < len(subareas) and subareas[j].contains(cell)):
            j = next((k for k, r in enumerate(subareas) if r.contains(cell)), None)
            if j is None:
                raise InputError(f"cell {list(cell)} lies in no subarea (R402)", field="objects")
        out.append(j)
    return out


def compute_object_ids(keys: list[ObjectKey]) -> list[int]:
    """R301: object ids are the ranks of the attribute tuples in ascending order."""
    order = sorted(range(len(keys)), key=lambda i: keys[i])
    ids = [0] * len(keys)
    for rank, i in enumerate(order):
        ids[i] = rank
    return ids


def parse_scenario(data: Any, source: str | None = None) -> Scenario:
    """R202-R205: validate a decoded ``ostlab-scenario/1`` document and build the scenario."""
    try:
        return _parse(data)
    except InputError as err:
        raise err.with_source(source) if source else err


def _parse(data: Any) -> Scenario:
    root = check_object(
        data,
        (),
        ("format", "agents", "objects"),
        ("area", "base", "sensor_range", "latency", "partition", "seed", "nmax", "moves", "start", "sweep"),
    )
    fmt = root["format"]
    if fmt != SCENARIO_FORMAT:
        if isinstance(fmt, str) and fmt.startswith("ostlab-scenario/"):
            raise InputError(f"unknown format version {fmt!r}; this ostlab reads {SCENARIO_FORMAT}", field="format")
        raise InputError(f"must be {SCENARIO_FORMAT!r}, got {get_json_text(fmt)}", field="format")
    area = DEFAULT_AREA
    if "area" in root:
        a = check_object(root["area"], ("area",), ("width", "height"))
        area = Area(
            check_int(a["width"], ("area", "width"), minimum=1, maximum=LIMITS["side"]),
            check_int(a["height"], ("area", "height"), minimum=1, maximum=LIMITS["side"]),
        )
    n = check_int(root["agents"], ("agents",), minimum=1, maximum=LIMITS["agents"])
    base = check_cell(root.get("base", [0, 0]), ("base",), width=area.width, height=area.height)
    r = check_int(root.get("sensor_range", DEFAULT_SENSOR_RANGE), ("sensor_range",), minimum=0,
                  maximum=LIMITS["sensor_range"])
    latency = check_int(root.get("latency", 1), ("latency",), minimum=1, maximum=LIMITS["latency"])
    partition = None
    if root.get("partition") is not None:
        p = check_object(root["partition"], ("partition",), ("cols", "rows"))
        cols = check_int(p["cols"], ("partition", "cols"), minimum=1, maximum=area.width)
        rows = check_int(p["rows"], ("partition", "rows"), minimum=1, maximum=area.height)
        if cols * rows != n:
            raise InputError(f"cols x rows = {cols * rows} must equal the number of agents ({n})", field="partition")
        partition = (cols, rows)
    else:
        try:
            compute_partition_shape(n, area.width, area.height)
        except InputError as err:
            raise InputError(err.reason, field="agents") from None
    moves = root.get("moves", 8)
    if type(moves) is not int or moves not in MOVES:
        raise InputError(f"must be 8 or 4, got {get_json_text(moves)}", field="moves")
    start = root.get("start", "base")
    if start not in ("base", "subarea"):
        raise InputError(f"must be 'base' or 'subarea', got {get_json_text(start)}", field="start")
    sweep = root.get("sweep", "long")
    if sweep not in SWEEPS:
        raise InputError(f"must be 'long' or 'short', got {get_json_text(sweep)}", field="sweep")
    seed = root.get("seed")
    if seed is not None:
        check_int(seed, ("seed",), minimum=0, maximum=LIMITS["seed"])
    nmax = root.get("nmax")
    if nmax is not None:
        check_int(nmax, ("nmax",), minimum=1, maximum=LIMITS["seed"])
    raw = check_list(root["objects"], ("objects",), max_length=LIMITS["objects"])
    keys: list[ObjectKey] = []
    first_at: dict[ObjectKey, int] = {}
    for i, obj in enumerate(raw):
        path = ("objects", i)
        o = check_object(obj, path, ("location", "destination", "agents_needed"))
        loc = check_cell(o["location"], path + ("location",), width=area.width, height=area.height)
        dst = check_cell(o["destination"], path + ("destination",), width=area.width, height=area.height)
        need = check_int(o["agents_needed"], path + ("agents_needed",), minimum=1)
        if need > n:
            raise InputError(
                f"needs {need} agents but the scenario has only {n}; the task cannot be completed (R204)",
                field=f"objects[{i}].agents_needed",
            )
        if loc == dst:
            raise InputError("location equals destination; an object must be moved (R203)", field=f"objects[{i}]")
        key = get_object_key(loc, dst, need)
        if key in first_at:
            raise InputError(f"duplicates objects[{first_at[key]}] (same attributes, R301)", field=f"objects[{i}]")
        first_at[key] = i
        keys.append(key)
    ids = compute_object_ids(keys)
    objects = sorted(
        (ScenarioObject(ids[i], (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys)), key=lambda o: o.id
    )
    return Scenario(
        agents=n, objects=tuple(objects), area=area, base=base, sensor_range=r, latency=latency,
        partition=partition, seed=seed, nmax=nmax, moves=moves, start=start, sweep=sweep,
    )


def load_json(path: str | FsPath) -> Any:
    """R020, R027-R028: read a regular JSON file strictly and bounded; any failure is a one-line :class:`InputError`."""
    from .reading import MAX_DOCUMENT_BYTES, read_input_file

    name = str(path)
    return parse_json_text(read_input_file(path, MAX_DOCUMENT_BYTES, name, "a JSON document"), source=name)


def load_scenario(path: str | FsPath) -> Scenario:
    """R202: read and validate a scenario file."""
    return parse_scenario(load_json(path), source=str(path))


def scenario_to_json(s: Scenario) -> dict:
    """R202: the canonical JSON form (objects in id order; defaults written out)."""
    out: dict[str, Any] = {
        "format": SCENARIO_FORMAT,
        "area": {"width": s.area.width, "height": s.area.height},
        "agents": s.agents,
        "base": list(s.base),
        "sensor_range": s.sensor_range,
        "latency": s.latency,
    }
    if s.partition is not None:
        out["partition"] = {"cols": s.partition[0], "rows": s.partition[1]}
    if s.seed is not None:
        out["seed"] = s.seed
    if s.nmax is not None:
        out["nmax"] = s.nmax
    # R223: the world options are written only when not at their defaults (older texts keep their bytes)
    if s.moves != 8:
        out["moves"] = s.moves
    if s.start != "base":
        out["start"] = s.start
    if s.sweep != "long":
        out["sweep"] = s.sweep
    out["objects"] = [
        {"location": list(o.location), "destination": list(o.destination), "agents_needed": o.agents_needed}
        for o in s.objects
    ]
    return out


def dump_scenario(s: Scenario) -> str:
    """The canonical text of a scenario: sorted keys, one object per line, trailing newline."""
    data = scenario_to_json(s)
    objects = data.pop("objects")
    head = json.dumps(data, indent=2, sort_keys=True)[:-2]  # drop the closing brace
    body = ",\n".join("    " + json.dumps(o, sort_keys=True) for o in objects)
    return head + ',\n  "objects": [' + ("\n" + body + "\n  ]" if objects else "]") + "\n}\n"


def compute_distinct_object_count(area: Area, top: int) -> int:
    """R208: how many distinct objects (R301) an area holds: C (C - 1) ``top`` for C cells, n_i in 1..top.

    >>> compute_distinct_object_count(Area(1, 2), 1)
    2
    """
    cells = area.width * area.height
    return cells * (cells - 1) * top


def generate_scenario(
    agents: int,
    objects: int,
    seed: int,
    nmax: int = 10,
    area: Area = DEFAULT_AREA,
    base: Cell = (0, 0),
    sensor_range: int = DEFAULT_SENSOR_RANGE,
    latency: int = 1,
    ndist: str = "uniform",
    moves: int = 8,
    start: str = "base",
    sweep: str = "long",
) -> Scenario:
    """R206: the paper's generator (section 5), from ``numpy.random.Generator(PCG64(seed))``.

    Object k draws, in this order, ``lx, ly`` uniform in the area, ``dx, dy`` uniform in the
    area and ``n`` uniform in ``1..min(nmax, N)``, one ``integers`` call each; a draw whose
    location equals its destination or whose attributes repeat an earlier object is discarded
    and drawn again.  ``ndist`` (R220) changes only the ``n`` draw: ``"low"`` takes the smaller of
    two such draws, ``"high"`` the larger (two calls, in that order).
    """
    if ndist not in NDISTS:
        raise InputError(f"must be one of {', '.join(NDISTS)}, got {get_json_text(ndist)}", field="ndist")
    check_int(agents, ("agents",), minimum=1, maximum=LIMITS["agents"])
    check_int(objects, ("objects",), minimum=0, maximum=LIMITS["objects"])
    check_int(seed, ("seed",), minimum=0, maximum=LIMITS["seed"])
    check_int(nmax, ("nmax",), minimum=1, maximum=LIMITS["seed"])
    compute_partition_shape(agents, area.width, area.height)
    if area.width * area.height < 2 and objects > 0:
        raise InputError("the area needs at least two cells to hold an object and its destination", field="area")
    import numpy as np  # R1950: loaded by the generator only, not by reading a scenario
    top = min(nmax, agents)
    distinct = compute_distinct_object_count(area, top)
    if objects > distinct:  # R208: the draw below could never end
        raise InputError(f"asks for {objects} objects but a {area.width} x {area.height} area with n_i in "
                         f"1..{top} holds only {distinct} distinct objects (R208)", field="objects")
    rng = np.random.Generator(np.random.PCG64(seed))
    seen: set[ObjectKey] = set()
    keys: list[ObjectKey] = []
    while len(keys) < objects:
        lx = int(rng.integers(0, area.width))
        ly = int(rng.integers(0, area.height))
        dx = int(rng.integers(0, area.width))
        dy = int(rng.integers(0, area.height))
        n = int(rng.integers(1, top + 1))
        if ndist != "uniform":
            n2 = int(rng.integers(1, top + 1))
            n = min(n, n2) if ndist == "low" else max(n, n2)
        key = (lx, ly, dx, dy, n)
        if (lx, ly) == (dx, dy) or key in seen:
            continue
        seen.add(key)
        keys.append(key)
    keys.sort()
    objs = tuple(ScenarioObject(i, (k[0], k[1]), (k[2], k[3]), k[4]) for i, k in enumerate(keys))
    return Scenario(agents=agents, objects=objs, area=area, base=base, sensor_range=sensor_range,
                    latency=latency, seed=seed, nmax=nmax, moves=moves, start=start, sweep=sweep)


def get_default_scenario() -> Scenario:
    """R207: the built-in default: the paper's 500 x 200 map, N = 10, M = 20, nmax = 10, seed 0."""
    return generate_scenario(agents=10, objects=20, seed=0, nmax=10)
