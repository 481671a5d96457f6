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

The route can be chosen from a steadier lean (``lean`` = M > 1): the mean of
the net's x̂_0 over M noises, the row's own x_1, then -x_1, then fresh draws in
antithetic pairs (x', -x', ...), all without gradient but the first.  The
row's own x̂_0 follows its noise, and where the net hedges the route nearest it
is a coin toss between the routes it hedges over; the mean over antithetic
noises cancels the part of the lean that is odd in the noise, so the route
taught for a maze moves less with the noise and more with what the net makes
of the maze.  The loss is still on the row's own x̂_0.

Ties can be broken by the row's noise (``tie_noise`` = δ > 0): the route is
chosen from x̂_0 + δ x_1 instead of x̂_0.  Where the one-step plans of the
48×48 student break, it is often at a turn: the route can take either corner
cell of a 2×2 block, the net leaves both near zero (a hedge), and the plan has
a one-cell gap.  With δ x_1 added, a near-tie goes to the corner cell of larger
noise, a rule the net can read off its own input; where x̂_0 is clear (a gap of
about 2 between the cells) a δ well below 1 changes nothing.

Or ties can go right (``tie_right`` = δ > 0): each column further right counts
as δ more belief when the route is chosen (``genplanner.astar.belief_costs``).
Noise or no noise, the one-step net's choice at a turn is a continuous function
of its noise, so between the noises that take one corner and those that take
the other lie noises that take neither: the gap.  A fixed rule makes the turn
the same for every noise, so there is no such boundary to fall into.  Right,
because at the turns of its single-path plans the served 48×48 student takes
the right-hand corner cell about 72 % of the time already.

Or the cells that break the plan can count more (``cell_weight`` = V > 1): a
cell whose sign (the served plan) disagrees with its target counts V times
in its row's mean: the cells that decide whether the plan passes (a gap at a
turn, a stub where another route starts, a stray blob), rather than those on
the right side of 0 but short of the margin.  ``fail_weight`` moves weight
between rows; this moves it inside a row.  A row whose plan is
its route has no such cell, so only failing rows are changed.  Not adopted
(session 53): the wrong-sign cells already carry about 85 % of a failing
row's squared hinge, and from the served student V = 3 and 8 each lost its
gate on 2,000 fresh mazes, V = 8 by more.

Neither tie-break was adopted (session 52, ``docs/results/README.md``): from the served
student, δ = 0.1 and 0.25 by noise and 0.1 and 0.3 to the right each lost its
gate on 2,000 fresh mazes, the larger δ by more.  By noise the turn is still
the noise's, and its one-cell gaps did not fall; to the right they fell a
little, but branches grew.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import flow, selfcond
from genplanner.astar import check_tie_weight
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan

from .onpolicy import belief_targets

LOSSES = ("mse", "hinge")


def onestep_loss(model, cond: torch.Tensor, generator: torch.Generator,
                 self_cond: bool | None = None, loss: str = "mse",
                 target: torch.Tensor | None = None, lean: int = 1,
                 fail_weight: float = 1.0, tie_noise: float = 0.0,
                 tie_right: float = 0.0, cell_weight: float = 1.0) -> torch.Tensor:
    """The error of the net's one-step plan x̂_0 to the shortest route nearest it
    (module docstring).  cond: (B, 3, H, W) mazes; self_cond: whether ``model``
    takes the x̂_0 channel (default: ask the model); loss: one of ``LOSSES``;
    target: fixed (B, 1, H, W) ±1 routes instead (:mod:`training.distill`: the
    same route whatever the noise); lean: how many noises' x̂_0 choose the
    route (module docstring; 1 = the row's own); fail_weight: the weight of a
    row whose own plan is not single-path (module docstring; 1 = all equal);
    tie_noise: δ >= 0, the weight of the row's noise in the choice of route
    (module docstring; 0 = x̂_0 alone); tie_right: δ >= 0, the lean to routes
    further right (module docstring; 0 = none); cell_weight: the weight of a
    cell whose sign disagrees with its target (module docstring; 1 = all
    equal)."""
    if loss not in LOSSES:
        raise ValueError(f"one-step loss must be one of {LOSSES}, got {loss!r}")
    if cond.dim() != 4 or cond.shape[1] != selfcond.COND:
        raise ValueError(f"cond must be (B, {selfcond.COND}, H, W), got {tuple(cond.shape)}")
    b, _, h, w = cond.shape
    if target is not None and tuple(target.shape) != (b, 1, h, w):
        raise ValueError(f"target must be (B, 1, H, W) = {(b, 1, h, w)}, got {tuple(target.shape)}")
    if isinstance(lean, bool) or not isinstance(lean, int) or lean < 1:
        raise ValueError(f"lean must be an integer >= 1, got {lean!r}")
    if lean > 1 and target is not None:
        raise ValueError("lean chooses the row's own route: not with fixed targets")
    check_weight(fail_weight, "fail_weight")
    check_weight(cell_weight, "cell_weight")
    check_tie_weight(tie_noise, "tie_noise")
    check_tie_weight(tie_right, "tie_right")
    if (tie_noise or tie_right) and target is not None:
        raise ValueError("tie_noise and tie_right break ties of the row's own route: not with fixed targets")
    x1 = torch.randn((b, 1, h, w), generator=generator).to(cond.device)
    t = torch.ones(b, device=cond.device)
    if self_cond is None:
        self_cond = selfcond.wants(model)
    net_cond = selfcond.condition(cond, None) if self_cond else cond
    x0_hat = flow.x0_estimate(x1, model(x1, t, net_cond).float(), t)
    if target is None:
        belief = x0_hat.detach()
        if lean > 1:
            belief = belief + _lean_sum(model, x1, t, net_cond, generator, lean - 1)
        belief = belief / lean
        if tie_noise:
            belief = belief + tie_noise * x1
        target = belief_targets(cond, belief, tie_right)
    target = target.to(device=x0_hat.device, dtype=x0_hat.dtype)
    if loss == "hinge":
        per_cell = F.relu(1 - target * x0_hat).pow(2)
    else:
        per_cell = (x0_hat - target).pow(2)
    if cell_weight != 1:
        wrong = ((x0_hat.detach() > 0) != (target > 0)).to(per_cell.dtype)
        per_cell = per_cell * (1 + (cell_weight - 1) * wrong)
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


@torch.no_grad()
def _lean_sum(model, x1: torch.Tensor, t: torch.Tensor, net_cond: torch.Tensor,
              generator: torch.Generator, extra: int) -> torch.Tensor:
    """The sum of the net's x̂_0 over ``extra`` more noises: -x1, then fresh
    antithetic pairs (module docstring)."""
    total = torch.zeros_like(x1)
    noise = x1
    for j in range(extra):
        if j % 2 == 0:
            noise = -noise
        else:
            noise = torch.randn(x1.shape, generator=generator).to(x1.device)
        total += flow.x0_estimate(noise, model(noise, t, net_cond).float(), t)
    return total


__all__ = ["LOSSES", "check_weight", "failing_rows", "onestep_loss"]
