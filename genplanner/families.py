"""Maze families: seeded generators of the kinds of maze a user brings.

Every generator is a function ``(height, width, rng) -> walls`` returning an
(H, W) bool array (True = wall); :func:`sample_maze` adds a start and a goal
joined by a route of at least ``min_length`` moves.  Training, evaluation, the
service's random-maze route and the tests all draw mazes from here.

Lattice families (the spanning trees, ``braid``, ``percolation``) live on a
cell lattice of ``((H-1)//2) x ((W-1)//2)`` cells drawn as pixels: cell (i, j)
is pixel (2i+1, 2j+1), an open edge between two cells opens the pixel between
them, and every other pixel is a wall one cell thick (the rasterisation of the
``maze-dataset`` package's ``as_pixels``).  A side of even length keeps its
last row or column as wall.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .astar import astar
from .maze import Maze

Walls = np.ndarray
Edge = tuple[int, int, int, int]  # (r, c, r2, c2) of two adjacent lattice cells


# --- the cell lattice -------------------------------------------------------

def lattice_shape(height: int, width: int) -> tuple[int, int]:
    """(rows, cols) of lattice cells an H x W pixel grid holds."""
    rows, cols = (height - 1) // 2, (width - 1) // 2
    if rows < 1 or cols < 1:
        raise ValueError(f"a lattice maze needs at least 3x3 pixels, got {height}x{width}")
    return rows, cols


def lattice_edges(rows: int, cols: int) -> list[Edge]:
    """Every edge of the rows x cols grid graph, in a fixed order."""
    out = [(r, c, r, c + 1) for r in range(rows) for c in range(cols - 1)]
    return out + [(r, c, r + 1, c) for r in range(rows - 1) for c in range(cols)]


def rasterise(height: int, width: int, edges) -> Walls:
    """Pixels of a lattice maze whose open edges are ``edges``."""
    rows, cols = lattice_shape(height, width)
    walls = np.ones((height, width), dtype=bool)
    walls[1:2 * rows:2, 1:2 * cols:2] = False
    for r, c, r2, c2 in edges:
        walls[r + r2 + 1, c + c2 + 1] = False
    return walls


def dfs_maze(cells: int, rng: np.random.Generator, cols: int | None = None) -> Walls:
    """A depth-first-search ("recursive backtracker") perfect maze on a
    cells x cols lattice, as (2*cells+1, 2*cols+1) pixels.  ``cols`` defaults
    to ``cells`` (the square maze of the generalisation report, whose draws it
    reproduces exactly)."""
    rows, cols = cells, cells if cols is None else cols
    walls = np.ones((2 * rows + 1, 2 * cols + 1), dtype=bool)
    seen = np.zeros((rows, cols), dtype=bool)
    stack = [(int(rng.integers(rows)), int(rng.integers(cols)))]
    seen[stack[0]] = True
    walls[2 * stack[0][0] + 1, 2 * stack[0][1] + 1] = False
    while stack:
        r, c = stack[-1]
        options = [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                   if 0 <= r + dr < rows and 0 <= c + dc < cols and not seen[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        seen[nr, nc] = True
        walls[2 * nr + 1, 2 * nc + 1] = False
        walls[r + nr + 1, c + nc + 1] = False  # the wall between the two cells
        stack.append((nr, nc))
    return walls


def dfs(height: int, width: int, rng: np.random.Generator) -> Walls:
    rows, cols = lattice_shape(height, width)
    walls = np.ones((height, width), dtype=bool)
    walls[: 2 * rows + 1, : 2 * cols + 1] = dfs_maze(rows, rng, cols)
    return walls


def _kruskal_edges(rows: int, cols: int, rng: np.random.Generator) -> list[Edge]:
    parent = list(range(rows * cols))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    edges = lattice_edges(rows, cols)
    tree = []
    for i in rng.permutation(len(edges)):
        r, c, r2, c2 = edges[i]
        a, b = find(r * cols + c), find(r2 * cols + c2)
        if a != b:
            parent[a] = b
            tree.append(edges[i])
    return tree


def kruskal(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Randomised Kruskal: edges in random order, kept when they join two trees."""
    return rasterise(height, width, _kruskal_edges(*lattice_shape(height, width), rng))


def _neighbours(r: int, c: int, rows: int, cols: int):
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        if 0 <= r + dr < rows and 0 <= c + dc < cols:
            yield r + dr, c + dc


