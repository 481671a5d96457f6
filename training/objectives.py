"""Training losses for the three model kinds (paper §4.2).

- flow: x_t = (1 - t) x_0 + t x_1, t ~ U[0, 1], x_1 fresh noise, MSE to the
        velocity x_1 - x_0 (eq. 2, 4, 5)
- diff: DDPM ε-prediction, i ~ U{0..T-1}, MSE to ε (eq. 1, 3), optionally
        weighted per step (``diff_weight``, below)
- cnn:  one pass from the condition, binary cross-entropy on the path logits
        (BCE rather than MSE: the output is then a calibrated logit whose sign
        is exactly the paper's "> 0" threshold)
x0: (B, 1, H, W) in {-1, 1}; cond: (B, 3, H, W).

A self-conditioned flow net (``genplanner.selfcond``) is trained on both of
its inputs: half the rows (drawn per row) get x̂_0 = x_t - t v from a first
pass without gradient at the same x_t and t; the rest get zeros, as the first
sampling step does.  With ``self_cond_passes`` K > 1 the x̂_0 shown is the last
of k chained passes without gradient (k drawn per batch from 1..K; pass j sees
pass j-1's x̂_0), so the net also learns to mend estimates better than a first
guess, as the sampler's later steps hand it (weight-tied iteration, as in the
recurrent maze solvers of Schwarzschild et al. 2021 and Bansal et al. 2022).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from genplanner import diffusion, flow, selfcond

KINDS = ("flow", "diff", "cnn")
DIFF_WEIGHTINGS = ("uniform", "snr-trunc")
SNR_TRUNC_CAP = 10.0


def diff_weight(weighting: str, i: torch.Tensor) -> torch.Tensor:
    """(B,) per-sample weights of the ε-MSE at integer steps i.

    uniform: 1 (the paper's loss).
    snr-trunc: w_i = clamp(1 / SNR_i, 1, 10), normalised to mean 1 over i ~ U{0..T-1}.
      Why: ‖ε̂ - ε‖² = SNR · ‖x̂₀ - x₀‖², so the plain ε-loss barely charges the
      net for its data estimate at high noise (SNR << 1), the steps where a
      few-step sampler chooses the route.  Weighting by 1/SNR there makes the
      loss an x₀-error (Salimans & Ho's "truncated SNR", max(SNR, 1) · ‖x̂₀ - x₀‖²,
      close to what the flow's velocity loss weighs); the cap of 10 keeps the
      last steps (SNR -> 0, where x̂₀ is ill-posed) from dominating the batch.
    """
    if weighting == "uniform":
        return torch.ones(i.shape, device=i.device)
    if weighting == "snr-trunc":
        return _snr_trunc(i) / _SNR_TRUNC_MEAN
    raise ValueError(f"diff weighting must be one of {DIFF_WEIGHTINGS}, got {weighting!r}")


def _snr_trunc(i: torch.Tensor) -> torch.Tensor:
    return (1 / diffusion.snr(i)).clamp(1, SNR_TRUNC_CAP)


_SNR_TRUNC_MEAN = float(_snr_trunc(torch.arange(diffusion.T)).mean())


def _self_conditioned(model, x_t, t, cond, generator, passes: int = 1) -> torch.Tensor:
    """cond with the x̂_0 channel: the net's own estimate (no gradient) on a
    random half of the rows, zeros on the others; with passes K > 1, the estimate
    of k chained passes, k ~ U{1..K} per batch."""
    prev = torch.zeros_like(x_t)
    rows = (torch.rand(x_t.shape[0], generator=generator) < 0.5).nonzero().reshape(-1).to(x_t.device)
    k = 1 if passes == 1 else int(torch.randint(1, passes + 1, (1,), generator=generator))
    if len(rows):
        with torch.no_grad():
            est = None
            for _ in range(k):
                v = model(x_t[rows], t[rows], selfcond.condition(cond[rows], est)).float()
                est = flow.x0_estimate(x_t[rows], v, t[rows]).to(prev.dtype)
            prev = prev.index_copy(0, rows, est)
    return selfcond.condition(cond, prev)


def loss_fn(kind: str, model, x0: torch.Tensor, cond: torch.Tensor, generator: torch.Generator,
            diff_weighting: str = "uniform", t1_fraction: float = 0.0, self_cond: bool = False,
            self_cond_passes: int = 1) -> torch.Tensor:
    """self_cond: flow only, the net takes x̂_0 as a fourth condition channel
    (the module docstring), from up to ``self_cond_passes`` chained passes; t1_fraction: flow only, the share of rows trained
    at t = 1 exactly (the one-step sampler's only call) rather than at t ~ U[0, 1]."""
    b = x0.shape[0]
    if kind != "flow" and (t1_fraction or self_cond):
        raise ValueError("t1_fraction and self_cond are for the flow objective only")
    if kind == "flow":
        x1 = torch.randn(x0.shape, generator=generator).to(x0)
        t = torch.rand(b, generator=generator)
        if t1_fraction:
            t = torch.where(torch.rand(b, generator=generator) < t1_fraction, torch.ones(b), t)
        t = t.to(x0.device)
        x_t = flow.interpolate(x0, x1, t)
        if self_cond:
            cond = _self_conditioned(model, x_t, t, cond, generator, self_cond_passes)
        pred = model(x_t, t, cond)
        return F.mse_loss(pred.float(), flow.velocity_target(x0, x1))
    if kind == "diff":
        eps = torch.randn(x0.shape, generator=generator).to(x0)
        i = torch.randint(0, diffusion.T, (b,), generator=generator).to(x0.device)
        pred = model(diffusion.q_sample(x0, eps, i), diffusion.model_time(i), cond)
        per_sample = (pred.float() - eps).pow(2).flatten(1).mean(1)
        return (diff_weight(diff_weighting, i) * per_sample).mean()
    if kind == "cnn":
        logits = model(torch.zeros_like(x0), torch.zeros(b, device=x0.device), cond)
        return F.binary_cross_entropy_with_logits(logits.float(), (x0 > 0).float())
    raise ValueError(f"model kind must be one of {KINDS}, got {kind!r}")
