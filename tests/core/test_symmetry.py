"""genplanner.symmetry: the 8 symmetries of the grid and best-of-K candidates."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from genplanner.astar import astar, route_mask
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.symmetry import (ORDER, candidate_symmetries, candidate_symmetry, dihedral, from_candidates,
                                 to_candidates, undo)


def grid(*lead, n=5) -> torch.Tensor:
    """An asymmetric grid (every cell different), with leading dimensions."""
    return torch.arange(int(np.prod(lead, dtype=int)) * n * n, dtype=torch.float32).reshape(*lead, n, n)


@pytest.mark.parametrize("lead", [(), (3,), (2, 3)])
def test_undo_inverts_every_symmetry_on_any_leading_shape(lead):
    x = grid(*lead)
    for k in range(ORDER):
        assert torch.equal(undo(dihedral(x, k), k), x)
        assert torch.equal(dihedral(undo(x, k), k), x)


def test_the_eight_images_are_distinct_and_named_as_documented():
    x = grid()
    images = [dihedral(x, k) for k in range(ORDER)]
    assert len({tuple(im.flatten().tolist()) for im in images}) == ORDER
    assert torch.equal(images[0], x)
    assert torch.equal(images[1], torch.from_numpy(np.rot90(x.numpy()).copy()))  # counter-clockwise
    assert torch.equal(images[2], x.flip(0).flip(1))
    assert torch.equal(images[4], x.flip(1))  # the mirror of the columns
    assert torch.equal(images[5], torch.from_numpy(np.rot90(x.numpy()).copy()).flip(1))


def test_the_training_augmentation_uses_the_same_symmetries():
    from training.train import dihedral as train_dihedral
    assert train_dihedral is dihedral


@pytest.mark.parametrize("k", [-1, 8, 1.0, True, "1", None])
def test_bad_symmetry_indices_are_refused(k):
    with pytest.raises(ValueError, match="symmetry index"):
        dihedral(grid(), k)
    with pytest.raises(ValueError, match="symmetry index"):
        undo(grid(), k)


def test_numpy_integers_are_indices_and_quarter_turns_need_a_square():
    x = grid()
    assert torch.equal(dihedral(x, np.int64(3)), dihedral(x, 3))
    rect = torch.zeros(2, 3)
    assert dihedral(rect, 2).shape == (2, 3) and dihedral(rect, 4).shape == (2, 3)
    for k in (1, 3, 5, 7):
        with pytest.raises(ValueError, match="square"):
            dihedral(rect, k)
    with pytest.raises(ValueError, match="2 dimensions"):
        dihedral(torch.zeros(4), 0)


def test_candidate_symmetries_cycle_through_the_group():
    assert candidate_symmetries(1) == [0]
    assert candidate_symmetries(8) == list(range(8))
    assert candidate_symmetries(11) == list(range(8)) + [0, 1, 2]
    assert candidate_symmetries(np.int64(3)) == [0, 1, 2]
    assert [candidate_symmetry(i) for i in range(11)] == candidate_symmetries(11)
    for bad in (0, -3, 2.0, True, None):
        with pytest.raises(ValueError, match="samples"):
            candidate_symmetries(bad)


@pytest.mark.parametrize("samples", [1, 3, 8, 10])
def test_candidates_see_symmetry_i_and_come_back_onto_the_maze(samples):
    cond = grid(3)
    views = to_candidates(cond, samples)
    assert views.shape == (samples, 3, 5, 5)
    for i in range(samples):
        assert torch.equal(views[i], dihedral(cond, i % 8))
    assert torch.equal(to_candidates(cond[None], samples), views)
    back = from_candidates(views)
    assert torch.equal(back, cond.expand(samples, -1, -1, -1))
    # outputs with extra axes (a trajectory: K, steps, H, W) map back the same way
    traj = torch.stack([torch.stack([dihedral(grid(), i % 8)] * 2) for i in range(samples)])
    assert torch.equal(from_candidates(traj), grid().expand(samples, 2, -1, -1))


def test_candidate_shapes_are_checked():
    with pytest.raises(ValueError, match="cond"):
        to_candidates(grid(2, 3), 4)
    with pytest.raises(ValueError, match="cond"):
        to_candidates(grid(), 4)
    with pytest.raises(ValueError, match="candidates"):
        from_candidates(grid())
    with pytest.raises(ValueError, match="K >= 1"):
        from_candidates(torch.zeros(0, 3, 5, 5))


def test_a_route_found_on_a_turned_maze_is_a_shortest_route_of_the_maze_once_turned_back():
    rng = np.random.default_rng(3)
    for _ in range(100):  # the first random 9x9 maze with a route
        walls = rng.random((9, 9)) < 0.3
        walls[0, 0] = walls[8, 5] = False
        maze = Maze(walls, (0, 0), (8, 5))
        length = evaluate_plan(maze, np.zeros(maze.shape)).shortest_length
        if length is not None:
            break
    assert length is not None and length >= 13
    cond = torch.from_numpy(maze.condition())
    for k, view in enumerate(to_candidates(cond, ORDER)):
        turned = Maze.from_masks(view[0].numpy() > 0.5, view[1].numpy() > 0.5, view[2].numpy() > 0.5)
        route = astar(turned.walls, turned.start, turned.goal)
        plan = torch.from_numpy(route_mask(route, turned.shape).astype(np.float32) * 2 - 1)
        back = undo(plan, k).numpy()
        m = evaluate_plan(maze, back)
        assert m.validity and m.single_path and m.path_length == length, k
