"""Reflow couplings for few-step FlowPlanners (Liu et al. 2022, "Flow Straight
and Fast": rectified flow, the "reflow" step).

The flow objective pairs each plan x_0 with an *independent* noise x_1, so the
learned ODE curves and one Euler step lands between plans (blurred, invalid).
Reflow trains on pairs (x_1, x_0 = teacher(x_1)) instead: the plan a trained
FlowPlanner's sampler makes from that very noise.  The paths between such
pairs do not cross, the student's flow is straighter, and a single Euler step
follows it more closely.

Here the teacher's plans are *verified*: each train maze draws up to ``tries``
noises; the first whose plan is valid and single-path (:mod:`genplanner.metrics`)
is kept, as (x_1, the plan's cells in {-1, 1}).  Mazes where every try fails
are left out.  The couplings are written to an ``.npz`` with the teacher's
sha256, so a run can tell whether they came from the model it names.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.samplers import initial_noise, sample

from .data import read_npz, write_npz
from .predict import conditions


@torch.inference_mode()
def make_couplings(teacher, arrays: dict[str, np.ndarray], steps: int = 10, tries: int = 4,
                   seed: int = 0, batch_size: int = 100, n: int | None = None) -> dict[str, np.ndarray]:
    """Verified (noise, plan) pairs for the first n mazes of a split.

    Returns ``maze_index`` (K,) int32 rows of ``arrays``, ``x1`` (K, H, W)
    float32 noises, ``x0`` (K, H, W) int8 plans in {-1, 1}, and ``tries_used``
    (K,) int8 (1 = the first noise worked).  Try k of the batch that starts at
    row lo draws the noises of its still-unplanned mazes from a generator seeded
    by (seed, lo, k), so the same teacher, split and seed give the same pairs."""
    if tries < 1:
        raise ValueError(f"tries must be >= 1, got {tries}")
    n = len(arrays["walls"]) if n is None else min(n, len(arrays["walls"]))
    keep_idx, keep_x1, keep_x0, keep_try = [], [], [], []
    for lo in range(0, n, batch_size):
        todo = np.arange(lo, min(n, lo + batch_size))
        for k in range(tries):
            if len(todo) == 0:
                break
            g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, lo, k]).generate_state(1)[0]))
            cond = conditions(arrays, todo)
            x1 = initial_noise(len(todo), cond.shape[2], cond.shape[3], g)
            out, _ = sample("flow", teacher, cond, steps, x=x1.clone())
            out = out[:, 0].float().numpy()
            ok = np.zeros(len(todo), dtype=bool)
            for j, i in enumerate(todo):
                maze = Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])
                m = evaluate_plan(maze, out[j], int(arrays["length"][i]))
                ok[j] = m.validity and m.single_path
            keep_idx.append(todo[ok])
            keep_x1.append(x1[ok, 0].numpy())
            keep_x0.append(np.where(out[ok] > 0, 1, -1).astype(np.int8))
            keep_try.append(np.full(int(ok.sum()), k + 1, dtype=np.int8))
            todo = todo[~ok]
    order = np.argsort(np.concatenate(keep_idx), kind="stable")
    return {"maze_index": np.concatenate(keep_idx).astype(np.int32)[order],
            "x1": np.concatenate(keep_x1).astype(np.float32)[order],
            "x0": np.concatenate(keep_x0)[order],
            "tries_used": np.concatenate(keep_try)[order]}


PAIR_KEYS = ("maze_index", "x1", "x0", "tries_used")


def save_couplings(path: Path, pairs: dict[str, np.ndarray], meta: dict) -> None:
    """The pairs plus ``meta`` (teacher, its sha256, steps, tries, seed, the
    dataset config) in one ``.npz`` (:func:`training.data.write_npz`)."""
    write_npz(path, {k: pairs[k] for k in PAIR_KEYS}, meta)


def load_couplings(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(pairs, meta) as written by :func:`save_couplings`; ValueError when the
    file is not a couplings file or its arrays disagree in length or shape."""
    pairs, meta = read_npz(path)
    missing = [k for k in PAIR_KEYS if k not in pairs]
    if missing or "teacher_sha256" not in meta:
        raise ValueError(f"{path}: not a couplings file (missing {missing or ['teacher_sha256']})")
    k = len(pairs["maze_index"])
    if not (len(pairs["x1"]) == len(pairs["x0"]) == len(pairs["tries_used"]) == k) or pairs["x1"].shape != pairs["x0"].shape:
        raise ValueError(f"{path}: couplings arrays disagree in length or shape")
    return pairs, meta