def prim(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Randomised Prim: grow one tree by a random frontier edge at a time
    (short dead ends, many branches)."""
    rows, cols = lattice_shape(height, width)
    seen = np.zeros((rows, cols), dtype=bool)
    r, c = int(rng.integers(rows)), int(rng.integers(cols))
    seen[r, c] = True
    frontier = [(r, c, nr, nc) for nr, nc in _neighbours(r, c, rows, cols)]
    tree = []
    while frontier:
        i = int(rng.integers(len(frontier)))
        frontier[i], frontier[-1] = frontier[-1], frontier[i]
        e = frontier.pop()
        if seen[e[2], e[3]]:
            continue
        seen[e[2], e[3]] = True
        tree.append(e)
        frontier += [(e[2], e[3], nr, nc) for nr, nc in _neighbours(e[2], e[3], rows, cols) if not seen[nr, nc]]
    return rasterise(height, width, tree)


def wilson(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Wilson's algorithm: loop-erased random walks, a uniform spanning tree."""
    rows, cols = lattice_shape(height, width)
    in_tree = np.zeros((rows, cols), dtype=bool)
    in_tree[int(rng.integers(rows)), int(rng.integers(cols))] = True
    tree = []
    for start in rng.permutation(rows * cols):
        cell = divmod(int(start), cols)
        if in_tree[cell]:
            continue
        nxt: dict[tuple[int, int], tuple[int, int]] = {}
        cur = cell
        while not in_tree[cur]:  # walk; remembering only the last exit erases loops
            options = list(_neighbours(*cur, rows, cols))
            nxt[cur] = options[int(rng.integers(len(options)))]
            cur = nxt[cur]
        cur = cell
        while not in_tree[cur]:
            in_tree[cur] = True
            tree.append((*cur, *nxt[cur]))
            cur = nxt[cur]
    return rasterise(height, width, tree)


def braid(height: int, width: int, rng: np.random.Generator) -> Walls:
    """A DFS maze with a share (5-30 %) of the remaining lattice walls knocked
    out: loops, so several routes (``maze-dataset``'s dfs_percolation)."""
    walls = dfs(height, width, rng)
    p = rng.uniform(0.05, 0.3)
    edges = lattice_edges(*lattice_shape(height, width))
    extra = rasterise(height, width, [e for e, k in zip(edges, rng.random(len(edges)) < p) if k])
    return walls & extra


def percolation(height: int, width: int, rng: np.random.Generator, p: float | None = None) -> Walls:
    """Each lattice edge open with probability p (default drawn from 0.4-0.7;
    ``maze-dataset``'s gen_percolation): islands, loops and dead ends."""
    p = rng.uniform(0.4, 0.7) if p is None else p
    edges = lattice_edges(*lattice_shape(height, width))
    keep = rng.random(len(edges)) < p
    return rasterise(height, width, [e for e, k in zip(edges, keep) if k])


# --- fields ------------------------------------------------------------------

def random_field(height: int, width: int, rng: np.random.Generator, density: float | None = None) -> Walls:
    """Each cell a wall with probability ``density`` (default drawn from 0.05-0.45)."""
    density = rng.uniform(0.05, 0.45) if density is None else density
    return rng.random((height, width)) < density


def open_field(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Few or no walls (density 0-0.05): many equally short routes."""
    return rng.random((height, width)) < rng.uniform(0.0, 0.05)


def rooms(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Rectangular rooms by recursive division: walls one cell thick, each
    dividing wall with 1-3 doorways.  Walls lie on odd offsets and doors on
    even ones, so a later wall never blocks an earlier door."""
    walls = np.zeros((height, width), dtype=bool)
    border = height >= 7 and width >= 7 and rng.random() < 0.5
    if border:
        walls[[0, -1], :] = True
        walls[:, [0, -1]] = True
    base = 1 if border else 0
    room = int(rng.integers(4, 17))  # largest side a room keeps without being divided
    regions = [(base, base, height - 1 - base, width - 1 - base)]
    while regions:
        r0, c0, r1, c1 = regions.pop()
        tall, wide = r1 - r0 + 1, c1 - c0 + 1
        if max(tall, wide) <= room or max(tall, wide) < 3:
            continue
        horizontal = tall > wide or (tall == wide and rng.random() < 0.5)
        lo, hi = (r0, r1) if horizontal else (c0, c1)
        cuts = [v for v in range(lo + 1, hi) if (v - base) % 2 == 1]
        if not cuts:
            continue
        cut = cuts[int(rng.integers(len(cuts)))]
        a, b = (c0, c1) if horizontal else (r0, r1)
        spots = [v for v in range(a, b + 1) if (v - base) % 2 == 0]
        doors = rng.choice(spots, size=int(rng.integers(1, 2 + min(2, len(spots) // 4))), replace=False)
        if horizontal:
            walls[cut, c0:c1 + 1] = True
            walls[cut, doors] = False
            regions += [(r0, c0, cut - 1, c1), (cut + 1, c0, r1, c1)]
        else:
            walls[r0:r1 + 1, cut] = True
            walls[doors, cut] = False
            regions += [(r0, c0, r1, cut - 1), (r0, cut + 1, r1, c1)]
    return walls


def caves(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Cellular-automaton caves: a random fill smoothed four times (a cell is a
    wall when 5+ of its 8 neighbours are, and stays one with 4+; the outside
    counts as wall)."""
    walls = rng.random((height, width)) < rng.uniform(0.42, 0.52)
    for _ in range(4):
        pad = np.pad(walls, 1, constant_values=True).astype(np.int8)
        n = sum(pad[1 + dr:1 + dr + height, 1 + dc:1 + dc + width]
                for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0))
        walls = (n >= 5) | (walls & (n >= 4))
    return walls


def blocks(height: int, width: int, rng: np.random.Generator) -> Walls:
    """Rectangular obstacles of random sizes on an open floor."""
    walls = np.zeros((height, width), dtype=bool)
    for _ in range(int(rng.integers(1, max(2, height * width // 40)))):
        bh, bw = int(rng.integers(1, max(2, height // 3))), int(rng.integers(1, max(2, width // 3)))
        r, c = int(rng.integers(0, height)), int(rng.integers(0, width))
        walls[r:r + bh, c:c + bw] = True
    return walls


GENERATORS: dict[str, Callable[[int, int, np.random.Generator], Walls]] = {
    "random": random_field,
    "open": open_field,
    "dfs": dfs,
    "kruskal": kruskal,
    "prim": prim,
    "wilson": wilson,
    "braid": braid,
    "percolation": percolation,
    "rooms": rooms,
    "caves": caves,
    "blocks": blocks,
}
FAMILIES: tuple[str, ...] = tuple(GENERATORS)
LATTICE = ("dfs", "kruskal", "prim", "wilson", "braid", "percolation")


def min_side(family: str) -> int:
    """The smallest side a family's mazes can have."""
    return 3 if family in LATTICE else 1


def check_family(family: str, height: int, width: int) -> None:
    if family not in GENERATORS:
        raise ValueError(f"unknown maze family {family!r}; choose one of {', '.join(FAMILIES)}")
    if height < 1 or width < 1:
        raise ValueError(f"a maze needs positive sides, got {height}x{width}")
    if min(height, width) < min_side(family) or height * width < 2:
        raise ValueError(f"{family} mazes need sides of at least {min_side(family)}, got {height}x{width}")


def sample_walls(family: str, height: int, width: int, rng: np.random.Generator) -> Walls:
    """The walls of one maze of ``family`` (checked name and shape)."""
    check_family(family, height, width)
    return GENERATORS[family](height, width, rng)


def longest_route(height: int, width: int) -> int:
    """An upper bound on any route's moves in an H x W grid (every cell once)."""
    return height * width - 1


def sample_maze(family: str, height: int, width: int, rng: np.random.Generator,
                min_length: int = 1, tries: int = 200) -> Maze:
    """One maze of ``family`` with a start and goal drawn uniformly from its
    free cells, joined by a shortest route of at least ``min_length`` moves.
    Redraws the walls and the cells up to ``tries`` times; RuntimeError after."""
    maze, _ = sample_maze_route(family, height, width, rng, min_length, tries)
    return maze


def sample_maze_route(family: str, height: int, width: int, rng: np.random.Generator,
                      min_length: int = 1, tries: int = 200, density: float | None = None
                      ) -> tuple[Maze, list[tuple[int, int]]]:
    """:func:`sample_maze` and the maze's A* route (the training target).
    ``density`` fixes a random field's wall density (Table 1's mazes: 0.3)."""
    check_family(family, height, width)
    if density is not None and family != "random":
        raise ValueError(f"only random fields take a density, not {family}")
    if min_length > longest_route(height, width):
        raise ValueError(f"no {height}x{width} maze has a route of {min_length} moves")
    for _ in range(tries):
        walls = (GENERATORS[family](height, width, rng) if density is None
                 else random_field(height, width, rng, density))
        free = np.flatnonzero(~walls)
        for _ in range(8):  # a few start/goal draws per wall layout
            if len(free) < 2:
                break
            s, g = rng.choice(free, size=2, replace=False)
            start, goal = divmod(int(s), width), divmod(int(g), width)
            route = astar(walls, start, goal)
            if route is not None and len(route) - 1 >= min_length:
                return Maze(walls, start, goal), route
    raise RuntimeError(f"{tries} {family} layouts at {height}x{width} gave no route of {min_length}+ moves")
