"""Training losses for the three model kinds (paper §4.2).

- flow: x_t = (1 - t) x_0 + t x_1, t ~ U[0, 1], MSE to the velocity x_1 - x_0 (eq. 2, 4, 5)
- diff: DDPM ε-prediction, i ~ U{0..T-1}, MSE to ε (eq. 1, 3)
- cnn:  one pass from the condition, binary cross-entropy on the path logits
        (BCE rather than MSE: the output is then a calibrated logit whose sign
        is exactly the paper's "> 0" threshold)
x0: (B, 1, H, W) in {-1, 1}; cond: (B, 3, H, W).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import diffusion, flow

KINDS = ("flow", "diff", "cnn")


def loss_fn(kind: str, model, x0: torch.Tensor, cond: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    b = x0.shape[0]
    if kind == "flow":
        x1 = torch.randn(x0.shape, generator=generator).to(x0)
        t = torch.rand(b, generator=generator).to(x0.device)
        pred = model(flow.interpolate(x0, x1, t), t, cond)
        return F.mse_loss(pred.float(), flow.velocity_target(x0, x1))
    if kind == "diff":
        eps = torch.randn(x0.shape, generator=generator).to(x0)
        i = torch.randint(0, diffusion.T, (b,), generator=generator).to(x0.device)
        pred = model(diffusion.q_sample(x0, eps, i), diffusion.model_time(i), cond)
        return F.mse_loss(pred.float(), eps)
    if kind == "cnn":
        logits = model(torch.zeros_like(x0), torch.zeros(b, device=x0.device), cond)
        return F.binary_cross_entropy_with_logits(logits.float(), (x0 > 0).float())
    raise ValueError(f"model kind must be one of {KINDS}, got {kind!r}")
