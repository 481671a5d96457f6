"""training.figures draws the paper's Fig. 4/5/6 with the loader it is given
(the evaluation's own, so figures and tables sample alike) and needs nothing
from training.evaluate."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import torch
from PIL import Image

from training.figures import render_all


def _arrays(size: int, n: int = 2) -> dict:
    """n open mazes: start top-left, goal five cells to its right, the path between."""
    walls = np.zeros((n, size, size), np.uint8)
    start, goal, path = walls.copy(), walls.copy(), walls.copy()
    start[:, 0, 0], goal[:, 0, 5], path[:, 0, :6] = 1, 1, 1
    return {"walls": walls, "start": start, "goal": goal, "path": path, "length": np.full(n, 5)}


def _towards_path(x_t, t, cond):  # every kind's net: an output on the start-goal row
    out = -torch.ones_like(x_t)
    out[..., 0, :6] = 1.0
    return out


def test_render_all_uses_the_given_loader(tmp_path):
    asked = []

    def load_model(store, name):
        asked.append(name)
        return None if name.startswith("cnn") else (_towards_path, {"default_steps": 2})

    data = {48: _arrays(48), 32: _arrays(32)}
    written = render_all(tmp_path, data, tmp_path, load_model)
    assert [p.name for p in written] == ["fig4_48.png", "fig5_32.png", "fig6_x0.png"]
    assert asked == ["cnn-48", "diff-48", "flow-48", "cnn-32", "diff-32", "flow-32", "diff-48", "flow-48"]
    tile = 48 * 6 + 4  # 6 px per cell, 4 px padding
    # Fig. 4: a row per maze; columns ground truth, Diff, Flow (no CNN in this store)
    assert Image.open(written[0]).size == (3 * tile + 4, 2 * tile + 4)
    # Fig. 6: rows Diff, Flow; x̂_0 at 5 points of the run
    assert Image.open(written[2]).size == (5 * tile + 4, 2 * tile + 4)


def test_figures_do_not_import_the_evaluation():
    code = "import sys, training.figures; sys.exit('training.evaluate' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
