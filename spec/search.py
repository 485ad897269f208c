"""Search: partition into subareas, boustrophedon sweep, sensing (SPEC.md chapter 4).

>>> compute_partition_shape(10, 500, 200)
(5, 2)
>>> compute_subareas(Area(500, 200), 5, 2)[6]
Rect(x0=100, y0=100, x1=199, y1=199)
>>> compute_sweep_path(Rect(0, 0, 9, 5), 1)
[(1, 1), (8, 1), (8, 4), (1, 4)]
"""

from __future__ import annotations

from fractions import Fraction

from .errors import InputError
from .world import Area, Cell, Rect, get_distance

__all__ = [
    "DEFAULT_SENSOR_RANGE",
    "compute_partition_shape",
    "compute_subareas",
    "compute_sweep_path",
    "get_path_length",
    "get_sweep_waypoint_count",
    "get_owner",
    "is_sensed",
]

#: R404: an agent senses the cells it could step into next (its 8-neighbourhood): r = 1.
DEFAULT_SENSOR_RANGE = 1


def _cell_elongation(n_cols: int, n_rows: int, width: int, height: int) -> Fraction:
    """How far a subarea of the grid ``n_cols x n_rows`` is from square (1 is square)."""
    a = Fraction(width * n_rows, height * n_cols)  # cell width / cell height
    return max(a, 1 / a)


def compute_partition_shape(n_agents: int, width: int, height: int) -> tuple[int, int]:
    """R401: the grid ``(cols, rows)``, ``cols * rows = N``, whose cells are closest to square.

    Closeness is the exact ratio max(w/h, h/w) of a cell; a tie goes to fewer columns.
    Only grids that give every subarea at least one cell are eligible.
    """
    if n_agents < 1:
        raise InputError("must be at least 1", field="agents")
    best = None
    for cols in range(1, n_agents + 1):
        if n_agents % cols:
            continue
        rows = n_agents // cols
        if cols > width or rows > height:
            continue
        key = (_cell_elongation(cols, rows, width, height), cols)
        if best is None or key < best[0]:
            best = (key, (cols, rows))
    if best is None:
        raise InputError(
            f"{n_agents} agents cannot split a {width} x {height} area into non-empty subareas",
            field="agents",
        )
    return best[1]


def compute_subareas(area: Area, cols: int, rows: int) -> list[Rect]:
    """R402: subarea j is column ``j % cols``, row ``j // cols`` (row-major, row 0 at y = 0).

    Column c spans ``x`` from ``c*W // cols`` to ``(c+1)*W // cols - 1``; rows likewise in ``y``.
    """
    out = []
    for row in range(rows):
        y0, y1 = row * area.height // rows, (row + 1) * area.height // rows - 1
        for col in range(cols):
            x0, x1 = col * area.width // cols, (col + 1) * area.width // cols - 1
            out.append(Rect(x0, y0, x1, y1))
    return out


def _lane_centres(lo: int, hi: int, r: int) -> list[int]:
    """R403: lane centres ``lo + r, lo + r + (2r+1), ...`` clipped to ``hi``, until ``hi`` is covered."""
    out = []
    c = lo + r
    while True:
        out.append(min(c, hi))
        if c + r >= hi:
            return out
        c += 2 * r + 1


#: R222: the sweep patterns: lanes along the subarea's longer side (R403) or along its shorter side.
SWEEPS = ("long", "short")


def compute_sweep_path(rect: Rect, sensor_range: int, sweep: str = "long") -> list[Cell]:
    """R403, R222: the boustrophedon waypoints that put every cell of ``rect`` within sensor range.

    Lanes run along the longer side of the subarea (along x on a tie); with ``sweep="short"`` along
    the shorter side (along y on a tie). The first lane is the one at the low coordinate and is swept
    toward the high coordinate; lanes alternate direction.

    >>> compute_sweep_path(Rect(0, 0, 9, 5), 1, sweep="short")
    [(1, 1), (1, 4), (4, 4), (4, 1), (7, 1), (7, 4), (9, 4), (9, 1)]
    """
    r = sensor_range
    along_x = rect.width >= rect.height
    if sweep == "short":
        along_x = not along_x
    if along_x:
        a_lo, a_hi, b_lo, b_hi = rect.x0, rect.x1, rect.y0, rect.y1
    else:
        a_lo, a_hi, b_lo, b_hi = rect.y0, rect.y1, rect.x0, rect.x1
    start = min(a_lo + r, a_hi)
    end = max(a_hi - r, start)
    path: list[Cell] = []
    for k, b in enumerate(_lane_centres(b_lo, b_hi, r)):
        ends = (start, end) if k % 2 == 0 else (end, start)
        for a in ends:
            cell = (a, b) if along_x else (b, a)
            if not path or path[-1] != cell:
                path.append(cell)
    return path


def get_sweep_waypoint_count(rect: Rect, sensor_range: int, sweep: str = "long") -> int:
    """R403, R222: how many waypoints :func:`compute_sweep_path` gives ``rect``, in O(1): two a lane
    (one when the lane's two ends are one cell), the lanes ``lo + r + k (2r + 1)`` until ``hi`` is covered.

    >>> get_sweep_waypoint_count(Rect(0, 0, 9, 5), 1), get_sweep_waypoint_count(Rect(0, 0, 9, 5), 1, "short")
    (4, 8)
    """
    r = sensor_range
    along_x = rect.width >= rect.height
    if sweep == "short":
        along_x = not along_x
    a_lo, a_hi, b_lo, b_hi = ((rect.x0, rect.x1, rect.y0, rect.y1) if along_x
                              else (rect.y0, rect.y1, rect.x0, rect.x1))
    start = min(a_lo + r, a_hi)
    end = max(a_hi - r, start)
    lanes = 1 + max(0, -(-(b_hi - b_lo - 2 * r) // (2 * r + 1)))  # the first k with lo + r + k(2r+1) + r >= hi
    return lanes * (1 if start == end else 2)


def get_path_length(start: Cell, path: list[Cell], moves: int = 8) -> int:
    """The number of steps to visit ``path`` in order from ``start`` (R102, R103, R106)."""
    total, pos = 0, start
    for cell in path:
        total += get_distance(pos, cell, moves)
        pos = cell
    return total


def get_owner(cell: Cell, area: Area, cols: int, rows: int) -> int:
    """R402: the index of the subarea (and so of the agent) that contains ``cell``."""
    col = next(c for c in range(cols) if cell[0] <= (c + 1) * area.width // cols - 1)
    row = next(r for r in range(rows) if cell[1] <= (r + 1) * area.height // rows - 1)
    return row * cols + col


def is_sensed(position: Cell, location: Cell, sensor_range: int) -> bool:
    """R404: an object is sensed when it is within Chebyshev distance r of the agent."""
    return get_distance(position, location) <= sensor_range
