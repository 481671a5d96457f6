"""scripts/maze_dataset_eval.py turns the maze-dataset package's mazes into held-out
splits. The package is not a dependency, so a stand-in module plays it here: a
generator that draws a DFS maze with our own lattice code, as pixels (white free,
black walls) the way LatticeMaze.as_pixels does."""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from genplanner.astar import astar
from genplanner.families import sample_maze_route

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def mde(monkeypatch):
    calls = []

    class FakeMaze:
        def __init__(self, walls):
            self.walls = walls

        def as_pixels(self):
            return np.repeat(np.where(self.walls, 0, 255).astype(np.uint8)[..., None], 3, axis=2)

    class Generators:
        @staticmethod
        def gen_dfs(grid_shape, **kw):
            calls.append((tuple(grid_shape), kw))
            r, c = map(int, grid_shape)
            seed = int(np.random.randint(2**31))  # the package draws from numpy's global generator
            maze, _ = sample_maze_route("dfs", 2 * r + 1, 2 * c + 1, np.random.default_rng(seed))
            return FakeMaze(maze.walls.astype(bool))

        gen_dfs_percolation = gen_kruskal = gen_prim = gen_wilson = gen_recursive_division = gen_percolation = gen_dfs

    monkeypatch.setitem(sys.modules, "maze_dataset", types.SimpleNamespace(LatticeMazeGenerators=Generators))
    spec = importlib.util.spec_from_file_location("maze_dataset_eval", ROOT / "scripts" / "maze_dataset_eval.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.calls = calls
    return mod


def test_draw_makes_a_held_out_split_of_the_packages_mazes(mde):
    a = mde.draw("dfs-noforks", 7, 4)
    assert a["walls"].shape == (4, 15, 15) and mde.calls[0] == ((7, 7), {"do_forks": False})
    for i in range(4):
        walls = a["walls"][i].astype(bool)
        (s,), (g,) = zip(*np.nonzero(a["start"][i])), zip(*np.nonzero(a["goal"][i]))
        assert s != g and all(v % 2 == 1 for v in (*s, *g))  # on lattice cells
        route = astar(walls, s, g)
        assert route is not None and len(route) - 1 == a["length"][i] >= 1
        assert a["path"][i].sum() == len(route) and not (a["path"][i].astype(bool) & walls).any()
    b = mde.draw("dfs-noforks", 7, 4)
    assert all(np.array_equal(a[k], b[k]) for k in a)  # seeded
    assert not np.array_equal(mde.draw("dfs", 7, 4)["walls"], a["walls"])  # another generator, other seeds


def test_a_maze_without_a_long_enough_route_is_drawn_again(mde, monkeypatch):
    tiny = np.ones((47, 47), bool)
    tiny[1, 1:4] = False  # two lattice cells, one move apart: under the floor of 10
    real = mde.sys.modules["maze_dataset"].LatticeMazeGenerators.gen_dfs
    n = {"calls": 0}

    def sometimes_tiny(grid_shape, **kw):
        n["calls"] += 1
        return type("M", (), {"as_pixels": lambda self: np.repeat(np.where(tiny, 0, 255).astype(np.uint8)[..., None], 3, 2)})() \
            if n["calls"] == 1 else real(grid_shape, **kw)

    monkeypatch.setattr(mde.sys.modules["maze_dataset"].LatticeMazeGenerators, "gen_dfs", staticmethod(sometimes_tiny))
    a = mde.draw("dfs", 23, 1)
    assert n["calls"] == 2 and a["length"][0] >= 10 and a["walls"][0].mean() < 0.9


def test_route_floor_is_kept(mde):
    from training.family_data import route_floor
    a = mde.draw("percolation", 23, 3)  # 47x47: the families' floor (10 moves below 48 a side)
    assert route_floor(47, 47) == 10 and (a["length"] >= 10).all()
