"""Maze families (genplanner.families): each generator's defining property,
checked by an independent oracle on the pixels it returns."""
from __future__ import annotations

import numpy as np
import pytest

from genplanner import families as F
from genplanner.astar import astar
from genplanner.metrics import count_components as components  # tested on hand-drawn masks

TREES = ("dfs", "kruskal", "prim", "wilson")
SHAPES = ((7, 7), (15, 15), (11, 24), (48, 17), (47, 47))


def adjacent_pairs(free: np.ndarray) -> int:
    return int((free[1:] & free[:-1]).sum() + (free[:, 1:] & free[:, :-1]).sum())


@pytest.mark.parametrize("family", TREES)
@pytest.mark.parametrize("shape", SHAPES)
def test_spanning_trees_are_perfect_mazes_with_one_cell_walls(family, shape):
    walls = F.sample_walls(family, *shape, np.random.default_rng(3))
    free = ~walls
    rows, cols = F.lattice_shape(*shape)
    assert walls.shape == shape and walls.dtype == bool
    assert free[1:2 * rows:2, 1:2 * cols:2].all()  # every lattice cell is open
    assert walls[0:2 * rows + 1:2, 0:2 * cols + 1:2].all()  # lattice corners are always wall
    assert walls[2 * rows + 1:].all() and walls[:, 2 * cols + 1:].all()  # an even side's spare row/col
    # a tree: one component, and one edge fewer than cells (no loop)
    assert components(free) == 1
    assert adjacent_pairs(free) == free.sum() - 1


def test_generators_differ_and_repeat_by_seed():
    shape = (21, 21)
    by_family = {f: F.sample_walls(f, *shape, np.random.default_rng(9)) for f in F.FAMILIES}
    for f, w in by_family.items():
        assert np.array_equal(w, F.sample_walls(f, *shape, np.random.default_rng(9))), f
        assert not np.array_equal(w, F.sample_walls(f, *shape, np.random.default_rng(10))), f
    assert len({w.tobytes() for w in by_family.values()}) == len(F.FAMILIES)


def test_braid_has_loops_and_percolation_keeps_the_lattice():
    rng = np.random.default_rng(1)
    b = ~F.braid(31, 31, rng)
    assert components(b) == 1 and adjacent_pairs(b) > b.sum() - 1  # a tree plus extra openings
    p = F.percolation(31, 31, rng, p=0.5)
    assert (~p)[1::2, 1::2].all() and p[0::2, 0::2].all()
    everything, nothing = F.percolation(9, 9, rng, p=1.0), F.percolation(9, 9, rng, p=0.0)
    assert components(~everything) == 1 and adjacent_pairs(~nothing) == 0


@pytest.mark.parametrize("shape", ((9, 9), (20, 33), (48, 48), (6, 40)))
def test_rooms_are_connected_with_thin_walls(shape):
    for seed in range(5):
        walls = F.rooms(*shape, np.random.default_rng(seed))
        assert components(~walls) == 1, seed  # every dividing wall has a door
        inner = walls[1:-1, 1:-1] if walls[0].all() else walls
        block = inner[1:, 1:] & inner[:-1, 1:] & inner[1:, :-1] & inner[:-1, :-1]
        assert not block.any(), seed  # walls one cell thick: no 2x2 block of wall


def test_densities_of_fields():
    rng = np.random.default_rng(0)
    assert all(F.open_field(48, 48, rng).mean() <= 0.08 for _ in range(20))
    assert abs(F.random_field(200, 200, rng, density=0.45).mean() - 0.45) < 0.01
    dens = [F.random_field(48, 48, rng).mean() for _ in range(200)]
    assert 0.03 < min(dens) and max(dens) < 0.47 and max(dens) - min(dens) > 0.3


@pytest.mark.parametrize("family", F.FAMILIES)
def test_sample_maze_has_a_route_of_the_asked_length(family):
    rng = np.random.default_rng(5)
    for shape in ((16, 16), (9, 30)):
        maze, route = F.sample_maze_route(family, *shape, rng, min_length=5)
        assert maze.shape == shape and not maze.walls[maze.start] and not maze.walls[maze.goal]
        assert route == astar(maze.walls, maze.start, maze.goal) and len(route) - 1 >= 5


def test_refusals_name_the_problem():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="unknown maze family 'spiral'"):
        F.sample_maze("spiral", 8, 8, rng)
    with pytest.raises(ValueError, match="sides of at least 3"):
        F.sample_maze("dfs", 2, 40, rng)
    with pytest.raises(ValueError, match="route of 99 moves"):
        F.sample_maze("random", 3, 3, rng, min_length=99)
    with pytest.raises(RuntimeError, match="no route of 20"):  # a 3x21 lattice maze is 18 moves at most
        F.sample_maze("dfs", 3, 21, rng, min_length=20, tries=5)
    assert F.sample_maze("random", 1, 5, rng).shape == (1, 5)  # a one-row corridor is a maze too
