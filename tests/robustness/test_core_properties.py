"""Property-based tests of the shared core, beyond what tests/core already has.

Already covered there (not repeated here): A* length == BFS on grids up to
7x7 and determinism (test_astar.py); an A* path is a perfect plan and a stray
cell off the path breaks only single_path (test_metrics.py, up to 9x9);
grid and PNG round trips up to 9x9 with an all-ones path (test_service_codec.py).

Added here:
- A* == BFS at the sizes the service plans (up to 48x48, densities near the
  percolation threshold), the route a valid one, and the same length both ways;
- metric invariants for *arbitrary* predicted masks, against a BFS oracle,
  and the stray-cell property at the trained sizes;
- PNG / grid / walls round trips for any maze up to 64x64 with any path
  drawn on it, and the same maze read back from palette, RGBA and 16-bit PNGs.
"""
from __future__ import annotations

import io
import zlib

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from maze_oracles import bfs_length
from PIL import Image

from bench.hostile_inputs import png_header
from genplanner import codec
from genplanner.astar import astar, route_mask
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan, neighbour_counts, path_cells

FAST = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def random_grid(draw, max_side: int = 48):
    """(blocked, start, goal): Bernoulli walls at a drawn density, start and goal anywhere."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.1, 0.3, 0.4, 0.45, 0.6]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random((h, w)) < density
    cell = st.tuples(st.integers(0, h - 1), st.integers(0, w - 1))
    return blocked, draw(cell), draw(cell)


@st.composite
def mazes(draw, max_side: int = 48, min_side: int = 2):
    """A valid Maze (start != goal, both free), solvable or not."""
    h, w = draw(st.integers(min_side, max_side)), draw(st.integers(min_side, max_side))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    walls = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.2, 0.3, 0.45]))
    cells = draw(st.lists(st.tuples(st.integers(0, h - 1), st.integers(0, w - 1)), min_size=2, max_size=2,
                          unique=True))
    for c in cells:
        walls[c] = False
    return Maze(walls, cells[0], cells[1])


def is_route(route, blocked, start, goal) -> bool:
    """start..goal, inside the grid, off blocked cells, 4-neighbour moves, no revisits."""
    h, w = blocked.shape
    return (route[0] == tuple(start) and route[-1] == tuple(goal) and len(set(route)) == len(route)
            and all(0 <= r < h and 0 <= c < w and not blocked[r, c] for r, c in route)
            and all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(route, route[1:])))


# --- A* ----------------------------------------------------------------------------

@settings(max_examples=150, **FAST)
@given(random_grid())
def test_astar_equals_bfs_up_to_48x48(case):
    blocked, start, goal = case
    route, expected = astar(blocked, start, goal), bfs_length(blocked, start, goal)
    assert (route is None) == (expected is None)
    if route is not None:
        assert len(route) - 1 == expected and is_route(route, blocked, start, goal)
        back = astar(blocked, goal, start)
        assert back is not None and len(back) == len(route)  # shortest both ways


# --- metrics ------------------------------------------------------------------------

@settings(max_examples=200, **FAST)
@given(mazes(max_side=16), st.integers(0, 2**32 - 1), st.sampled_from([0.1, 0.5, 0.8, 1.0]))
def test_metric_invariants_for_any_mask(maze, seed, p_on):
    """Whatever a model predicts, the metrics agree with a BFS over P minus walls."""
    out = np.where(np.random.default_rng(seed).random(maze.shape) < p_on, 1.0, -1.0)
    m = evaluate_plan(maze, out)
    p = path_cells(maze, out)
    inside = bfs_length(maze.walls | ~p, maze.start, maze.goal)
    shortest = bfs_length(maze.walls, maze.start, maze.goal)
    assert m.shortest_length == shortest
    assert m.validity == (inside is not None) == (m.route is not None) == (m.path_length is not None)
    assert 0.0 <= m.branch_rate <= 1.0
    if m.validity:
        assert m.path_length == inside and shortest is not None and m.path_length >= shortest
        assert is_route(m.route, maze.walls | ~p, maze.start, maze.goal)
        assert m.length_ratio == m.path_length / shortest and m.length_ratio >= 1.0
    else:
        assert m.length_ratio is None and not m.single_path
    if m.single_path:  # one clean path: no branches, no walls claimed, nothing off the route
        assert m.branch_rate == 0.0 and not (p & maze.walls).any()
        assert p.sum() == len(m.route)
    assert evaluate_plan(maze, out, shortest) == m  # the known length gives the same result


@st.composite
def solvable(draw, max_side: int = 48):
    maze = draw(mazes(max_side=max_side, min_side=3))
    route = astar(maze.walls, maze.start, maze.goal)
    assume(route is not None)
    return maze, route


@settings(max_examples=60, **FAST)
@given(solvable(), st.data())
def test_astar_plan_is_perfect_and_a_stray_cell_breaks_only_single_path_at_trained_sizes(case, data):
    maze, route = case
    mask = route_mask(route, maze.shape)
    m = evaluate_plan(maze, np.where(mask, 1.0, -1.0))
    assert m.validity and m.single_path and m.length_ratio == 1.0 and m.route == route
    far = np.argwhere(~mask & ~maze.walls & (neighbour_counts(mask) == 0))  # free, not touching the path
    assume(len(far))
    stray = tuple(int(v) for v in far[data.draw(st.integers(0, len(far) - 1))])
    mask[stray] = True
    m2 = evaluate_plan(maze, np.where(mask, 1.0, -1.0))
    assert m2.validity and m2.length_ratio == 1.0 and m2.path_length == m.path_length
    assert not m2.single_path


# --- codec ---------------------------------------------------------------------------

def same(a: Maze, b: Maze) -> bool:
    return np.array_equal(a.walls, b.walls) and a.start == b.start and a.goal == b.goal


@settings(max_examples=60, **FAST)
@given(mazes(max_side=64), st.integers(1, 6), st.integers(0, 2**32 - 1), st.booleans())
def test_png_round_trip_any_maze_any_path(maze, k, seed, with_path):
    """encode -> decode gives the maze back for any path drawn (walls stay black),
    at the cell size it was drawn with; grid and walls JSON agree with it."""
    path = np.random.default_rng(seed).random(maze.shape) < 0.5 if with_path else None
    png = codec.encode_png(maze, path, cell_px=k)
    back, found_k = codec.decode_png_cells(png, max_cells=64 * 64, max_pixels=(64 * 6) ** 2)
    assert found_k == k and same(back, maze)
    assert same(codec.parse_grid(codec.format_grid(maze, path)), maze)
    assert same(codec.parse_walls(codec.format_walls(maze)), maze)
    assert codec.format_grid(back, path) == codec.format_grid(maze, path)


def _png(img: Image.Image) -> bytes:
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


@settings(max_examples=40, **FAST)
@given(mazes(max_side=32), st.integers(1, 3), st.sampled_from(["P", "RGBA", "RGB16"]))
def test_png_storage_forms_decode_to_the_same_maze(maze, k, form):
    """The same picture stored as palette, RGBA or 16-bit RGB reads as the same maze."""
    rgb = np.asarray(Image.open(io.BytesIO(codec.encode_png(maze, cell_px=k))).convert("RGB"))
    if form == "P":
        data = _png(Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=8))
    elif form == "RGBA":
        data = _png(Image.fromarray(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])))
    else:  # chunks written by hand: Pillow cannot save 16-bit RGB
        raw = b"".join(b"\x00" + row.astype(">u2").tobytes() for row in rgb.astype(np.uint16) * 257)
        data = png_header(rgb.shape[1], rgb.shape[0], bit_depth=16, colour=2, idat=zlib.compress(raw))
    back, found_k = codec.decode_png_cells(data)
    assert found_k == k and same(back, maze)
