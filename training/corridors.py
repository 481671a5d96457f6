"""Corridor mazes for the generalisation report: a depth-first-search
("recursive backtracker") maze on a (n x n) cell grid drawn as a
(2n+1) x (2n+1) wall grid, padded with walls to the model size.  Unlike the
training distribution these have one route between any two cells, long
corridors and many dead ends."""
from __future__ import annotations

import numpy as np

from genplanner.astar import astar, route_mask
from genplanner.families import dfs_maze  # noqa: F401  (the report's mazes, drawn as before)


def corridor_split(size: int, n: int, seed: int = 0, min_length: int = 20) -> dict[str, np.ndarray]:
    """n corridor mazes as a dataset split (same arrays as training.data)."""
    rng = np.random.default_rng(seed)
    cells = (size - 1) // 2
    longest = 2 * cells * cells - 2  # moves of a route through every open cell of the maze
    if cells < 1 or longest < min_length:
        raise ValueError(f"no {size}x{size} corridor maze has a route of {min_length} moves "
                         f"(at most {max(longest, 0)}); use a larger size or a smaller min_length")
    tries = 0
    out = {k: np.zeros((n, size, size), np.uint8) for k in ("walls", "start", "goal", "path")}
    lengths = np.zeros(n, np.int32)
    got = 0
    while got < n:
        tries += 1
        if tries > 1000 * n:
            raise RuntimeError(f"{tries - 1} draws gave only {got} of {n} corridor mazes with a route of "
                               f"{min_length}+ moves at {size}x{size}")
        walls = np.ones((size, size), dtype=bool)
        inner = dfs_maze(cells, rng)
        walls[: inner.shape[0], : inner.shape[1]] = inner
        free = np.flatnonzero(~walls)
        s, g = rng.choice(free, size=2, replace=False)
        start, goal = divmod(int(s), size), divmod(int(g), size)
        route = astar(walls, start, goal)
        if route is None or len(route) - 1 < min_length:
            continue
        out["walls"][got], out["path"][got] = walls, route_mask(route, walls.shape)
        out["start"][got][start] = 1
        out["goal"][got][goal] = 1
        lengths[got] = len(route) - 1
        got += 1
    out["length"] = lengths
    return out
