"""Verified best-of-K: score K sampled candidates for one maze and keep the best.

The ranking is (valid first, then single-path, then shortest executable route),
:meth:`genplanner.metrics.PlanMetrics.rank_key`.  The evaluation CLI and the
service both select through this function.  Both sample candidate i on
symmetry i mod 8 of the maze and map it back before it gets here
(:func:`genplanner.symmetry.to_candidates`, :func:`~genplanner.symmetry.from_candidates`).
"""
from __future__ import annotations

import numpy as np

from .maze import Maze
from .metrics import PlanMetrics, evaluate_plan


def best_of(maze: Maze, outputs: np.ndarray, shortest_length: int | None = -1) -> tuple[int, PlanMetrics, int]:
    """outputs: (K, H, W) raw candidates.  Returns (index of the best,
    its metrics, number of valid candidates).  shortest_length as in
    :func:`~genplanner.metrics.evaluate_plan` (-1: compute it once here)."""
    if shortest_length == -1:
        shortest_length = evaluate_plan(maze, np.zeros(maze.shape)).shortest_length
    scored = [evaluate_plan(maze, out, shortest_length) for out in outputs]
    best = min(range(len(scored)), key=lambda k: scored[k].rank_key())
    return best, scored[best], sum(m.validity for m in scored)
