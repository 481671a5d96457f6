"""The DiffPlanner's per-step ε-loss weighting (training.objectives.diff_weight)."""
from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from genplanner import diffusion
from training.objectives import SNR_TRUNC_CAP, diff_weight, loss_fn
from training.train import TrainConfig


def test_uniform_is_one():
    i = torch.randint(0, diffusion.T, (64,))
    assert torch.equal(diff_weight("uniform", i), torch.ones(64))


def test_snr_trunc_shape_and_mean():
    i = torch.arange(diffusion.T)
    w = diff_weight("snr-trunc", i)
    assert w.mean().item() == pytest.approx(1.0, abs=1e-5)  # normalised over i ~ U{0..T-1}
    assert torch.all(w[1:] >= w[:-1] - 1e-6)  # more weight as the noise grows
    snr = diffusion.snr(i)
    low, high = w[snr > 1], w[snr < 1 / SNR_TRUNC_CAP]
    # flat (x0-weight SNR) at low noise, capped at high noise, a ratio of the cap between
    assert torch.allclose(low, low[0].expand_as(low)) and torch.allclose(high, high[0].expand_as(high))
    assert (high[0] / low[0]).item() == pytest.approx(SNR_TRUNC_CAP, rel=1e-4)
    mid = (snr <= 1) & (snr >= 1 / SNR_TRUNC_CAP)
    assert torch.allclose(w[mid] / low[0], 1 / snr[mid], rtol=1e-4)


def test_unknown_weighting_is_refused():
    with pytest.raises(ValueError, match="diff weighting"):
        diff_weight("bogus", torch.zeros(2, dtype=torch.long))
    with pytest.raises(ValueError, match="diff weighting"):
        TrainConfig(kind="diff", diff_weighting="bogus")
    with pytest.raises(ValueError, match="diff only"):
        TrainConfig(kind="flow", diff_weighting="snr-trunc")


class _ConstEps(torch.nn.Module):
    """Predicts ε̂ = 0 everywhere, so the per-sample loss is mean(ε²)."""
    def forward(self, x, t, cond):
        return torch.zeros_like(x)


def test_loss_applies_the_weights():
    x0 = torch.ones(16, 1, 8, 8)
    cond = torch.zeros(16, 3, 8, 8)
    model = _ConstEps()
    uni = loss_fn("diff", model, x0, cond, torch.Generator().manual_seed(5))
    wtd = loss_fn("diff", model, x0, cond, torch.Generator().manual_seed(5), "snr-trunc")
    # recompute by hand with the same draws (ε first, then i)
    g = torch.Generator().manual_seed(5)
    eps = torch.randn(x0.shape, generator=g)
    i = torch.randint(0, diffusion.T, (16,), generator=g)
    per = eps.pow(2).flatten(1).mean(1)
    assert uni.item() == pytest.approx(per.mean().item(), rel=1e-5)
    assert wtd.item() == pytest.approx((diff_weight("snr-trunc", i) * per).mean().item(), rel=1e-5)
    assert wtd.item() != pytest.approx(uni.item(), rel=1e-3)


def test_weighting_is_saved_in_the_config(tmp_path):
    from dataclasses import asdict
    from training.train import RunConfig
    from tiny_run import tiny_run
    run = tiny_run("diff", steps=1)
    run = replace(run, train=replace(run.train, diff_weighting="snr-trunc"))
    assert RunConfig.from_dict(asdict(run)).train.diff_weighting == "snr-trunc"
