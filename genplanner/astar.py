"""A* shortest paths on a 4-connected grid — the project's only path finder.

Heuristic: Manhattan distance (admissible and consistent for unit moves, so the
first time the goal is popped its path is shortest).

Deterministic tie-break, documented because the training targets depend on it:
the open list is ordered by ``(f, h, insertion counter)``: lowest f first, then
the node nearest the goal (lowest h, i.e. deepest), then the node pushed first.
Neighbours are expanded in the fixed order up, down, left, right
(:data:`genplanner.maze.NEIGHBOURS`).  A node's parent is the first one that
reached it with its final g value.
"""
from __future__ import annotations

import heapq

import numpy as np

from .maze import Cell


def astar(blocked: np.ndarray, start: Cell, goal: Cell) -> list[Cell] | None:
    """Shortest 4-neighbour route from start to goal avoiding ``blocked`` cells.

    blocked: (H, W) bool array, True = impassable.  start/goal must be inside.
    Returns the route as a list of cells from start to goal inclusive (its
    length in moves is ``len(route) - 1``), or None if the goal is unreachable.
    The start and goal cells themselves are allowed even if blocked is True
    there only if they are free; a blocked start or goal gives None.
    """
    h, w = blocked.shape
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
        g_next = gscore[node] + 1
        # up, down, left, right — the fixed NEIGHBOURS order
        for nb, ok in (
            (node - w, r > 0),
            (node + w, r < h - 1),
            (node - 1, c > 0),
            (node + 1, c < w - 1),
        ):
            if ok and free[nb] and not closed[nb] and g_next < gscore[nb]:
                gscore[nb] = g_next
                parent[nb] = node
                hn = abs(nb // w - gr) + abs(nb % w - gc)
                push(heap, (g_next + hn, hn, counter, nb))
                counter += 1
    return None


def route_mask(route: list[Cell], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool mask of the cells of a route."""
    mask = np.zeros(shape, dtype=bool)
    if route:
        rows, cols = zip(*route)
        mask[list(rows), list(cols)] = True
    return mask
