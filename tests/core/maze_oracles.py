"""Small test helpers shared by the core tests: a brute-force BFS oracle and a
parser for hand-drawn mazes."""
from __future__ import annotations

from collections import deque

import numpy as np

from genplanner.maze import Maze


def bfs_length(blocked: np.ndarray, start, goal) -> int | None:
    """Moves of a shortest 4-neighbour route by plain breadth-first search."""
    blocked = np.asarray(blocked, dtype=bool)
    h, w = blocked.shape
    if blocked[start] or blocked[goal]:
        return None
    dist = {tuple(start): 0}
    queue = deque([tuple(start)])
    while queue:
        r, c = queue.popleft()
        if (r, c) == tuple(goal):
            return dist[(r, c)]
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= rr < h and 0 <= cc < w and not blocked[rr, cc] and (rr, cc) not in dist:
                dist[(rr, cc)] = dist[(r, c)] + 1
                queue.append((rr, cc))
    return None


def parse(picture: str) -> tuple[Maze, np.ndarray]:
    """A hand-drawn maze and predicted mask.

    Legend: ``#`` wall, ``.`` free, ``S`` start, ``G`` goal, ``*`` free cell
    predicted as path, ``X`` wall cell predicted as path.  S and G are *not*
    marked in the returned output (the metrics must add them themselves).
    Returns (maze, output) with output in {-1, 1} like a model's raw map.
    """
    rows = [line.strip() for line in picture.strip().splitlines()]
    h, w = len(rows), len(rows[0])
    assert all(len(r) == w for r in rows), "ragged picture"
    walls = np.zeros((h, w), bool)
    out = -np.ones((h, w), np.float32)
    start = goal = None
    for r, line in enumerate(rows):
        for c, ch in enumerate(line):
            if ch in "#X":
                walls[r, c] = True
            if ch in "*X":
                out[r, c] = 1.0
            if ch == "S":
                start = (r, c)
            if ch == "G":
                goal = (r, c)
    return Maze(walls, start, goal), out
