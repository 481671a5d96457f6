"""Dihedral augmentation and its A* relabelling (training.augment)."""
from __future__ import annotations

import pytest
import torch

from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.symmetry import dihedral
from training.augment import canonical_paths
from training.data import DataConfig, generate_split
from training.predict import conditions, targets
from training.train import TrainConfig, train
from tiny_run import tiny_run


@pytest.fixture(scope="module")
def split():
    return generate_split(DataConfig(size=16, n_train=8, n_eval=24, min_length=5, seed=3), "eval", workers=1)


def test_untransformed_mazes_get_their_dataset_paths(split):
    cond = conditions(split, slice(None))
    assert torch.equal(canonical_paths(cond), targets(split, slice(None)))


def test_relabelled_targets_are_shortest_routes_and_differ_from_transformed_ones(split):
    cond, x0 = conditions(split, slice(None)), targets(split, slice(None))
    differs = 0
    for k in range(1, 8):
        c, moved = dihedral(cond, k), dihedral(x0, k)
        relabelled = canonical_paths(c)
        assert relabelled.shape == moved.shape and set(relabelled.unique().tolist()) <= {-1.0, 1.0}
        for i in range(len(c)):
            maze = Maze.from_masks(c[i, 0].numpy() > 0.5, c[i, 1].numpy() > 0.5, c[i, 2].numpy() > 0.5)
            m = evaluate_plan(maze, relabelled[i, 0].numpy(), int(split["length"][i]))
            assert m.validity and m.single_path and m.length_ratio == 1.0
            # a symmetry keeps the path length: same number of path cells
            assert int((relabelled[i] > 0).sum()) == int((moved[i] > 0).sum())
        differs += int(((relabelled != moved).flatten(1).any(1)).sum())
    # the A* tie-break is not symmetric: some transformed targets are another shortest route
    assert differs > 0


def test_bad_rows_are_refused():
    cond = torch.zeros(1, 3, 8, 8)
    cond[0, 1, 0, 0] = 1
    with pytest.raises(ValueError, match="exactly one goal cell"):
        canonical_paths(cond)
    cond[0, 2, 7, 7] = 1
    cond[0, 0, 6:, 6] = 1
    cond[0, 0, 6, 6:] = 1  # walls round the goal corner
    with pytest.raises(ValueError, match="no start-goal route"):
        canonical_paths(cond)


def test_relabel_needs_augment():
    with pytest.raises(ValueError, match="relabel needs augment"):
        TrainConfig(relabel=True)


def test_relabelled_training_runs_and_is_recorded(tmp_path):
    run = tiny_run("flow", steps=3, augment=True, relabel=True)
    st = train(run, tmp_path / "run", tmp_path / "data", progress=False)
    assert st.step == 3
    sd = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert sd["config"]["train"]["relabel"] is True


def test_cli_augment_is_augment_with_relabel(tmp_path, monkeypatch):
    """`train --augment` is the dihedral transform with A* relabelling: both fields
    are set in the config the run saves (and neither without the flag)."""
    from training.__main__ import main
    saved = []
    monkeypatch.setattr("training.train.train", lambda run, *a, **kw: saved.append(run.train) or
                        type("St", (), {"step": 0, "train_seconds": 0.0, "history": []})())
    for flags in (["--augment"], []):
        assert main(["train", "--model", "flow", "--size", "8", "--runs", str(tmp_path), *flags]) == 0
    assert [(tc.augment, tc.relabel) for tc in saved] == [(True, True), (False, False)]
