"""Fixed one-step targets from a teacher's verified best-of-K (training.distill),
and training toward them (train --onestep-targets)."""
from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pytest
import torch

from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from training.augment import canonical_paths
from training.distill import load_targets, make_targets, save_targets, summary
from training.evaluate import train_data_note
from training.onestep import onestep_loss
from training.predict import conditions, targets
from training.train import TrainConfig, train
from tiny_run import TINY_DATA, tiny_run


def oracle(x, t, cond):
    """A perfect one-step FlowPlanner: x̂_0 = x - v is A*'s plan of the maze it is shown."""
    return x - canonical_paths(cond)


def blank(x, t, cond):
    """Plans nothing: x̂_0 = -1 everywhere."""
    return x + 1


class FirstCandidateOnly:
    """The oracle for candidate 0 of each maze (symmetry 0), nothing for the others."""

    def __init__(self, samples):
        self.samples = samples

    def __call__(self, x, t, cond):
        x0 = -torch.ones_like(x)
        first = torch.arange(len(x)) % self.samples == 0
        x0[first] = canonical_paths(cond[first])
        return x - x0


def _is_shortest_route(split, i, x0):
    maze = Maze.from_masks(split["walls"][i], split["start"][i], split["goal"][i])
    m = evaluate_plan(maze, x0.astype(np.float32), int(split["length"][i]))
    return m.validity and m.single_path and m.length_ratio == 1.0


def test_a_perfect_teacher_gives_verified_shortest_routes(tiny_train_split):
    tg = make_targets(oracle, tiny_train_split, samples=4, n=20, mazes_per_batch=6)
    assert tg["maze_index"].tolist() == list(range(20))
    assert tg["x0"].shape == (20, 8, 8) and tg["x0"].dtype == np.int8
    assert tg["verified"].all() and np.all(tg["valid_candidates"] == 4)
    assert np.array_equal(tg["candidate_length"], tiny_train_split["length"][:20])
    assert all(_is_shortest_route(tiny_train_split, i, tg["x0"][i]) for i in range(20))
    assert summary(tg) == {"mazes": 20, "verified": 100.0, "mean_valid_candidates": 4.0}


def test_the_verified_candidate_is_chosen_and_failures_are_recorded(tiny_train_split):
    picked = make_targets(FirstCandidateOnly(8), tiny_train_split, samples=8, n=12, mazes_per_batch=5)
    assert picked["verified"].all() and np.all(picked["valid_candidates"] == 1)
    # candidate 0 sees the maze as given: its plan is A*'s, and the target is that route
    want = targets(tiny_train_split, slice(0, 12))[:, 0].numpy().astype(np.int8)
    assert np.array_equal(picked["x0"], want)
    none = make_targets(blank, tiny_train_split, samples=3, n=12)
    assert not none["verified"].any() and np.all(none["valid_candidates"] == 0)
    assert np.all(none["candidate_length"] == -1)
    # still a target for every maze: a shortest route (the one nearest a blank plan)
    assert all(_is_shortest_route(tiny_train_split, i, none["x0"][i]) for i in range(12))
    with pytest.raises(ValueError, match="samples"):
        make_targets(oracle, tiny_train_split, samples=0, n=4)


def test_the_candidates_noise_is_seeded(tiny_train_split):
    seen = []

    def spy(x, t, cond):
        seen.append(x.clone())
        return oracle(x, t, cond)

    make_targets(spy, tiny_train_split, samples=2, n=4, seed=3)
    make_targets(spy, tiny_train_split, samples=2, n=4, seed=3)
    make_targets(spy, tiny_train_split, samples=2, n=4, seed=4)
    assert torch.equal(seen[0], seen[1]) and not torch.allclose(seen[0], seen[2])


def test_save_load_roundtrip_and_bad_files(tmp_path, tiny_train_split):
    tg = make_targets(oracle, tiny_train_split, samples=2, n=8)
    meta = {"teacher_sha256": "ab" * 32, "data": asdict(TINY_DATA)}
    save_targets(tmp_path / "t.npz", tg, meta)
    back, meta_back = load_targets(tmp_path / "t.npz")
    assert meta_back["teacher_sha256"] == "ab" * 32
    assert all(np.array_equal(back[k], tg[k]) for k in tg)
    save_targets(tmp_path / "no_teacher.npz", tg, {"data": asdict(TINY_DATA)})
    with pytest.raises(ValueError, match="not a one-step targets file"):
        load_targets(tmp_path / "no_teacher.npz")
    save_targets(tmp_path / "short.npz", dict(tg, verified=tg["verified"][:3]), meta)
    with pytest.raises(ValueError, match="disagree"):
        load_targets(tmp_path / "short.npz")
    save_targets(tmp_path / "zeros.npz", dict(tg, x0=np.zeros_like(tg["x0"])), meta)
    with pytest.raises(ValueError, match="±1"):
        load_targets(tmp_path / "zeros.npz")


