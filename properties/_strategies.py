"""Hypothesis strategies for OST inputs (R1604): scenarios, coordination problems, objects.

Strategies are plural nouns with ``min_*`` / ``max_*`` arguments, checked when the strategy is
built (an impossible combination raises ``InvalidArgument`` at once), and they shrink toward
few agents, few objects and small coordinates: cell (0, 0), one agent needed, latency 1.
"""

from __future__ import annotations

from functools import lru_cache

from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from ..spec.coordination import Problem, ProblemAgent, ProblemObject
from ..spec.errors import InputError
from ..spec.scenario import LIMITS, Scenario, ScenarioObject, parse_scenario, SCENARIO_FORMAT
from ..spec.search import compute_partition_shape
from ..spec.world import Area

__all__ = ["objects", "scenarios", "coordination_problems"]


def _check_int(name: str, value, lo: int, hi: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InvalidArgument(f"{name}={value!r} must be an integer")
    if value < lo or (hi is not None and value > hi):
        raise InvalidArgument(f"{name}={value!r} must be in [{lo}, {hi if hi is not None else 'inf'}]")


def _check_range(name: str, lo: int, hi: int) -> None:
    if lo > hi:
        raise InvalidArgument(f"min_{name}={lo} is greater than max_{name}={hi}")


def _cell_from_index(index: int, width: int) -> tuple[int, int]:
    return (index % width, index // width)


def objects(*, width: int, height: int, min_agents_needed: int = 1, max_agents_needed: int = 1
            ) -> st.SearchStrategy[ScenarioObject]:
    """R1604: objects (l, d, n) inside a ``width`` x ``height`` area, l != d; the id is 0 (R301 sets it).

    >>> objects(width=1, height=1)
    Traceback (most recent call last):
    ...
    hypothesis.errors.InvalidArgument: a 1 x 1 area has no room for an object and a different destination
    """
    _check_int("width", width, 1, LIMITS["side"])
    _check_int("height", height, 1, LIMITS["side"])
    _check_int("min_agents_needed", min_agents_needed, 1)
    _check_int("max_agents_needed", max_agents_needed, 1)
    _check_range("agents_needed", min_agents_needed, max_agents_needed)
    cells = width * height
    if cells < 2:
        raise InvalidArgument(f"a {width} x {height} area has no room for an object and a different destination")

    @st.composite
    def build(draw) -> ScenarioObject:
        here = draw(st.integers(0, cells - 1))
        there = draw(st.integers(0, cells - 2))
        there += there >= here  # skip the location, so destination != location and 0 stays smallest
        need = draw(st.integers(min_agents_needed, max_agents_needed))
        return ScenarioObject(0, _cell_from_index(here, width), _cell_from_index(there, width), need)

    return build()


@lru_cache(maxsize=4096)
def _fits(agents: int, width: int, height: int) -> bool:
    try:
        compute_partition_shape(agents, width, height)
    except InputError:
        return False
    return True


def scenarios(*, min_agents: int = 1, max_agents: int = 3, min_objects: int = 0, max_objects: int = 3,
              min_width: int = 2, max_width: int = 10, min_height: int = 1, max_height: int = 6,
              max_agents_needed: int | None = None, min_latency: int = 1, max_latency: int = 1,
              sensor_range: int = 1) -> st.SearchStrategy[Scenario]:
    """R1604: valid scenarios (R202-R205) with N agents, M objects, a W x H area, base (0, 0).

    Each object needs 1..min(max_agents_needed, N) agents.  Every N in range must fit some area
    in range (R401), or the strategy refuses to be built.

    >>> scenarios(min_agents=5, max_agents=5, max_width=2, max_height=2)
    Traceback (most recent call last):
    ...
    hypothesis.errors.InvalidArgument: 5 agents cannot split any area of at most 2 x 2 into subareas (R401)
    """
    for n, v, lo in (("min_agents", min_agents, 1), ("max_agents", max_agents, 1), ("min_objects", min_objects, 0),
                     ("max_objects", max_objects, 0), ("min_width", min_width, 1), ("max_width", max_width, 1),
                     ("min_height", min_height, 1), ("max_height", max_height, 1), ("min_latency", min_latency, 1),
                     ("max_latency", max_latency, 1), ("sensor_range", sensor_range, 0)):
        _check_int(n, v, lo)
    _check_range("agents", min_agents, max_agents)
    _check_range("objects", min_objects, max_objects)
    _check_range("width", min_width, max_width)
    _check_range("height", min_height, max_height)
    _check_range("latency", min_latency, max_latency)
    if max_agents > LIMITS["agents"] or max_width > LIMITS["side"] or max_height > LIMITS["side"]:
        raise InvalidArgument("sizes exceed the scenario limits (R205)")
    if max_latency > LIMITS["latency"]:
        raise InvalidArgument(f"max_latency={max_latency} exceeds the limit {LIMITS['latency']} (R205)")
    if max_agents_needed is not None:
        _check_int("max_agents_needed", max_agents_needed, 1)
    if max_objects > 0 and max_width * max_height < 2:
        raise InvalidArgument("objects need an area of at least two cells")
    widths = range(min_width, max_width + 1)
    heights = range(min_height, max_height + 1)
    for n in range(min_agents, max_agents + 1):
        if not any(_fits(n, w, h) and (min_objects == 0 or w * h >= 2) for w in widths for h in heights):
            raise InvalidArgument(f"{n} agents cannot split any area of at most {max_width} x {max_height} "
                                  f"into subareas (R401)")

    @st.composite
    def build(draw) -> Scenario:
        n = draw(st.integers(min_agents, max_agents))
        sizes = [(w, h) for w in widths for h in heights
                 if _fits(n, w, h) and (min_objects == 0 or w * h >= 2)]
        sizes.sort(key=lambda wh: (wh[0] * wh[1], wh))  # shrink toward the smallest area
        width, height = draw(st.sampled_from(sizes))
        top = n if max_agents_needed is None else min(n, max_agents_needed)
        m_hi = max_objects if width * height >= 2 else 0
        objs = draw(st.lists(objects(width=width, height=height, max_agents_needed=top) if m_hi else st.nothing(),
                             min_size=min(min_objects, m_hi), max_size=m_hi, unique_by=lambda o: o.key))
        latency = draw(st.integers(min_latency, max_latency))
        doc = {
            "format": SCENARIO_FORMAT, "agents": n, "area": {"width": width, "height": height},
            "latency": latency, "sensor_range": sensor_range,
            "objects": [{"location": list(o.location), "destination": list(o.destination),
                         "agents_needed": o.agents_needed} for o in objs],
        }
        return parse_scenario(doc)

    return build()


def coordination_problems(*, min_agents: int = 1, max_agents: int = 4, min_objects: int = 0, max_objects: int = 5,
                          max_coordinate: int = 20, max_cost: int = 50, max_agents_needed: int | None = None
                          ) -> st.SearchStrategy[Problem]:
    """R1604: coordination problems (R701, R711): agents 0..N-1 with locations and costs, objects 0..M-1.

    >>> coordination_problems(min_agents=3, max_agents=2)
    Traceback (most recent call last):
    ...
    hypothesis.errors.InvalidArgument: min_agents=3 is greater than max_agents=2
    """
    for n, v, lo in (("min_agents", min_agents, 1), ("max_agents", max_agents, 1), ("min_objects", min_objects, 0),
                     ("max_objects", max_objects, 0), ("max_coordinate", max_coordinate, 0), ("max_cost", max_cost, 0)):
        _check_int(n, v, lo)
    _check_range("agents", min_agents, max_agents)
    _check_range("objects", min_objects, max_objects)
    if max_agents_needed is not None:
        _check_int("max_agents_needed", max_agents_needed, 1)
    if max_objects > 0 and max_coordinate < 1:
        raise InvalidArgument("objects need max_coordinate >= 1 so a destination can differ from its location")
    side = max_coordinate + 1

    @st.composite
    def build(draw) -> Problem:
        n = draw(st.integers(min_agents, max_agents))
        top = n if max_agents_needed is None else min(n, max_agents_needed)
        coord = st.tuples(st.integers(0, max_coordinate), st.integers(0, max_coordinate))
        agents = [ProblemAgent(j, draw(coord), draw(st.integers(0, max_cost))) for j in range(n)]
        raw = draw(st.lists(objects(width=side, height=side, max_agents_needed=top), min_size=min_objects,
                            max_size=max_objects, unique_by=lambda o: o.key))
        objs = [ProblemObject(i, o.location, o.destination, o.agents_needed) for i, o in enumerate(raw)]
        return Problem.build(objs, agents)

    return build()
