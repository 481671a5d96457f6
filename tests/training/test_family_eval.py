"""The maze-families report (training.family_eval) on an oracle planner whose
answer is known: its Euler run lands on +1 on every free cell, so a plan is
valid exactly when start and goal are joined, and single-path exactly when
the free cells are the route itself."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from training import family_eval as FE


class FreeCells(nn.Module):
    """Flow oracle: the velocity of the straight path to x_0 = +1 on free cells, -1 on walls."""

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        x0 = 1.0 - 2.0 * cond[:, :1]
        return (x_t - x0) / t.reshape(-1, 1, 1, 1).clamp_min(1e-6)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("family_store")
    torch.jit.script(FreeCells()).save(str(root / "oracle-16.pt"))
    card = {"name": "oracle-16", "kind": "flow", "grid_size": 16, "sampler": "euler", "default_steps": 3,
            "max_steps": 1000, "config": {"model": {"channel_mults": [1, 2, 4]}}}
    (root / "oracle-16.json").write_text(json.dumps(card))
    return root, card


@pytest.mark.parametrize("canvas", ["model", "fit"])
def test_oracle_scores_are_exact_on_the_maze_as_drawn(store, canvas, tmp_path):
    root, _ = store
    out = tmp_path / "fam"
    rows = FE.run(root, ["oracle-16"], ["dfs", "open"], [(7, 11)], n=6, samples=[1, 3],
                  canvas=canvas, steps=None, out=out)
    by = {(r["family"], r["samples"]): r for r in rows}
    assert {r["canvas"] for r in rows} == {16 if canvas == "model" else 12}
    # a perfect maze's free cells are one tree: always joined; single-path only if the tree is the route
    dfs = FE.split("dfs", 7, 11, 6, tmp_path)
    corridor = [int(d.sum() == l + 1) for d, l in zip(1 - dfs["walls"], dfs["length"])]
    assert by[("dfs", 1)]["validity"] == 100.0 == by[("dfs", 3)]["validity"]
    assert by[("dfs", 1)]["single_path"] == pytest.approx(100.0 * np.mean(corridor))
    assert by[("open", 1)]["validity"] == 100.0 and by[("open", 1)]["single_path"] == 0.0  # open floors
    text = out.with_suffix(".md").read_text()
    assert "## oracle-16, K = 3" in text and "| dfs | 100.0 / " in text
    assert len(json.loads(out.with_suffix(".json").read_text())) == 4


def test_the_report_names_the_command_that_wrote_it(store, tmp_path):
    root, _ = store
    out = tmp_path / "fam"
    assert FE.main(["--store", str(root), "--models", "oracle-16", "--families", "open", "--shapes", "7x9",
                    "--n", "2", "--out", str(out)]) == 0
    assert (f"Command: `python -m training.family_eval --store {root} --models oracle-16 --families open "
            f"--shapes 7x9 --n 2 --out {out}`") in out.with_suffix(".md").read_text()


def test_shapes_and_refusals(store, capsys):
    assert FE.shapes_for(["square", "12x20", "9"]) == [(8, 8), (16, 16), (32, 32), (48, 48), (12, 20), (9, 9)]
    assert FE.split("dfs", 2, 30, 1, None) is None and FE.split("table1", 12, 12, 1, None) is None
    with pytest.raises(SystemExit):
        FE.main(["--n", "0"])
    assert "--n must be >= 1" in capsys.readouterr().err
