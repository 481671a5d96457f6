"""On-policy rows for the flow objective: train the net on the states its own
Euler sampler reaches, toward the shortest route closest to what it has drawn.

Flow matching trains on x_t = (1 - t) x_0 + t x_1, the straight line between a
plan and fresh noise.  The sampler never sees those states after its first
step: it sees its own iterates, which drift off that line whenever a step
chose badly, and the net has not been taught what to do there (exposure bias,
as in DAgger, Ross et al. 2011).  The 48×48 net's failures look like that: an
invalid plan usually follows a route of its own and misses most of the A*
route's cells, rather than leaving one gap in it.

For an on-policy row, the net (without gradient) runs ``k`` steps of the
sampler from fresh noise, exactly as at sampling (``genplanner.samplers.euler_step``,
the x̂_0 input of self-conditioning from the previous step); the state it
reaches, at time t_k, is the training input.  The target plan x_0* is a
shortest route of the maze, chosen among the shortest ones by the x̂_0 the net
is shown (``genplanner.astar.belief_costs``), so a net that drew one of several
equally short routes is not asked to switch to another.  The velocity target is
the one that points from x_t straight at x_0*: v* = (x_t - x_0*) / t, so that
an Euler step to t' lands on the line between x_0* and the point x_t came from,
and the last step lands on x_0* itself (x̂_0 = x_t - t v* = x_0*).  On the
flow's own line this is the usual target x_1 - x_0.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import selfcond
from genplanner.samplers import euler_schedule, euler_step

from .augment import canonical_paths


def rollout(model, cond: torch.Tensor, x1: torch.Tensor, k: int, steps: int):
    """The sampler's state after ``k`` of ``steps`` Euler steps from noise x1:
    (x_t, t, x0_prev), t of shape (B,), x0_prev the x̂_0 of step k - 1 (None
    when k = 0, as at the first step).  No gradient."""
    if not 0 <= k < steps:
        raise ValueError(f"k must be in 0..{steps - 1}, got {k}")
    sched = euler_schedule(steps).to(cond.device)
    b = cond.shape[0]
    x, x0_prev = x1, None
    with torch.no_grad():
        for i in range(k):
            t, t_next = sched[i].expand(b), sched[i + 1].expand(b)
            x, x0_prev = euler_step(model, x, selfcond.input_for(model, cond, x0_prev), t, t_next)
    return x.float(), sched[k].expand(b).clone(), None if x0_prev is None else x0_prev.float()


def belief_targets(cond: torch.Tensor, belief: torch.Tensor | None) -> torch.Tensor:
    """(B, 1, H, W) in {-1, 1}: per maze of cond (walls, start, goal), the
    shortest route that best agrees with ``belief`` ((B, 1, H, W) plan
    estimates; None = A*'s own tie-break).  ValueError for a row with no route."""
    return canonical_paths(cond, belief)


def velocity_target(x_t: torch.Tensor, x0_star: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """v* = (x_t - x0*) / t: the velocity whose Euler steps run straight from
    x_t to x0* (t > 0; at t = 1 on noise x_1 it is the usual x_1 - x0*)."""
    if not bool((t > 0).all()):
        raise ValueError("on-policy targets need t > 0")
    return (x_t - x0_star) / t.reshape(-1, 1, 1, 1).to(x_t.dtype)


LOSSES = ("velocity", "x0")
STEPS = 10  # the Euler run the states come from: the served default (every on-policy run used it)


def onpolicy_loss(model, rollout_model, cond: torch.Tensor, generator: torch.Generator,
                  steps: int = STEPS, k: int | None = None, self_cond: bool | None = None,
                  space: str = "velocity") -> torch.Tensor:
    """The flow loss on the sampler's own states (module docstring).  cond:
    (B, 3, H, W) mazes; ``rollout_model`` runs the steps without gradient (the
    net being trained, or its EMA copy), ``model`` is trained.  k: the step
    whose state is used (default: drawn uniformly from 0..steps-1 for the
    whole batch; k = 0 is pure noise, the first sampling step).  self_cond:
    whether ``model`` takes the x̂_0 channel (default: ask ``rollout_model``;
    a DDP wrapper does not carry the attribute).  space: "velocity", the MSE
    to v* (the flow's own loss, which weighs a plan error at time t by 1/t²),
    or "x0", the MSE of x̂_0 = x_t - t v to x0* (= t² times the former): the
    sampler's late states are where its plans are most often broken, and in
    velocity space those rows outweigh the rest of the batch many times over."""
    if space not in LOSSES:
        raise ValueError(f"on-policy loss space must be one of {LOSSES}, got {space!r}")
    b, _, h, w = cond.shape
    if k is None:
        k = int(torch.randint(0, steps, (1,), generator=generator))
    x1 = torch.randn((b, 1, h, w), generator=generator).to(cond.device)
    x_t, t, x0_prev = rollout(rollout_model, cond, x1, k, steps)
    x0_star = belief_targets(cond, x0_prev).to(x_t.dtype)
    if self_cond is None:
        self_cond = selfcond.wants(rollout_model)
    net_cond = selfcond.condition(cond, x0_prev) if self_cond else cond
    pred = model(x_t, t, net_cond).float()
    if space == "x0":
        return F.mse_loss(x_t - t.reshape(-1, 1, 1, 1) * pred, x0_star)
    return F.mse_loss(pred, velocity_target(x_t, x0_star, t))


__all__ = ["LOSSES", "STEPS", "rollout", "belief_targets", "velocity_target", "onpolicy_loss"]
