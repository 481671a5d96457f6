"""DDPM noise schedule (paper eq. 1) with T = 1000 steps, and the DDIM update.

Schedule: cosine (Nichol & Dhariwal 2021), betas clipped at 0.999.  Why: our
images are tiny (8-48 px) and binary in {-1, 1}; under the linear schedule the
signal is gone long before t = T, so most steps (and most few-step DDIM
sub-sequences) are spent on near-pure noise.  The cosine schedule spends the
steps evenly in log-SNR and still ends at (almost) zero SNR, so sampling from
N(0, I) at t = T matches training.

Convention: step i in 0..T-1, ᾱ_i = prod_{j<=i} (1 - β_j); i = -1 means clean
data (ᾱ = 1).  The network sees t = (i + 1) / T in (0, 1].
    x_i = sqrt(ᾱ_i) x_0 + sqrt(1 - ᾱ_i) ε                        (eq. 1)
    x̂_0 = (x_i - sqrt(1 - ᾱ_i) ε_θ) / sqrt(ᾱ_i)                  (eq. 8)
    x_prev = sqrt(ᾱ_prev) x̂_0 + sqrt(1 - ᾱ_prev) ε_θ             (eq. 9, DDIM η = 0)
"""
from __future__ import annotations

import math

import torch

T = 1000


def cosine_alpha_bar(steps: int = T, s: float = 0.008) -> torch.Tensor:
    """(steps,) float64 ᾱ_i for i = 0..steps-1."""
    f = lambda u: math.cos((u / steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    betas = torch.tensor([min(1 - f(i + 1) / f(i), 0.999) for i in range(steps)], dtype=torch.float64)
    return torch.cumprod(1 - betas, dim=0)


ALPHA_BAR = cosine_alpha_bar()
# ᾱ looked up at i + 1, so that i = -1 (clean data) reads 1.0
_TABLE = torch.cat([torch.ones(1, dtype=torch.float64), ALPHA_BAR]).to(torch.float32)


def alpha_bar(i: torch.Tensor) -> torch.Tensor:
    """ᾱ at integer steps i (any shape, long); i = -1 gives 1.0.  float32."""
    return _TABLE.to(i.device)[i.long() + 1]


def snr(i: torch.Tensor) -> torch.Tensor:
    """Signal-to-noise ratio ᾱ_i / (1 - ᾱ_i) at integer steps i (i >= 0).  float32."""
    ab = alpha_bar(i)
    return ab / (1 - ab)


def model_time(i: torch.Tensor) -> torch.Tensor:
    """The network's float time for integer step i: (i + 1) / T."""
    return (i.float() + 1) / T


def _bcast(a: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    return a.to(x.dtype).reshape(-1, *([1] * (x.dim() - 1)))


def q_sample(x0: torch.Tensor, eps: torch.Tensor, i: torch.Tensor) -> torch.Tensor:
    """Forward process x_i (eq. 1) for a (B,) vector of integer steps."""
    ab = _bcast(alpha_bar(i), x0)
    return ab.sqrt() * x0 + (1 - ab).sqrt() * eps


def ddim_step(x: torch.Tensor, eps: torch.Tensor, i: torch.Tensor, i_prev: torch.Tensor,
              clip_x0: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """One deterministic DDIM update from step i to i_prev (< i), per row.

    Returns (x_prev, x̂_0).  clip_x0 clamps x̂_0 to the data range [-1, 1]
    (the data are binary, so nothing valid is lost) and re-derives ε from the
    clipped estimate, which keeps few-step sampling on the data manifold.
    """
    ab = _bcast(alpha_bar(i), x)
    ab_prev = _bcast(alpha_bar(i_prev), x)
    x0_hat = (x - (1 - ab).sqrt() * eps) / ab.sqrt()  # eq. 8
    if clip_x0:
        x0_hat = x0_hat.clamp(-1, 1)
        eps = (x - ab.sqrt() * x0_hat) / (1 - ab).sqrt()
    x_prev = ab_prev.sqrt() * x0_hat + (1 - ab_prev).sqrt() * eps  # eq. 9
    return x_prev, x0_hat
