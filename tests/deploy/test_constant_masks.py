"""scripts/constant_masks.py: a full mask is valid in every solvable maze but
never single-path, and a maze with no route is invalid whatever the mask."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location("constant_masks", ROOT / "scripts" / "constant_masks.py")
cm = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(cm)


def _split(walls, starts, goals):
    n, h, w = walls.shape
    start = np.zeros((n, h, w), np.uint8)
    goal = np.zeros((n, h, w), np.uint8)
    for i, (s, g) in enumerate(zip(starts, goals)):
        start[(i, *s)] = 1
        goal[(i, *g)] = 1
    return {"walls": walls.astype(np.uint8), "start": start, "goal": goal}


def test_free_cells_exclude_walls_and_all_cells_do_not():
    walls = np.zeros((4, 4), np.uint8)
    walls[1, 1] = 1
    out = cm.constant_outputs(walls)
    assert (out["all cells"] > 0).all()
    assert (out["free cells"] > 0).sum() == 15 and out["free cells"][1, 1] < 0


def test_full_masks_are_valid_but_not_single_path_and_a_blocked_maze_is_invalid():
    walls = np.zeros((2, 5, 5), np.uint8)
    walls[1, :, 2] = 1  # second maze: a wall column cuts start from goal
    split = _split(walls, [(0, 0), (0, 0)], [(4, 4), (4, 4)])
    rows = cm.score_split(split)
    for name in ("all cells", "free cells"):
        assert rows[name]["n"] == 2
        assert rows[name]["validity"] == 50.0
        assert rows[name]["single_path"] == 0.0
    assert cm.score_split(split, limit=1)["free cells"]["validity"] == 100.0
