"""The maze: an H×W grid of walls with one start and one goal cell.

This is the one definition of a maze that training, evaluation and the service
share.  Moves are 4-neighbour (up, down, left, right).  Cells are ``(row, col)``.

The network sees a maze as a condition tensor of three binary channels, in this
order (paper §4.1): walls, start, goal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Cell = tuple[int, int]

# Fixed neighbour order (up, down, left, right); A* and BFS use it, so every
# tie-break in the project is the same one.
NEIGHBOURS: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


class MazeError(ValueError):
    """A maze that breaks a rule (bad shape, start on a wall, ...)."""

    def __init__(self, message: str, field: str = "maze"):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True, eq=False)
class Maze:
    """An immutable, validated maze.

    walls: (H, W) bool array, True = wall.
    start, goal: (row, col) of free, distinct cells inside the grid.
    """

    walls: np.ndarray
    start: Cell
    goal: Cell

    def __post_init__(self) -> None:
        walls = np.asarray(self.walls)
        if walls.ndim != 2 or walls.shape[0] < 1 or walls.shape[1] < 1:
            raise MazeError(f"walls must be a non-empty 2-D grid, got shape {walls.shape}", "walls")
        walls = walls.astype(bool, copy=True)
        walls.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        for name in ("start", "goal"):
            cell = getattr(self, name)
            try:
                r, c = (int(v) for v in cell)
            except (TypeError, ValueError):
                raise MazeError(f"{name} must be [row, col], got {cell!r}", name) from None
            if not (0 <= r < walls.shape[0] and 0 <= c < walls.shape[1]):
                raise MazeError(f"{name} {[r, c]} is outside the {walls.shape[0]}x{walls.shape[1]} grid", name)
            if walls[r, c]:
                raise MazeError(f"{name} {[r, c]} is on a wall", name)
            object.__setattr__(self, name, (r, c))
        if self.start == self.goal:
            raise MazeError(f"start and goal are the same cell {list(self.start)}", "goal")

    @property
    def shape(self) -> tuple[int, int]:
        return self.walls.shape  # type: ignore[return-value]

    def condition(self) -> np.ndarray:
        """(3, H, W) float32: walls, start, goal (paper §4.1)."""
        cond = np.zeros((3, *self.shape), dtype=np.float32)
        cond[0] = self.walls
        cond[1][self.start] = 1.0
        cond[2][self.goal] = 1.0
        return cond

    def padded(self, height: int, width: int) -> "Maze":
        """The same maze in the top-left corner of a larger grid, the rest walls."""
        h, w = self.shape
        if height < h or width < w:
            raise MazeError(f"cannot pad a {h}x{w} maze to {height}x{width}")
        walls = np.ones((height, width), dtype=bool)
        walls[:h, :w] = self.walls
        return Maze(walls, self.start, self.goal)

    @staticmethod
    def from_masks(walls: np.ndarray, start: np.ndarray, goal: np.ndarray) -> "Maze":
        """Build from three (H, W) binary masks (one start cell, one goal cell)."""
        cells = []
        for name, mask in (("start", start), ("goal", goal)):
            idx = np.argwhere(np.asarray(mask) > 0)
            if len(idx) != 1:
                raise MazeError(f"need exactly one {name} cell, found {len(idx)}", name)
            cells.append((int(idx[0][0]), int(idx[0][1])))
        return Maze(np.asarray(walls) > 0, cells[0], cells[1])
