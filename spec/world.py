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
    "get_distance",
    "compute_step_toward",
    "compute_path",
]

Cell = tuple[int, int]


def sign(value: int) -> int:
    """R102: the sign of an integer, -1, 0 or 1."""
    return (value > 0) - (value < 0)


def get_distance(a: Cell, b: Cell) -> int:
    """R103: Chebyshev distance, which is exactly the number of steps from ``a`` to ``b``."""
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def compute_step_toward(position: Cell, target: Cell) -> Cell:
    """R102: one step moves each coordinate one cell toward the target (8-neighbourhood)."""
    return (position[0] + sign(target[0] - position[0]), position[1] + sign(target[1] - position[1]))


def compute_path(position: Cell, target: Cell) -> list[Cell]:
    """R102: the cells visited after each step from ``position`` to ``target`` (target last).

    >>> compute_path((0, 0), (2, 1))
    [(1, 1), (2, 1)]
    """
    out = []
    while position != target:
        position = compute_step_toward(position, target)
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
