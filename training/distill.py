"""Fixed one-step targets from a teacher's verified best-of-K plans.

The one-step rows of :mod:`training.onestep` teach the net, for fresh noise
x_1, the shortest route nearest its own x̂_0 *for that noise*.  Where the net
hedges between routes, which route that is depends on small differences in
x̂_0, so the target itself moves with the noise, and a net trained toward a
target that follows the noise keeps an x̂_0 that does too: near zero where the
routes part, a plan that breaks or branches there.

Here the target is fixed per maze instead.  A teacher (by default the served
one-step net itself) samples K candidates for each train maze, candidate i on
symmetry i mod 8 of the maze, as the service's best-of-K does
(:mod:`genplanner.symmetry`), and :func:`genplanner.verifier.best_of` keeps the
best (valid, then single-path, then shortest).  The target is the shortest
route nearest that plan (:func:`training.augment.canonical_paths` with the
plan as belief): a route the teacher can draw, a shortest one (the chosen plan
is one already for all but a few mazes), and the same for every noise the
student is shown, so the student is taught to commit to it.  Mazes where no
candidate is valid still get a target: the route nearest the best-ranked one;
``verified`` says which mazes had a valid, single-path candidate.

The targets are written to an ``.npz`` with the teacher's sha256 and the
dataset config, as reflow couplings are (:mod:`training.reflow`), so a run can
tell whether they came from the model and the split it names.  They are
regenerated from the teacher and seeds, never committed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.samplers import initial_noise, sample
from genplanner.symmetry import from_candidates, to_candidates
from genplanner.verifier import best_of

from .augment import canonical_paths
from .data import read_npz, write_npz
from .predict import conditions

TARGET_KEYS = ("maze_index", "x0", "verified", "valid_candidates", "candidate_length")


@torch.inference_mode()
def make_targets(teacher, arrays: dict[str, np.ndarray], samples: int = 8, steps: int = 1, seed: int = 0,
                 mazes_per_batch: int = 12, n: int | None = None, progress=None) -> dict[str, np.ndarray]:
    """Targets for the first n mazes of a split (module docstring).

    Returns ``maze_index`` (N,) int32, ``x0`` (N, H, W) int8 routes in {-1, 1},
    ``verified`` (N,) bool (the chosen candidate is valid and single-path),
    ``valid_candidates`` (N,) int8 (how many of the K were valid) and
    ``candidate_length`` (N,) int16 (the chosen plan's executable route length,
    -1 when invalid).  The batch starting at row lo draws its noise from a
    generator seeded by (seed, lo), so the same teacher, split and seed give the
    same targets.  progress: an optional callable(done, n)."""
    if samples < 1 or steps < 1 or mazes_per_batch < 1:
        raise ValueError(f"samples, steps and mazes_per_batch must be >= 1, got {samples}, {steps}, {mazes_per_batch}")
    n = len(arrays["walls"]) if n is None else min(n, len(arrays["walls"]))
    if n < 1:
        raise ValueError("no mazes: the split is empty")
    h, w = arrays["walls"].shape[1:]
    x0 = np.empty((n, h, w), dtype=np.int8)
    verified = np.zeros(n, dtype=bool)
    valid = np.zeros(n, dtype=np.int8)
    length = np.full(n, -1, dtype=np.int16)
    for lo in range(0, n, mazes_per_batch):
        rows = np.arange(lo, min(n, lo + mazes_per_batch))
        cond = conditions(arrays, rows)
        cand = torch.cat([to_candidates(c, samples) for c in cond])
        g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, lo]).generate_state(1)[0]))
        out, _ = sample("flow", teacher, cand, steps, x=initial_noise(len(cand), h, w, g))
        out = out.float().reshape(len(rows), samples, 1, h, w)
        chosen = torch.empty(len(rows), 1, h, w)
        for j, i in enumerate(rows):
            back = from_candidates(out[j])[:, 0]
            maze = Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])
            best, metrics, n_valid = best_of(maze, back.numpy(), int(arrays["length"][i]))
            chosen[j, 0] = back[best]
            verified[i] = bool(metrics.validity and metrics.single_path)
            valid[i] = n_valid
            length[i] = metrics.path_length if metrics.validity else -1
        x0[rows] = canonical_paths(cond, chosen)[:, 0].numpy().astype(np.int8)
        if progress is not None:
            progress(int(rows[-1]) + 1, n)
    return {"maze_index": np.arange(n, dtype=np.int32), "x0": x0, "verified": verified,
            "valid_candidates": valid, "candidate_length": length}


def save_targets(path: Path, targets: dict[str, np.ndarray], meta: dict) -> None:
    """The targets plus ``meta`` (teacher, its sha256, samples, steps, seed, the
    dataset config) in one ``.npz`` (:func:`training.data.write_npz`)."""
    write_npz(path, {k: targets[k] for k in TARGET_KEYS}, meta)


def load_targets(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(targets, meta) as written by :func:`save_targets`; ValueError when the
    file is not a targets file, its arrays disagree in length, or a route is
    not a ±1 mask."""
    arrays, meta = read_npz(path)
    missing = [k for k in TARGET_KEYS if k not in arrays]
    if missing or "teacher_sha256" not in meta or "data" not in meta:
        raise ValueError(f"{path}: not a one-step targets file (missing {missing or ['teacher_sha256/data']})")
    k = len(arrays["maze_index"])
    if k == 0 or any(len(arrays[key]) != k for key in TARGET_KEYS) or arrays["x0"].ndim != 3:
        raise ValueError(f"{path}: targets arrays disagree in length or shape (or are empty)")
    if not np.isin(arrays["x0"], (-1, 1)).all():
        raise ValueError(f"{path}: targets must be ±1 route masks")
    return arrays, meta


def summary(targets: dict[str, np.ndarray]) -> dict[str, float]:
    """Share of mazes with a verified candidate, and the mean count of valid candidates."""
    return {"mazes": int(len(targets["maze_index"])),
            "verified": round(100.0 * float(targets["verified"].mean()), 2),
            "mean_valid_candidates": round(float(targets["valid_candidates"].mean()), 3)}


__all__ = ["TARGET_KEYS", "make_targets", "save_targets", "load_targets", "summary"]
