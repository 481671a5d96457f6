"""Datasets of the maze families (:mod:`genplanner.families`) for training a
planner of every maze, and their held-out eval splits.

A training maze is drawn as: a family from :data:`MIX` (weighted), a shape
H x W up to the canvas size (a third square at full size, a third square of a
smaller side, a third of any two sides), walls from the family's generator,
start and goal from its free cells with a route of at least
:func:`route_floor` moves.  It is placed in the top-left corner of the
size x size canvas, the rest walls (how the service pads a smaller maze), so
the arrays have the layout of :func:`training.data.generate_split`; ``height``
and ``width`` say the maze's own shape and ``family`` its family's index in
:data:`genplanner.families.FAMILIES` (-1: a Table-1 maze of a mixture with a ``+table1`` term).

Reproducible like Table 1's data: chunk k of a split is seeded by
``SeedSequence([seed, split_id, k, 65])``, so the bytes do not depend on the
number of workers.
"""
from __future__ import annotations

import re

import numpy as np

from genplanner.astar import route_mask
from genplanner.families import FAMILIES, LATTICE, sample_maze_route

# The training mixture: corridor-like families (the hardest, measured at 2-36 %
# validity before they were trained on) weigh more than the open ones.
MIX: dict[str, float] = {
    "random": 3.0, "open": 1.0, "dfs": 2.0, "kruskal": 1.5, "prim": 1.5, "wilson": 1.5,
    "braid": 1.5, "percolation": 2.0, "rooms": 2.0, "caves": 1.0, "blocks": 1.0,
}
# Table 1's own mazes (random fields of density 0.3 at the full canvas, Table 1's
# route floor) as a member of a mixture, so a net trained on it keeps them.
TABLE1_MEMBER = "table1"
MIX_TAG = "mix"  # DataConfig.family of a mixture; a family's own name gives that family alone
EXTRA_UNIT = sum(MIX.values()) / 2  # the weight of one "+NAME" term: a third of the rows on top of MIX


def mixture(tag: str) -> dict[str, float]:
    """The family weights of a data tag: ``mix``, then any ``+[K]NAME`` terms, each
    adding K x EXTRA_UNIT of weight to NAME (a family, or ``table1`` for Table 1's
    mazes); or a family's own name alone.  ``mix+table1``: a third of the rows Table
    1's; ``mix+2table1``: half; ``mix+2table1+dfs``: 40 % Table 1's, 24 % DFS."""
    if tag in FAMILIES:
        return {tag: 1.0}
    head, *terms = tag.split("+")
    if head != MIX_TAG:
        raise ValueError(f"unknown data family {tag!r}; choose mix[+[K]NAME...] (NAME: table1 or a family) "
                         f"or one of {', '.join(FAMILIES)}")
    weights = dict(MIX)
    for term in terms:
        m = re.fullmatch(r"(\d+(?:\.\d+)?)?([a-z_][a-z0-9_]*)", term)
        name, times = (m.group(2), float(m.group(1) or 1)) if m else ("", 0.0)
        if name not in FAMILIES and name != TABLE1_MEMBER or not 0 < times <= 100:
            raise ValueError(f"bad mixture term {term!r} in {tag!r}: write [K]NAME, K a number in (0, 100], "
                             f"NAME table1 or one of {', '.join(FAMILIES)}")
        weights[name] = weights.get(name, 0.0) + times * EXTRA_UNIT
    return weights


# Table 1's route floors (moves) by grid side, applied to a maze's longer side
FLOORS = ((48, 20), (32, 10), (16, 5), (1, 1))
# Grid sides of the families' datasets: Table 1's and 64 (the size of common
# learned-planner benchmarks); a multiple of 8, the U-Net's three halvings
FAMILY_SIZES = (8, 16, 32, 48, 64)
DEFAULT_N_TRAIN = 40_000  # train mazes of a families' dataset of a size Table 1 lacks


def route_floor(height: int, width: int) -> int:
    side = max(height, width)
    return next(f for s, f in FLOORS if side >= s)


def draw_shape(size: int, family: str, rng: np.random.Generator) -> tuple[int, int]:
    lo = 5 if family in LATTICE else 2
    u = rng.random()
    if u < 1 / 3:
        return size, size
    if u < 2 / 3:
        s = int(rng.integers(max(lo, 6), size + 1))
        return s, s
    return int(rng.integers(lo, size + 1)), int(rng.integers(lo, size + 1))


def check_family_tag(tag: str) -> None:
    mixture(tag)


def family_chunk(size: int, n: int, tag: str, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """n mazes of a mixture (:func:`mixture`: ``mix``, ``mix+table1``, ...) or of one
    family, on a size x size canvas."""
    weights = mixture(tag)
    names = list(weights)
    p = np.array([weights[k] for k in names])
    p = p / p.sum()
    out = {k: np.zeros((n, size, size), np.uint8) for k in ("walls", "start", "goal", "path")}
    meta = {k: np.zeros(n, np.int32) for k in ("length", "height", "width", "family")}
    for i in range(n):
        fam = names[int(rng.choice(len(names), p=p))] if len(names) > 1 else names[0]
        if fam == TABLE1_MEMBER:  # Table 1's kind: full canvas, density 0.3
            maze, route = sample_maze_route("random", size, size, rng, min_length=route_floor(size, size),
                                            tries=1000, density=0.3)
            put(out, meta, i, maze, route, TABLE1_MEMBER)
            continue
        while True:  # a shape the family cannot fill (caves 2 cells wide) is drawn again
            h, w = draw_shape(size, fam, rng)
            try:
                maze, route = sample_maze_route(fam, h, w, rng, min_length=route_floor(h, w), tries=20)
                break
            except RuntimeError:
                continue
        put(out, meta, i, maze, route, fam)
    return {**out, **meta}


def put(out: dict, meta: dict, i: int, maze, route, family: str) -> None:
    """Row i of a split: the maze padded with walls to the canvas."""
    h, w = maze.shape
    out["walls"][i] = 1
    out["walls"][i][:h, :w] = maze.walls
    out["start"][i][maze.start] = 1
    out["goal"][i][maze.goal] = 1
    out["path"][i][:h, :w] = route_mask(route, (h, w))
    meta["length"][i], meta["height"][i], meta["width"][i] = len(route) - 1, h, w
    meta["family"][i] = -1 if family == TABLE1_MEMBER else FAMILIES.index(family)


def family_eval_split(family: str, height: int, width: int, n: int, seed: int,
                      canvas: int | None = None) -> dict[str, np.ndarray]:
    """n held-out mazes of one family at one shape, padded to ``canvas``
    (default: the maze's own shape, no padding)."""
    canvas_h, canvas_w = (height, width) if canvas is None else (canvas, canvas)
    if canvas_h < height or canvas_w < width:
        raise ValueError(f"a {height}x{width} maze does not fit a {canvas}x{canvas} canvas")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2, FAMILIES.index(family), height, width]))
    out = {k: np.zeros((n, canvas_h, canvas_w), np.uint8) for k in ("walls", "start", "goal", "path")}
    meta = {k: np.zeros(n, np.int32) for k in ("length", "height", "width", "family")}
    for i in range(n):
        maze, route = sample_maze_route(family, height, width, rng, min_length=route_floor(height, width))
        put(out, meta, i, maze, route, family)
    return {**out, **meta}
