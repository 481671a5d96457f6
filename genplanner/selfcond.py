"""Self-conditioning: the net also sees its own previous estimate of the plan.

Chen, Zhang & Hinton, "Analog Bits: Generating Discrete Data using Diffusion
Models with Self-Conditioning" (ICLR 2023).  A self-conditioned net takes one
more input channel after the condition: x̂_0 of the sampler's previous step
(zeros at the first step).  An iterative planner chooses its route at the
noisy steps, where x_t says little about that choice; with x̂_0 in view a step
can keep or mend the route the previous one drew instead of choosing again.
A sampling step still costs one network call.

Training (:func:`training.objectives.loss_fn`) shows the net both inputs: for
half the rows, a first pass without gradient gives x̂_0 at the same x_t and t,
and the trained pass sees it; the other rows see zeros, as the first sampling
step does.

The extra channel travels as a fourth channel of ``cond``, so every caller
keeps the one signature ``model(x_t, t, cond)``: ``cond`` is (B, 4, H, W) for
a self-conditioned net (walls, start, goal, x̂_0) and (B, 3, H, W) otherwise.
:func:`wants` tells which a model is; :func:`condition` builds its input.
"""
from __future__ import annotations

import torch

COND = 3  # walls, start, goal


def wants(model) -> bool:
    """True for a net (eager, TorchScript or guided) that takes x̂_0 as input."""
    return bool(getattr(model, "self_cond", False))


def condition(cond: torch.Tensor, x0_prev: torch.Tensor | None) -> torch.Tensor:
    """The input of a self-conditioned net: the 3 condition channels, then
    x̂_0 of the previous step clipped to the data range [-1, 1]; ``None`` (the
    first step) gives zeros."""
    if cond.dim() != 4 or cond.shape[1] != COND:
        raise ValueError(f"cond must be (B, {COND}, H, W), got {tuple(cond.shape)}")
    if x0_prev is None:
        x0_prev = torch.zeros_like(cond[:, :1])
    elif x0_prev.shape != cond[:, :1].shape:
        raise ValueError(f"x0_prev must be {tuple(cond[:, :1].shape)}, got {tuple(x0_prev.shape)}")
    return torch.cat([cond, x0_prev.to(cond.dtype).clamp(-1.0, 1.0)], dim=1)


def input_for(model, cond: torch.Tensor, x0_prev: torch.Tensor | None = None) -> torch.Tensor:
    """What ``model`` takes as ``cond`` at a step whose previous x̂_0 is
    ``x0_prev`` (None at the first step): :func:`condition` for a
    self-conditioned model, ``cond`` itself for any other."""
    return condition(cond, x0_prev) if wants(model) else cond


def strip(cond: torch.Tensor) -> torch.Tensor:
    """The 3 condition channels of a (possibly self-conditioned) input, for a
    net that takes no x̂_0 (a guide beside a self-conditioned planner)."""
    return cond[:, :COND]
