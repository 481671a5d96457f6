"""Best-of-K in the eval CLI (training.evaluate.evaluate, samples > 1): candidate
i is sampled on symmetry i mod 8 of the maze and mapped back before it is
scored (genplanner.symmetry)."""
from __future__ import annotations

import numpy as np
import torch

from training.augment import canonical_paths
from training.data import generate_split, table1_config
from training.evaluate import evaluate


class PlansOnlyFromTheBottomRight(torch.nn.Module):
    """A one-step flow 'planner' that depends on the orientation of the maze:
    where the start lies in the bottom-right quadrant its velocity is
    x − (A* route), so one Euler step from t = 1 lands on the route; elsewhere
    it lands on an empty plan (invalid)."""

    def __init__(self):
        super().__init__()
        self.seen: list[torch.Tensor] = []

    def forward(self, x, t, cond):
        self.seen.append(cond.clone())
        h, w = cond.shape[-2:]
        start = cond[:, 1]
        bottom_right = start[:, h // 2:, w // 2:].flatten(1).amax(1) > 0.5
        target = torch.where(bottom_right[:, None, None, None], canonical_paths(cond[:, :3]),
                             -torch.ones_like(x))
        return x - target


def mazes():
    return generate_split(table1_config(8, seed=5), "eval", workers=1)


def test_best_of_8_finds_the_orientation_the_planner_can_solve_and_maps_its_plan_back():
    arrays = mazes()
    n = 24
    starts = [tuple(np.argwhere(arrays["start"][i])[0]) for i in range(n)]
    solvable_as_given = sum(r >= 4 and c >= 4 for r, c in starts)
    assert 0 < solvable_as_given < n  # the check below can tell the two apart
    model = PlansOnlyFromTheBottomRight()
    one = evaluate("flow", model, arrays, 1, n, samples=1)
    assert one["validity"] == 100.0 * solvable_as_given / n
    # every cell lies in the bottom-right quadrant of one of the four turns, so
    # one of the 8 candidates is solved, and its plan, mapped back, is valid
    # and as short as A* in the maze as given (a plan left turned would not
    # join this maze's start to its goal)
    best = evaluate("flow", model, arrays, 1, n, samples=8)
    assert best["validity"] == 100.0 and best["single_path"] == 100.0 and best["any_valid"] == 100.0
    assert best["length_ratio"] == 1.0
    # the four turns alone (no mirror, which is its own inverse) reach every quadrant too
    assert evaluate("flow", model, arrays, 1, n, samples=4)["validity"] == 100.0


def test_each_maze_gets_its_eight_symmetries_in_one_batch():
    arrays = mazes()
    model = PlansOnlyFromTheBottomRight()
    evaluate("flow", model, arrays, 1, 3, samples=8)
    (cond,) = model.seen  # one call: 3 mazes x 8 candidates
    assert cond.shape[0] == 24
    given = torch.from_numpy(np.stack([arrays["walls"][:3], arrays["start"][:3], arrays["goal"][:3]], 1)).float()
    for i in range(3):
        for k in range(8):
            view = cond[8 * i + k]
            turned = torch.rot90(given[i], k % 4, dims=(1, 2))
            assert torch.equal(view, turned.flip(2) if k >= 4 else turned), (i, k)


def test_eval_cli_writes_the_cnn_best_of_8_table(tmp_path, monkeypatch):
    """``eval --tables verifier-cnn``: one pass per candidate, the 8 symmetries."""
    import argparse
    from dataclasses import replace

    from tiny_run import tiny_run
    from training import evaluate as ev
    from training.export import export
    from training.train import train

    train(tiny_run("cnn", steps=2), tmp_path / "run", tmp_path / "data", progress=False)
    export(tmp_path / "run" / "last.pt", tmp_path / "store", tmp_path / "data", name="cnn-8", eval_mazes=2)

    def fake(cfg, data_dir, workers=None):
        return {"eval": generate_split(replace(cfg, n_train=0, n_eval=4, min_length=1), "eval", workers=1)}

    monkeypatch.setattr(ev, "ensure_dataset", fake)
    args = argparse.Namespace(store=tmp_path / "store", out=tmp_path / "out", tables=["verifier-cnn"], limit=None,
                              sizes=[8], figures=False, seed=0, density=(0.3, 0.3), data_dir=tmp_path / "data",
                              no_guidance=False, kinds=None, steps=None)
    res = ev.run_eval(args)
    row = res["tables"]["verifier-cnn"]["8"]
    assert row["n"] == 4 and row["samples"] == 8 and row["steps"] == 1
    md = (tmp_path / "out" / "tables_verifier-cnn_size8.md").read_text()
    assert "CNN baseline" in md and "| 8×8 |" in md
