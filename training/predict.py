"""Batched prediction + scoring over a dataset split; shared by the training
loop's periodic check and the evaluation CLI."""
from __future__ import annotations

import numpy as np
import torch

from genplanner.maze import Maze
from genplanner.metrics import PlanMetrics, evaluate_plan
from genplanner.samplers import initial_noise, sample


def conditions(arrays: dict[str, np.ndarray], idx: np.ndarray | slice) -> torch.Tensor:
    """(B, 3, H, W) float condition tensor (walls, start, goal) for rows idx."""
    return torch.from_numpy(np.stack([arrays["walls"][idx], arrays["start"][idx], arrays["goal"][idx]], 1)).float()


def targets(arrays: dict[str, np.ndarray], idx: np.ndarray | slice) -> torch.Tensor:
    """(B, 1, H, W) path maps in {-1, 1}."""
    return torch.from_numpy(arrays["path"][idx][:, None]).float() * 2 - 1


def _device(model) -> torch.device:
    """Where a module's weights are (the training loop's EMA net may be on a
    GPU); the CPU for a plain callable or a module without weights."""
    try:
        return next(model.parameters()).device
    except (AttributeError, StopIteration, TypeError):
        return torch.device("cpu")


@torch.inference_mode()
def predict(kind: str, model, arrays, n: int | None = None, steps: int = 10, seed: int = 0,
            batch_size: int = 100, return_trajectory: bool = False):
    """Raw final outputs (N, H, W) for the first n mazes (and x̂_0 trajectories)."""
    if n is not None and n < 1:
        raise ValueError(f"n (the number of mazes to plan) must be >= 1 or None for all, got {n}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    n = len(arrays["walls"]) if n is None else min(n, len(arrays["walls"]))
    if n == 0:
        raise ValueError("no mazes to plan: the split is empty")
    g = torch.Generator().manual_seed(seed)
    device = _device(model)
    outs, trajs = [], []
    for i in range(0, n, batch_size):
        cond = conditions(arrays, slice(i, min(n, i + batch_size))).to(device)
        b, _, h, w = cond.shape
        x1 = initial_noise(b, h, w, g).to(device)
        x, traj = sample(kind, model, cond, steps, g, x=x1, return_trajectory=return_trajectory)
        outs.append(x[:, 0].float().cpu().numpy())
        if return_trajectory:
            trajs.append(torch.stack(traj, 1)[:, :, 0].float().cpu().numpy())
    out = np.concatenate(outs)
    return (out, np.concatenate(trajs)) if return_trajectory else out


def score(arrays, outputs: np.ndarray) -> list[PlanMetrics]:
    res = []
    for i, out in enumerate(outputs):
        maze = Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])
        res.append(evaluate_plan(maze, out, int(arrays["length"][i])))
    return res
