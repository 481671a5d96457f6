"""Plan-quality metrics (paper §5.2) — the one implementation, used by the
evaluation CLI and by the service.

A predicted path mask P is the set of cells whose raw model output is > 0, as in
the paper, plus the start and goal cells (they are always counted in P).
Connectivity is 4-neighbour.

- validity: start and goal are connected through cells of P that are not walls.
- branch_rate: fraction of cells of P with >= 3 neighbours in P.
- single_path: validity, no cell of P is a wall, branch_rate == 0, P is one
  connected component, and it has exactly two endpoints (cells with exactly one
  neighbour in P), which are the start and the goal.
- length_ratio: moves of the shortest start->goal route inside P (walls
  excluded) divided by moves of the A* path; None unless valid.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .astar import astar
from .maze import Cell, Maze


@dataclass(frozen=True)
class PlanMetrics:
    validity: bool
    single_path: bool
    branch_rate: float
    length_ratio: float | None
    route: list[Cell] | None  # executable start->goal route inside P, or None
    path_length: int | None  # moves of ``route``
    shortest_length: int | None  # moves of the A* path; None if unsolvable

    def rank_key(self) -> tuple:
        """Sort key for best-of-K selection: valid, then single-path, then shortest."""
        return (not self.validity, not self.single_path,
                self.path_length if self.path_length is not None else 1 << 30)


def path_cells(maze: Maze, output: np.ndarray) -> np.ndarray:
    """(H, W) bool mask P: output > 0, plus start and goal."""
    p = np.asarray(output, dtype=np.float32).reshape(maze.shape) > 0
    p[maze.start] = True
    p[maze.goal] = True
    return p


def neighbour_counts(p: np.ndarray) -> np.ndarray:
    """(H, W) int array: for each cell, how many of its 4 neighbours are in p."""
    q = np.pad(p.astype(np.int8), 1)
    return q[:-2, 1:-1] + q[2:, 1:-1] + q[1:-1, :-2] + q[1:-1, 2:]


def count_components(p: np.ndarray) -> int:
    """Number of 4-connected components of the True cells of p."""
    seen = np.zeros_like(p, dtype=bool)
    h, w = p.shape
    n = 0
    for r0, c0 in zip(*np.nonzero(p)):
        if seen[r0, c0]:
            continue
        n += 1
        seen[r0, c0] = True
        queue = deque([(r0, c0)])
        while queue:
            r, c = queue.popleft()
            for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if 0 <= rr < h and 0 <= cc < w and p[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    queue.append((rr, cc))
    return n


def evaluate_plan(maze: Maze, output: np.ndarray, shortest_length: int | None = -1) -> PlanMetrics:
    """Score one predicted path map against a maze.

    output: (H, W) raw model output (thresholded at 0) or a 0/1 mask.
    shortest_length: moves of the A* path if already known (datasets store it);
    -1 (default) means compute it here; None means the maze is unsolvable.
    """
    p = path_cells(maze, output)
    if shortest_length == -1:
        ref = astar(maze.walls, maze.start, maze.goal)
        shortest_length = None if ref is None else len(ref) - 1
    nb = neighbour_counts(p) * p
    n_cells = int(p.sum())
    branch_rate = float((nb >= 3).sum()) / n_cells
    route = astar(maze.walls | ~p, maze.start, maze.goal)
    validity = route is not None
    path_length = None if route is None else len(route) - 1
    length_ratio = None
    if validity and shortest_length:
        length_ratio = path_length / shortest_length
    single_path = False
    if validity and branch_rate == 0.0 and not (p & maze.walls).any():
        endpoints = np.argwhere(nb == 1)
        ends = {tuple(int(v) for v in e) for e in endpoints}
        single_path = (len(endpoints) == 2 and ends == {maze.start, maze.goal}
                       and count_components(p) == 1)
    return PlanMetrics(validity, single_path, branch_rate, length_ratio,
                       route, path_length, shortest_length)


def summarize(results: list[PlanMetrics]) -> dict[str, float | None]:
    """Table row (paper's units): validity %, single-path %, mean length ratio
    over valid plans, mean branch-rate %."""
    n = len(results)
    if n == 0:
        return {"n": 0, "validity": None, "single_path": None, "length_ratio": None, "branch_rate": None}
    ratios = [m.length_ratio for m in results if m.length_ratio is not None]
    return {
        "n": n,
        "validity": 100.0 * sum(m.validity for m in results) / n,
        "single_path": 100.0 * sum(m.single_path for m in results) / n,
        "length_ratio": float(np.mean(ratios)) if ratios else None,
        "branch_rate": 100.0 * float(np.mean([m.branch_rate for m in results])),
    }
