"""Probability paths: the flow interpolation (genplanner.flow) and the DDPM
schedule (genplanner.diffusion)."""
from __future__ import annotations

import torch

from genplanner import diffusion, flow


def batch(seed=0, b=4, n=6):
    g = torch.Generator().manual_seed(seed)
    x0 = (torch.rand(b, 1, n, n, generator=g) > 0.7).float() * 2 - 1
    x1 = torch.randn(b, 1, n, n, generator=g)
    return x0, x1


def test_interpolate_endpoints():
    x0, x1 = batch()
    b = x0.shape[0]
    assert torch.equal(flow.interpolate(x0, x1, torch.zeros(b)), x0)
    assert torch.equal(flow.interpolate(x0, x1, torch.ones(b)), x1)


def test_interpolate_per_row_time():
    x0, x1 = batch()
    t = torch.tensor([0.0, 0.25, 0.5, 1.0])
    xt = flow.interpolate(x0, x1, t)
    for k in range(4):
        assert torch.equal(xt[k], (1 - t[k]) * x0[k] + t[k] * x1[k])


def test_velocity_and_x0_estimate_invert_the_path():
    x0, x1 = batch()
    t = torch.tensor([0.1, 0.4, 0.7, 1.0])
    v = flow.velocity_target(x0, x1)
    assert torch.equal(v, x1 - x0)
    torch.testing.assert_close(flow.x0_estimate(flow.interpolate(x0, x1, t), v, t), x0,
                               rtol=0, atol=1e-6)


def test_alpha_bar_decreasing_in_unit_interval():
    i = torch.arange(-1, diffusion.T)
    ab = diffusion.alpha_bar(i)
    assert ab.dtype == torch.float32 and ab.shape == (diffusion.T + 1,)
    assert ab[0] == 1.0  # i = -1 is clean data
    assert (ab > 0).all() and (ab <= 1).all()
    assert (ab[1:] < ab[:-1]).all()
    table = diffusion.ALPHA_BAR
    assert table.dtype == torch.float64 and len(table) == diffusion.T
    assert (table[1:] < table[:-1]).all() and table[0] < 1 and table[-1] > 0


def test_alpha_bar_any_shape():
    i = torch.tensor([[0, 999], [-1, 500]])
    ab = diffusion.alpha_bar(i)
    assert ab.shape == (2, 2)
    assert ab[1, 0] == 1.0 and ab[0, 1] == diffusion.alpha_bar(torch.tensor([999]))[0]


def test_model_time():
    assert torch.equal(diffusion.model_time(torch.tensor([-1, 0, 999])),
                       torch.tensor([0.0, 1 / diffusion.T, 1.0]))


def test_q_sample_at_minus_one_is_x0():
    x0, eps = batch(1)
    b = x0.shape[0]
    assert torch.equal(diffusion.q_sample(x0, eps, torch.full((b,), -1)), x0)


def test_q_sample_matches_eq1_per_row():
    x0, eps = batch(2)
    i = torch.tensor([0, 10, 500, 999])
    xi = diffusion.q_sample(x0, eps, i)
    ab = diffusion.alpha_bar(i)
    for k in range(4):
        assert torch.equal(xi[k], ab[k].sqrt() * x0[k] + (1 - ab[k]).sqrt() * eps[k])


def test_ddim_step_with_true_eps():
    x0, eps = batch(3)
    i = torch.tensor([999, 500, 10, 0])
    i_prev = torch.tensor([500, 10, -1, -1])
    xi = diffusion.q_sample(x0, eps, i)
    x_prev, x0_hat = diffusion.ddim_step(xi, eps, i, i_prev, clip_x0=False)
    # rows 1..3: well-conditioned; row 0 divides by sqrt(ᾱ_999) ≈ 5e-5
    torch.testing.assert_close(x0_hat[1:], x0[1:], rtol=0, atol=1e-5)
    torch.testing.assert_close(x_prev[1:], diffusion.q_sample(x0, eps, i_prev)[1:], rtol=0, atol=1e-5)
    torch.testing.assert_close(x0_hat[0], x0[0], rtol=0, atol=2e-2)


def test_ddim_step_clips_x0_hat():
    x = torch.full((1, 1, 2, 2), 5.0)
    eps = torch.zeros_like(x)
    _, x0_hat = diffusion.ddim_step(x, eps, torch.tensor([0]), torch.tensor([-1]))
    assert torch.equal(x0_hat, torch.ones_like(x))
    _, raw = diffusion.ddim_step(x, eps, torch.tensor([0]), torch.tensor([-1]), clip_x0=False)
    assert (raw > 1).all()
