"""Self-consistent one-step rows: train the flow's call at t = 1, the whole of
the one-step sampler, toward the shortest route its own estimate favours.

At t = 1 the input is pure noise, independent of the plan, so the flow loss
there is minimised by x̂_0 = E[x_0 | maze]: with several equally short routes
that is their average, and thresholding an average leaves gaps where the routes
part (the 48×48 one-step plans fail that way far more often than the 10-step
ones).  A one-step row asks for one of them instead: the net's x̂_0 = x_1 - v
on fresh noise x_1, scored against the shortest route that agrees best with that
same x̂_0 (``genplanner.astar.belief_costs``, as the on-policy rows of
:mod:`training.onpolicy` pick theirs).  Whatever route the net leans to is the
one it is taught, so it can commit to it (its choice may follow the noise, as a
sampler's should) instead of hedging between them.  The target is detached: no
gradient runs through the choice of route.

A self-conditioned net is called as at the first sampling step, with the x̂_0
channel zero (``genplanner.selfcond.condition(cond, None)``).

Two losses (``LOSSES``):
  - ``mse``: the squared error of x̂_0 to the ±1 route mask;
  - ``hinge``: the squared hinge relu(1 - y x̂_0)², y the ±1 target.  It is the
    MSE wherever x̂_0 falls short of its target and zero beyond it.  One step's
    plan is the sign of x̂_0, so a cell already past ±1 on the right side is
    done; the MSE still pulls it back to exactly ±1, which spends the gradient
    on the easy cells (most of the grid) rather than on the cells near zero,
    where the route breaks or gains a branch.

``fail_weight`` = W > 1 counts a row whose own plan (the sign of x̂_0, scored
by ``genplanner.metrics``) is not single-path W times in the batch's mean: a
stub or a gap is a few cells of the grid, so a row's mean over cells barely
tells a failing plan from a clean one.

Tried and refused (docs/experiments/; the git history keeps the code): routes
chosen from a lean over antithetic noises, ties broken by the noise or to the
right, wrong-sign cells weighted, and fixed targets from a teacher's verified
best-of-K.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import flow, selfcond
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan

from .onpolicy import belief_targets

LOSSES = ("mse", "hinge")


def onestep_loss(model, cond: torch.Tensor, generator: torch.Generator,
                 self_cond: bool | None = None, loss: str = "mse", fail_weight: float = 1.0) -> torch.Tensor:
    """The error of the net's one-step plan x̂_0 to the shortest route nearest it
    (module docstring).  cond: (B, 3, H, W) mazes; self_cond: whether ``model``
    takes the x̂_0 channel (default: ask the model); loss: one of ``LOSSES``;
    fail_weight: the weight of a row whose own plan is not single-path (1 = all equal)."""
    if loss not in LOSSES:
        raise ValueError(f"one-step loss must be one of {LOSSES}, got {loss!r}")
    if cond.dim() != 4 or cond.shape[1] != selfcond.COND:
        raise ValueError(f"cond must be (B, {selfcond.COND}, H, W), got {tuple(cond.shape)}")
    check_weight(fail_weight, "fail_weight")
    b, _, h, w = cond.shape
    x1 = torch.randn((b, 1, h, w), generator=generator).to(cond.device)
    t = torch.ones(b, device=cond.device)
    if self_cond is None:
        self_cond = selfcond.wants(model)
    net_cond = selfcond.condition(cond, None) if self_cond else cond
    x0_hat = flow.x0_estimate(x1, model(x1, t, net_cond).float(), t)
    target = belief_targets(cond, x0_hat.detach()).to(device=x0_hat.device, dtype=x0_hat.dtype)
    if loss == "hinge":
        per_cell = F.relu(1 - target * x0_hat).pow(2)
    else:
        per_cell = (x0_hat - target).pow(2)
    if fail_weight == 1:
        return per_cell.mean()
    weights = failing_rows(cond, x0_hat).to(per_cell.device) * (fail_weight - 1) + 1
    return (per_cell.mean(dim=(1, 2, 3)) * weights).sum() / weights.sum()


def check_weight(value, name: str) -> None:
    """ValueError unless ``value`` is a number >= 1 (not a bool, not NaN)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 1:
        raise ValueError(f"{name} must be a number >= 1, got {value!r}")


@torch.no_grad()
def failing_rows(cond: torch.Tensor, plan: torch.Tensor) -> torch.Tensor:
    """(B,) float, 1 where the plan (thresholded at 0, as served) of a maze of
    cond is not single-path by ``genplanner.metrics``, else 0."""
    c = cond[:, :3].detach().cpu().numpy() > 0.5
    p = plan.detach().float().cpu().numpy()[:, 0]
    fails = [not evaluate_plan(Maze.from_masks(*c[i]), p[i]).single_path for i in range(len(p))]
    return torch.tensor(fails, dtype=torch.float32)


__all__ = ["LOSSES", "check_weight", "failing_rows", "onestep_loss"]
