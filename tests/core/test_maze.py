"""Maze validation (genplanner.maze)."""
from __future__ import annotations

import numpy as np
import pytest

from genplanner.maze import Maze, MazeError


def open_grid(h=4, w=5):
    return np.zeros((h, w), bool)


def test_valid_maze_and_condition_channels():
    walls = open_grid()
    walls[1, 2] = True
    m = Maze(walls, (0, 0), [3, 4])
    assert m.start == (0, 0) and m.goal == (3, 4) and m.shape == (4, 5)
    cond = m.condition()
    assert cond.shape == (3, 4, 5) and cond.dtype == np.float32
    assert np.array_equal(cond[0], walls.astype(np.float32))
    assert cond[1].sum() == 1 and cond[1][0, 0] == 1
    assert cond[2].sum() == 1 and cond[2][3, 4] == 1


def test_walls_are_copied_and_read_only():
    walls = open_grid()
    m = Maze(walls, (0, 0), (1, 1))
    walls[2, 2] = True  # the caller's array does not leak into the maze
    assert not m.walls[2, 2]
    with pytest.raises(ValueError):
        m.walls[0, 1] = True


def test_start_on_wall():
    walls = open_grid()
    walls[0, 0] = True
    with pytest.raises(MazeError, match="on a wall") as e:
        Maze(walls, (0, 0), (1, 1))
    assert e.value.field == "start"


def test_goal_on_wall():
    walls = open_grid()
    walls[2, 3] = True
    with pytest.raises(MazeError) as e:
        Maze(walls, (0, 0), (2, 3))
    assert e.value.field == "goal"


@pytest.mark.parametrize("cell", [(4, 0), (0, 5), (-1, 0), (0, -1), (10, 10)])
def test_out_of_bounds(cell):
    with pytest.raises(MazeError, match="outside"):
        Maze(open_grid(), cell, (1, 1))
    with pytest.raises(MazeError, match="outside"):
        Maze(open_grid(), (1, 1), cell)


def test_same_cell():
    with pytest.raises(MazeError, match="same cell"):
        Maze(open_grid(), (2, 2), (2, 2))


@pytest.mark.parametrize("cell", ["ab", (1,), (1, 2, 3), None])
def test_malformed_cell(cell):
    with pytest.raises(MazeError):
        Maze(open_grid(), cell, (1, 1))


@pytest.mark.parametrize("shape", [(0, 4), (4,), (2, 2, 2)])
def test_bad_wall_shape(shape):
    with pytest.raises(MazeError) as e:
        Maze(np.zeros(shape, bool), (0, 0), (0, 1))
    assert e.value.field == "walls"


def test_from_masks_roundtrip():
    walls = open_grid()
    walls[3, 0] = True
    m = Maze(walls, (0, 1), (2, 4))
    cond = m.condition()
    m2 = Maze.from_masks(cond[0], cond[1], cond[2])
    assert m2.start == m.start and m2.goal == m.goal
    assert np.array_equal(m2.walls, m.walls)


def test_from_masks_two_starts():
    start = np.zeros((4, 5), np.uint8)
    start[0, 0] = start[0, 1] = 1
    goal = np.zeros((4, 5), np.uint8)
    goal[3, 3] = 1
    with pytest.raises(MazeError, match="exactly one start") as e:
        Maze.from_masks(open_grid(), start, goal)
    assert e.value.field == "start"


def test_from_masks_no_goal():
    start = np.zeros((4, 5), np.uint8)
    start[0, 0] = 1
    with pytest.raises(MazeError, match="exactly one goal"):
        Maze.from_masks(open_grid(), start, np.zeros((4, 5), np.uint8))


def test_padded():
    walls = open_grid(2, 3)
    m = Maze(walls, (0, 0), (1, 2)).padded(4, 4)
    assert m.shape == (4, 4) and m.start == (0, 0) and m.goal == (1, 2)
    assert not m.walls[:2, :3].any()
    assert m.walls[2:, :].all() and m.walls[:, 3].all()
    with pytest.raises(MazeError):
        Maze(walls, (0, 0), (1, 2)).padded(1, 4)
