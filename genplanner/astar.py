"""A* shortest paths on a 4-connected grid — the project's only path finder.

Heuristic: Manhattan distance (admissible and consistent for unit moves, so the
first time the goal is popped its path is shortest).

Deterministic tie-break, documented because the training targets depend on it:
the open list is ordered by ``(f, h, insertion counter)``: lowest f first, then
the node nearest the goal (lowest h, i.e. deepest), then the node pushed first.
Neighbours are expanded in the fixed order up, down, left, right
(:data:`genplanner.maze.NEIGHBOURS`).  A node's parent is the first one that
reached it with its final g value.

An optional per-cell ``cost`` (the price of entering a cell, every value >= 1)
turns the search into a weighted one; the Manhattan heuristic stays admissible
and consistent because no move costs less than 1.  :func:`belief_costs` builds
costs that keep every route shortest in moves and only break the ties among
the shortest ones, toward the cells a plan estimate favours.
"""
from __future__ import annotations

import heapq

import numpy as np

from .maze import Cell


def astar(blocked: np.ndarray, start: Cell, goal: Cell, cost: np.ndarray | None = None) -> list[Cell] | None:
    """Shortest 4-neighbour route from start to goal avoiding ``blocked`` cells.

    cost: None (every move costs 1) or an (H, W) array of finite values >= 1,
    the price of entering each cell; the route then has the least total cost.

    blocked: (H, W) bool array, True = impassable.  start/goal must be inside.
    Returns the route as a list of cells from start to goal inclusive (its
    length in moves is ``len(route) - 1``), or None if the goal is unreachable.
    The start and goal cells themselves are allowed even if blocked is True
    there only if they are free; a blocked start or goal gives None.
    """
    h, w = blocked.shape
    if cost is not None:
        cost = np.asarray(cost, dtype=np.float64)
        if cost.shape != (h, w):
            raise ValueError(f"cost must have the maze's shape {(h, w)}, got {cost.shape}")
        if not (np.isfinite(cost).all() and (cost >= 1).all()):
            raise ValueError("cost must be finite and >= 1 in every cell (the heuristic counts moves)")
        price = cost.ravel().tolist()
    free = (~np.asarray(blocked, dtype=bool)).ravel().tolist()
    s = start[0] * w + start[1]
    g_idx = goal[0] * w + goal[1]
    if not (free[s] and free[g_idx]):
        return None
    gr, gc = goal
    inf = 1 << 30
    gscore = [inf] * (h * w)
    parent = [-1] * (h * w)
    closed = [False] * (h * w)
    gscore[s] = 0
    h0 = abs(start[0] - gr) + abs(start[1] - gc)
    heap = [(h0, h0, 0, s)]
    counter = 1
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _, _, _, node = pop(heap)
        if closed[node]:
            continue
        if node == g_idx:
            route = []
            while node != -1:
                route.append((node // w, node % w))
                node = parent[node]
            return route[::-1]
        closed[node] = True
        r, c = divmod(node, w)
        g_node = gscore[node]
        # up, down, left, right — the fixed NEIGHBOURS order
        for nb, ok in (
            (node - w, r > 0),
            (node + w, r < h - 1),
            (node - 1, c > 0),
            (node + 1, c < w - 1),
        ):
            if not (ok and free[nb] and not closed[nb]):
                continue
            g_next = g_node + (1 if cost is None else price[nb])
            if g_next < gscore[nb]:
                gscore[nb] = g_next
                parent[nb] = node
                hn = abs(nb // w - gr) + abs(nb % w - gc)
                push(heap, (g_next + hn, hn, counter, nb))
                counter += 1
    return None


def belief_costs(belief: np.ndarray) -> np.ndarray:
    """Per-cell costs 1 + eps * (1 - p) for a plan estimate ``belief`` (H, W) in
    [-1, 1] (p = (belief + 1) / 2, clipped to [0, 1]; +1 = on the path), with
    eps = 1 / (H W + 1): a route's extra cost is below 1, so :func:`astar` with
    these costs still returns a route of the fewest moves, and among those the
    one through the cells the estimate favours most."""
    b = np.asarray(belief, dtype=np.float64)
    if b.ndim != 2:
        raise ValueError(f"belief must be (H, W), got shape {b.shape}")
    p = np.clip((np.nan_to_num(b, nan=-1.0) + 1) / 2, 0.0, 1.0)
    return 1.0 + (1.0 - p) / (b.size + 1)


def route_mask(route: list[Cell], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool mask of the cells of a route."""
    mask = np.zeros(shape, dtype=bool)
    if route:
        rows, cols = zip(*route)
        mask[list(rows), list(cols)] = True
    return mask
