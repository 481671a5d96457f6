"""Verified early stop: draw best-of-K candidates in waves, stop at the first that verifies.

Best-of-K (:mod:`genplanner.verifier`) samples all K candidates of a maze,
then keeps the best.  The verifier needs no answer key: a candidate is
*verified* when its path cells hold a start-goal route on free cells (valid)
and nothing else (single-path), both checked against the maze alone.  Most
mazes' first candidate already verifies, so drawing all K spends K - 1
candidates for nothing on most requests.

Here the K candidates are drawn in waves of :func:`wave_sizes` (1, 1, 2, 4,
..., summing to K), each candidate i exactly as best-of-K draws it (on
symmetry i mod 8 of the maze, from noise i of the K noises the seed gives),
and drawing stops after the first wave that holds a verified candidate.  The
answer is the best candidate drawn, ranked as best-of-K ranks
(:meth:`~genplanner.metrics.PlanMetrics.rank_key`); when no wave verifies,
all K were drawn and the answer is best-of-K's.  So the quality is at least
that of best-of-K wherever best-of-K's answer verifies, and the expected
cost is the expected number of candidates drawn, not K.

The service (``service.planner``, request option ``early_stop``) and the
benchmark (``bench.verified_presets --early-stop``) run the same waves.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .maze import Maze
from .metrics import PlanMetrics, evaluate_plan


def wave_sizes(samples: int) -> list[int]:
    """Candidates per wave for K = samples: 1, 1, 2, 4, 8, ... (the last cut to
    make the sum K).  Each wave after the first is as large as all before it,
    so a maze that needs every candidate takes log2(K) + 1 rounds, not K."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    sizes, drawn = [], 0
    while drawn < samples:
        size = min(max(1, drawn), samples - drawn)
        sizes.append(size)
        drawn += size
    return sizes


def verified(m: PlanMetrics) -> bool:
    """A candidate good enough to stop for: valid and one clean path."""
    return bool(m.validity and m.single_path)


@dataclass(frozen=True)
class WaveResult:
    best: int  # index of the chosen candidate
    metrics: PlanMetrics  # its metrics
    valid: int  # valid candidates among those drawn
    drawn: int  # candidates drawn (<= K)
    waves: int  # waves run


def plan_in_waves(maze: Maze, samples: int, draw: Callable[[int, int], np.ndarray],
                  shortest_length: int | None = -1) -> WaveResult:
    """Run the waves for one maze.  ``draw(i0, i1)`` samples candidates i0..i1-1
    and returns them mapped back onto the maze, (i1 - i0, H, W) raw outputs.
    shortest_length as in :func:`~genplanner.metrics.evaluate_plan` (-1: computed here)."""
    if shortest_length == -1:
        shortest_length = evaluate_plan(maze, np.zeros(maze.shape)).shortest_length
    scored: list[PlanMetrics] = []
    waves = 0
    for size in wave_sizes(samples):
        i0 = len(scored)
        scored += [evaluate_plan(maze, out, shortest_length) for out in draw(i0, i0 + size)]
        waves += 1
        if any(verified(m) for m in scored[i0:]):
            break
    best = min(range(len(scored)), key=lambda k: scored[k].rank_key())
    return WaveResult(best, scored[best], sum(m.validity for m in scored), len(scored), waves)
