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
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import flow, selfcond

from .onpolicy import belief_targets

LOSSES = ("mse", "hinge")


def onestep_loss(model, cond: torch.Tensor, generator: torch.Generator,
                 self_cond: bool | None = None, loss: str = "mse",
                 target: torch.Tensor | None = None) -> torch.Tensor:
    """The error of the net's one-step plan x̂_0 to the shortest route nearest it
    (module docstring).  cond: (B, 3, H, W) mazes; self_cond: whether ``model``
    takes the x̂_0 channel (default: ask the model); loss: one of ``LOSSES``;
    target: fixed (B, 1, H, W) ±1 routes instead (:mod:`training.distill`: the
    same route whatever the noise)."""
    if loss not in LOSSES:
        raise ValueError(f"one-step loss must be one of {LOSSES}, got {loss!r}")
    if cond.dim() != 4 or cond.shape[1] != selfcond.COND:
        raise ValueError(f"cond must be (B, {selfcond.COND}, H, W), got {tuple(cond.shape)}")
    b, _, h, w = cond.shape
    if target is not None and tuple(target.shape) != (b, 1, h, w):
        raise ValueError(f"target must be (B, 1, H, W) = {(b, 1, h, w)}, got {tuple(target.shape)}")
    x1 = torch.randn((b, 1, h, w), generator=generator).to(cond.device)
    t = torch.ones(b, device=cond.device)
    if self_cond is None:
        self_cond = selfcond.wants(model)
    net_cond = selfcond.condition(cond, None) if self_cond else cond
    x0_hat = flow.x0_estimate(x1, model(x1, t, net_cond).float(), t)
    if target is None:
        target = belief_targets(cond, x0_hat.detach())
    target = target.to(device=x0_hat.device, dtype=x0_hat.dtype)
    if loss == "hinge":
        return F.relu(1 - target * x0_hat).pow(2).mean()
    return F.mse_loss(x0_hat, target)


__all__ = ["LOSSES", "onestep_loss"]
