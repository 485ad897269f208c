"""The world: an integer grid, one-cell moves, Chebyshev distance (SPEC.md chapter 1).

>>> get_distance((0, 0), (3, -2))
3
>>> compute_step_toward((0, 0), (3, -2))
(1, -1)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Cell",
    "Area",
    "Rect",
    "DEFAULT_AREA",
    "sign",
    "MOVES",
    "get_distance",
    "compute_step_toward",
    "get_position_after",
    "compute_path",
]

Cell = tuple[int, int]


def sign(value: int) -> int:
    """R102: the sign of an integer, -1, 0 or 1."""
    return (value > 0) - (value < 0)


#: R105: the movement metrics: 8 (8-connected moves, Chebyshev distance) or 4 (4-connected, Manhattan).
MOVES = (8, 4)


def get_distance(a: Cell, b: Cell, moves: int = 8) -> int:
    """R103, R106: the number of steps from ``a`` to ``b``: Chebyshev (8 moves) or Manhattan (4 moves).

    >>> get_distance((0, 0), (3, -2), moves=4)
    5
    """
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return dx + dy if moves == 4 else max(dx, dy)


def get_diameter(area: "Area", moves: int = 8) -> int:
    """R110: D, the area's diameter: the largest distance between two of its cells in the metric.

    >>> get_diameter(Area(10, 4)), get_diameter(Area(10, 4), moves=4)
    (9, 12)
    """
    return get_distance((0, 0), (area.width - 1, area.height - 1), moves)


def compute_step_toward(position: Cell, target: Cell, moves: int = 8) -> Cell:
    """R102, R107: one step toward the target: both coordinates (8 moves), or x first, then y (4 moves).

    >>> compute_step_toward((0, 0), (3, -2), moves=4)
    (1, 0)
    """
    sx, sy = sign(target[0] - position[0]), sign(target[1] - position[1])
    if moves == 4 and sx:
        sy = 0
    return (position[0] + sx, position[1] + sy)


def get_position_after(position: Cell, target: Cell, k: int, moves: int = 8) -> Cell:
    """R102, R107: the cell after ``k`` steps from ``position`` toward ``target`` (in O(1)).

    >>> get_position_after((0, 0), (5, 2), 3), get_position_after((0, 0), (5, 2), 6, moves=4)
    ((3, 2), (5, 1))
    """
    dx, dy = target[0] - position[0], target[1] - position[1]
    if moves == 4:
        kx = min(k, abs(dx))
        return (position[0] + sign(dx) * kx, position[1] + sign(dy) * min(k - kx, abs(dy)))
    return (position[0] + sign(dx) * min(k, abs(dx)), position[1] + sign(dy) * min(k, abs(dy)))


def compute_path(position: Cell, target: Cell, moves: int = 8) -> list[Cell]:
    """R102: the cells visited after each step from ``position`` to ``target`` (target last).

    >>> compute_path((0, 0), (2, 1))
    [(1, 1), (2, 1)]
    >>> compute_path((0, 0), (2, 1), moves=4)
    [(1, 0), (2, 0), (2, 1)]
    """
    out = []
    while position != target:
        position = compute_step_toward(position, target, moves)
        out.append(position)
    return out


@dataclass(frozen=True, slots=True)
class Rect:
    """An inclusive rectangle of cells ``x0..x1`` by ``y0..y1``."""

    x0: int
    y0: int
    x1: int
    y1: int

    def contains(self, cell: Cell) -> bool:
        """Whether ``cell`` lies in the rectangle."""
        return self.x0 <= cell[0] <= self.x1 and self.y0 <= cell[1] <= self.y1

    @property
    def width(self) -> int:
        return self.x1 - self.x0 + 1

    @property
    def height(self) -> int:
        return self.y1 - self.y0 + 1

    def as_list(self) -> list[int]:
        return [self.x0, self.y0, self.x1, self.y1]


@dataclass(frozen=True, slots=True)
class Area:
    """R101: the bounded area, cells ``(x, y)`` with ``0 <= x < width`` and ``0 <= y < height``."""

    width: int = 500
    height: int = 200

    def contains(self, cell: Cell) -> bool:
        """R101: whether ``cell`` is inside the area."""
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    @property
    def rect(self) -> Rect:
        return Rect(0, 0, self.width - 1, self.height - 1)

    @property
    def diameter(self) -> int:
        """The largest distance between two cells of the area."""
        return max(self.width, self.height) - 1


DEFAULT_AREA = Area(500, 200)
