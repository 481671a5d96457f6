"""Dihedral augmentation of training batches (the symmetries:
:mod:`genplanner.symmetry`), and relabelling of its targets.

The 8 symmetries of the square map a Table-1 maze to another maze the
generator could have drawn.  Its transformed path is still a shortest route,
but not always *the* route A* returns for the transformed maze: the A*
tie-break (:mod:`genplanner.astar`: neighbours up, down, left, right) is not
symmetric, so about half of the transformed targets (measured: 47 % at 16×16,
57 % at 48×48, 700 transforms each) follow another tie-break than every
untransformed one and than the eval split.  :func:`canonical_paths` recomputes
the targets with the one A* instead, so augmented training sees one consistent
label per maze.
"""
from __future__ import annotations

import numpy as np
import torch

from genplanner.astar import astar, belief_costs, route_mask
from genplanner.maze import Maze


def canonical_paths(cond: torch.Tensor, belief: torch.Tensor | None = None) -> torch.Tensor:
    """(B, 1, H, W) path maps in {-1, 1}: the A* route of each maze of cond
    ((B, 3+, H, W) walls, start, goal channels first).  With ``belief``
    ((B, 1, H, W) plan estimates), among the shortest routes the one that
    agrees best with it (``genplanner.astar.belief_costs``; training.onpolicy).
    Raises MazeError (a
    ValueError) for a row that is not a maze (:meth:`Maze.from_masks`),
    ValueError for one with no route."""
    c = cond[:, :3].detach().cpu().numpy() > 0.5
    bel = None if belief is None else belief.detach().float().cpu().numpy()[:, 0]
    out = np.empty((c.shape[0], 1) + c.shape[2:], dtype=np.float32)
    for i, (walls, start, goal) in enumerate(c):
        maze = Maze.from_masks(walls, start, goal)
        route = astar(maze.walls, maze.start, maze.goal, None if bel is None else belief_costs(bel[i]))
        if route is None:
            raise ValueError(f"row {i}: the maze has no start-goal route")
        out[i, 0] = route_mask(route, maze.shape)
    return torch.from_numpy(out * 2 - 1).to(cond.device)