def test_a_fixed_target_replaces_the_rows_own_route():
    # an open 4x4 room: the net commits to one shortest route; a fixed target on another one is charged
    room = torch.zeros(1, 3, 4, 4)
    room[0, 1, 0, 0] = room[0, 2, 3, 3] = 1
    top = -torch.ones(1, 1, 4, 4)
    top[0, 0, 0, :] = 1
    top[0, 0, :, 3] = 1
    bottom = -torch.ones(1, 1, 4, 4)
    bottom[0, 0, :, 0] = 1
    bottom[0, 0, 3, :] = 1

    def committed(x, t, cond):
        return x - top

    g = torch.Generator().manual_seed(0)
    assert float(onestep_loss(committed, room, g)) < 1e-10  # its own route: no loss
    assert float(onestep_loss(committed, room, g, target=top)) < 1e-10
    off = float(onestep_loss(committed, room, g, target=bottom))
    assert off == pytest.approx(float(torch.nn.functional.mse_loss(top, bottom)))
    with pytest.raises(ValueError, match="target must be"):
        onestep_loss(committed, room, g, target=bottom[0])


def test_config_checks():
    for bad in (dict(kind="flow", onestep_targets="t.npz"),
                dict(kind="flow", onestep_fraction=1.0, onestep_targets="t.npz", augment=True, relabel=True),
                dict(kind="flow", onestep_fraction=1.0, onestep_targets="t.npz", couplings="c.npz")):
        with pytest.raises(ValueError):
            TrainConfig(**bad)
    TrainConfig(kind="flow", onestep_fraction=1.0, onestep_targets="t.npz", augment=True)


def test_training_toward_fixed_targets_fits_them_and_checks_their_source(tmp_path, tiny_data_dir, tiny_train_split):
    # targets from a teacher that plans only candidate 0, on the first 32 mazes
    tg = make_targets(FirstCandidateOnly(2), tiny_train_split, samples=2, n=32)
    path = tmp_path / "t.npz"
    save_targets(path, tg, {"teacher_sha256": "cd" * 32, "data": asdict(TINY_DATA)})
    run = tiny_run("flow", steps=40, warmup=0, lr=3e-3, batch_size=16, onestep_fraction=1.0,
                   onestep_loss="hinge", onestep_targets=str(path), onestep_targets_teacher="cd" * 32,
                   augment=True)
    st = train(run, tmp_path / "run", tiny_data_dir, progress=False)
    assert st.step == 40
    saved = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert saved["config"]["train"]["onestep_targets"] == str(path)
    assert "verified best-of-K" in train_data_note({"config": saved["config"]})
    # the one-step plan now agrees with the fixed routes more often than the untrained net's does
    cond = conditions(tiny_train_split, np.arange(16))
    want = torch.from_numpy(tg["x0"][:16, None].astype(np.float32))
    g = torch.Generator().manual_seed(1)
    x1 = torch.randn(16, 1, 8, 8, generator=g)
    with torch.no_grad():
        trained = x1 - st.ema.eval()(x1, torch.ones(16), cond)
        fresh = x1 - train(replace(run, train=replace(run.train, steps=0)), tmp_path / "fresh", tiny_data_dir,
                           progress=False).ema.eval()(x1, torch.ones(16), cond)
    agree = lambda x0: float(((x0 > 0) == (want > 0)).float().mean())  # noqa: E731
    assert agree(trained) > agree(fresh) + 0.05
    # the targets must match the run's teacher and dataset
    wrong_teacher = replace(run, train=replace(run.train, onestep_targets_teacher="ef" * 32))
    with pytest.raises(ValueError, match="teacher"):
        train(wrong_teacher, tmp_path / "wrong", tiny_data_dir, progress=False)
    other = tmp_path / "other.npz"
    save_targets(other, tg, {"teacher_sha256": "cd" * 32, "data": dict(asdict(TINY_DATA), seed=5)})
    with pytest.raises(ValueError, match="another dataset"):
        train(replace(run, train=replace(run.train, onestep_targets=str(other))), tmp_path / "o", tiny_data_dir,
              progress=False)
