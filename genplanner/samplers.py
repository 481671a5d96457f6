"""Samplers (paper §4.3): plain functions of (model, condition, steps, generator).

Every sampler is a pair of pure functions:
  schedule(steps) -> (steps + 1,) float tensor of times, first = noise end
  step(model, x, cond, t, t_next) -> (x_next, x̂_0), with t, t_next of shape (B,)
Because t is per row, one model call can advance rows that are at different
steps of different requests (the service's step-level batching relies on it).

- euler (FlowPlanner): t from 1 to 0 in uniform steps, x <- x + (t_next - t) v  (eq. 6);
- ddim (DiffPlanner): deterministic DDIM over an evenly spaced ("trailing")
  sub-sequence of the T = 1000 DDPM steps, any count from 1 to 1000 (eq. 8, 9)
- one_shot (CNN baseline): a single call, the output is the path logits.

Each kind has its one sampler (``SAMPLERS``).  A Heun step and an Euler time
shift were measured on the flow planners and refused (docs/experiments/).

``model`` is any callable ``model(x_t, t, cond) -> (B, 1, H, W)``: an eager
:class:`~genplanner.nn.unet.UNet` or the exported TorchScript module.  A
self-conditioned model (``genplanner.selfcond``) is handed the previous step's
x̂_0 as a fourth channel of ``cond`` by whoever runs the steps (:func:`sample`,
the service's batcher); the step functions themselves do not change.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from . import diffusion, flow, selfcond

Model = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def euler_schedule(steps: int) -> torch.Tensor:
    if steps < 1:
        raise ValueError(f"Euler steps must be >= 1, got {steps}")
    return torch.linspace(1.0, 0.0, steps + 1)


def euler_step(model: Model, x, cond, t, t_next):
    v = model(x, t, cond).float()
    x0_hat = flow.x0_estimate(x, v, t)  # eq. 7
    x_next = x + (t_next - t).to(x.dtype).reshape(-1, 1, 1, 1) * v  # eq. 6, Δt < 0
    return x_next, x0_hat


def ddim_schedule(steps: int) -> torch.Tensor:
    """Integer DDPM steps (as floats) T-1 > ... > 0-ish, then -1 (clean data).

    Trailing spacing i_k = round(T - k T / S) - 1 always starts at the last
    training step T-1, so even 1 step starts from pure noise.
    """
    if not 1 <= steps <= diffusion.T:
        raise ValueError(f"DDIM steps must be in 1..{diffusion.T}, got {steps}")
    k = torch.arange(steps, dtype=torch.float64)
    idx = torch.round(diffusion.T - k * diffusion.T / steps) - 1
    return torch.cat([idx, torch.tensor([-1.0], dtype=torch.float64)]).float()


def ddim_step(model: Model, x, cond, t, t_next):
    eps = model(x, diffusion.model_time(t), cond).float()
    return diffusion.ddim_step(x, eps, t.long(), t_next.long())


def one_shot_schedule(steps: int) -> torch.Tensor:
    return torch.zeros(2)


def one_shot_step(model: Model, x, cond, t, t_next):
    logits = model(x, t, cond).float()
    return logits, logits


@dataclass(frozen=True)
class Sampler:
    name: str
    schedule: Callable[[int], torch.Tensor]
    step: Callable
    default_steps: int
    max_steps: int


SAMPLERS: dict[str, Sampler] = {  # each kind's sampler
    "flow": Sampler("euler", euler_schedule, euler_step, 10, 1000),
    "diff": Sampler("ddim", ddim_schedule, ddim_step, 10, diffusion.T),
    "cnn": Sampler("one_shot", one_shot_schedule, one_shot_step, 1, 1),
}


def initial_noise(batch: int, height: int, width: int, generator: torch.Generator | None) -> torch.Tensor:
    """x at the noise end, (B, 1, H, W) standard normal, float32 on the CPU."""
    return torch.randn(batch, 1, height, width, generator=generator)


def sample(kind: str, model: Model, cond: torch.Tensor, steps: int,
           generator: torch.Generator | None = None, x: torch.Tensor | None = None,
           return_trajectory: bool = False):
    """Run a whole sampler.  cond: (B, 3, H, W).  Returns (x_final, trajectory)
    where trajectory is a list of per-step x̂_0 (B, 1, H, W) or None.
    Path cells are ``x_final > 0``."""
    sampler = SAMPLERS[kind]
    sched = sampler.schedule(steps).to(cond.device)
    if hasattr(model, "for_steps"):  # a guided planner may guide only runs of enough steps
        model = model.for_steps(steps)
    b, _, h, w = cond.shape
    if x is None:
        x = initial_noise(b, h, w, generator).to(cond.device)
    traj = [] if return_trajectory else None
    x0_hat = None
    for k in range(len(sched) - 1):
        t = sched[k].expand(b)
        t_next = sched[k + 1].expand(b)
        step_cond = selfcond.input_for(model, cond, x0_hat)
        x, x0_hat = sampler.step(model, x, step_cond, t, t_next)
        if traj is not None:
            traj.append(x0_hat)
    return x, traj
