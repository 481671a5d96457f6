"""Samplers (genplanner.samplers) against analytic oracles."""
from __future__ import annotations

import pytest
import torch

from genplanner import diffusion
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import SAMPLERS, ddim_schedule, euler_schedule, sample

F32_EPS = torch.finfo(torch.float32).eps


def clean_x0(b=3, n=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, 1, n, n, generator=g) > 0.7).float() * 2 - 1


def cond_for(x0):
    return torch.zeros(x0.shape[0], 3, *x0.shape[2:])


def noise_like(x0, seed=1):
    return torch.randn(x0.shape, generator=torch.Generator().manual_seed(seed))


# ---------------------------------------------------------------- Euler / flow

@pytest.mark.parametrize("steps", [1, 2, 3, 7, 10, 50, 1000])
def test_euler_constant_velocity_lands_on_x0(steps):
    """v(x, t) = x1 - x0 (fixed) is the exact straight path from the noise x1
    at t = 1 to x0 at t = 0; Euler is exact for any step count."""
    x0 = clean_x0()
    x1 = noise_like(x0)
    model = lambda x, t, c: x1 - x0  # noqa: E731
    out, traj = sample("flow", model, cond_for(x0), steps, x=x1.clone(), return_trajectory=True)
    # exact up to float32 rounding, which accumulates by one ulp of |v| a step
    tol = max(1e-5, steps * F32_EPS * float((x1 - x0).abs().max()))
    torch.testing.assert_close(out, x0, rtol=0, atol=tol)
    assert len(traj) == steps
    for x0_hat in traj:  # eq. 7 on the exact path recovers x0 at every step
        torch.testing.assert_close(x0_hat, x0, rtol=0, atol=tol)


@pytest.mark.parametrize("steps", [1, 4, 10, 100])
def test_euler_state_dependent_field_is_integrated_exactly(steps):
    """v(x, t) = (x - x0) / t is the same straight path written as a field of x:
    x_t = x0 + t (x1 - x0).  One Euler step from t to t' gives
    x0 + t' (x1 - x0) exactly, so the sampler must use the current x and t."""
    x0 = clean_x0(seed=4)
    x1 = noise_like(x0, seed=5)
    model = lambda x, t, c: (x - x0) / t.reshape(-1, 1, 1, 1)  # noqa: E731
    out, traj = sample("flow", model, cond_for(x0), steps, x=x1.clone(), return_trajectory=True)
    torch.testing.assert_close(out, x0, rtol=0, atol=1e-5)
    assert len(traj) == steps


def test_euler_schedule():
    assert torch.equal(euler_schedule(4), torch.tensor([1.0, 0.75, 0.5, 0.25, 0.0]))
    assert euler_schedule(1).tolist() == [1.0, 0.0]


# ---------------------------------------------------------------- DDIM / diffusion

def true_eps_model(x0):
    """The exact ε of x_i for a known x0 (inverts eq. 1), as the network would
    be called: with the float time t = (i + 1) / T."""
    def model(x, t, c):
        i = torch.round(t * diffusion.T).long() - 1
        ab = diffusion.alpha_bar(i).double().reshape(-1, 1, 1, 1)
        return ((x.double() - ab.sqrt() * x0.double()) / (1 - ab).sqrt()).float()
    return model


@pytest.mark.parametrize("steps", [1, 2, 10, 1000])
def test_ddim_with_true_eps_returns_x0(steps):
    x0 = clean_x0()
    x1 = noise_like(x0)
    out, traj = sample("diff", true_eps_model(x0), cond_for(x0), steps, x=x1.clone(),
                       return_trajectory=True)
    assert len(traj) == steps
    # The first step starts at i = 999, where x̂_0 divides float32 rounding of
    # x by sqrt(ᾱ_999) ≈ 5e-5; every later estimate is well conditioned.
    first_tol = 4 * F32_EPS * float(x1.abs().max()) / float(diffusion.alpha_bar(torch.tensor(999)).sqrt())
    torch.testing.assert_close(traj[0], x0, rtol=0, atol=first_tol)
    tol = first_tol if steps == 1 else 1e-5
    torch.testing.assert_close(out, x0, rtol=0, atol=tol)
    torch.testing.assert_close(traj[-1], x0, rtol=0, atol=tol)


def test_ddim_true_eps_non_binary_x0_without_clipping_effects():
    # x0 strictly inside (-1, 1): clipping must not change the answer
    x0 = torch.rand(2, 1, 4, 4, generator=torch.Generator().manual_seed(7)) * 1.6 - 0.8
    out, _ = sample("diff", true_eps_model(x0), cond_for(x0), 10, x=noise_like(x0))
    torch.testing.assert_close(out, x0, rtol=0, atol=1e-5)


@pytest.mark.parametrize("steps", [1, 2, 3, 7, 10, 50, 333, 999, 1000])
def test_ddim_schedule_properties(steps):
    s = ddim_schedule(steps)
    assert s.shape == (steps + 1,)
    assert s[0] == diffusion.T - 1 and s[-1] == -1
    assert (s[1:] < s[:-1]).all()
    assert torch.equal(s, s.round())  # integer DDPM steps
    assert (s[:-1] >= 0).all()


def test_ddim_schedule_all_counts_and_full():
    for steps in range(1, diffusion.T + 1):
        s = ddim_schedule(steps)
        assert len(s) == steps + 1 and s[0] == 999 and s[-1] == -1 and (s[1:] < s[:-1]).all()
    assert torch.equal(ddim_schedule(1000), torch.arange(999, -2, -1).float())
    assert ddim_schedule(1).tolist() == [999.0, -1.0]


@pytest.mark.parametrize("steps", [0, -1, 1001])
def test_ddim_schedule_rejects(steps):
    with pytest.raises(ValueError, match=str(steps)):
        ddim_schedule(steps)


# ---------------------------------------------------------------- shared contract

def tiny_unet(seed=0, **kw):
    torch.manual_seed(seed)
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,), **kw)).eval()
    with torch.no_grad():  # the zero-initialised head would make every output 0
        net.head.weight.normal_(0, 0.1)
        net.head.bias.fill_(0.05)
    return net


def random_cond(b, n, seed=3):
    g = torch.Generator().manual_seed(seed)
    walls = (torch.rand(b, 1, n, n, generator=g) < 0.3).float()
    start = torch.zeros(b, 1, n, n)
    goal = torch.zeros(b, 1, n, n)
    start[:, 0, 0, 0] = 1
    goal[:, 0, -1, -1] = 1
    return torch.cat([walls, start, goal], 1)


def analytic_model(x, t, c):
    """A model whose output depends on x, the per-row t and the condition."""
    return torch.sin(3 * x) * t.reshape(-1, 1, 1, 1) + c[:, :1] - 0.5 * c[:, 1:2]


@pytest.mark.parametrize("kind", ["flow", "diff"])
def test_rows_at_different_times_match_rows_alone(kind):
    """One batched step over rows at different steps == each row stepped alone."""
    sampler = SAMPLERS[kind]
    sched = sampler.schedule(10)
    ks = [0, 3, 9]
    t = torch.stack([sched[k] for k in ks])
    t_next = torch.stack([sched[k + 1] for k in ks])
    x = torch.randn(3, 1, 8, 8, generator=torch.Generator().manual_seed(0))
    cond = random_cond(3, 8)
    for model, exact in ((analytic_model, True), (tiny_unet(), False)):
        with torch.no_grad():
            xb, x0b = sampler.step(model, x, cond, t, t_next)
            for r in range(3):
                xr, x0r = sampler.step(model, x[r:r + 1], cond[r:r + 1], t[r:r + 1], t_next[r:r + 1])
                if exact:
                    assert torch.equal(xb[r:r + 1], xr) and torch.equal(x0b[r:r + 1], x0r)
                else:  # a conv over a batch may round differently from batch 1
                    torch.testing.assert_close(xb[r:r + 1], xr, rtol=0, atol=1e-5)
                    torch.testing.assert_close(x0b[r:r + 1], x0r, rtol=0, atol=1e-5)


@pytest.mark.parametrize("kind", ["flow", "diff", "cnn"])
def test_fixed_seed_gives_identical_output(kind):
    net = tiny_unet(use_x=kind != "cnn", time_embedding=kind != "cnn")
    cond = random_cond(2, 8)
    with torch.no_grad():
        a, ta = sample(kind, net, cond, 5, torch.Generator().manual_seed(42), return_trajectory=True)
        b, tb = sample(kind, net, cond, 5, torch.Generator().manual_seed(42), return_trajectory=True)
        c, _ = sample(kind, net, cond, 5, torch.Generator().manual_seed(43))
    assert torch.equal(a, b)
    assert all(torch.equal(u, v) for u, v in zip(ta, tb))
    if kind != "cnn":  # the CNN ignores the noise
        assert not torch.equal(a, c)


@pytest.mark.parametrize("kind,steps,expected", [("flow", 6, 6), ("diff", 4, 4), ("diff", 1, 1),
                                                  ("cnn", 1, 1), ("cnn", 10, 1)])
def test_return_trajectory_one_x0_per_step(kind, steps, expected):
    net = tiny_unet(use_x=kind != "cnn", time_embedding=kind != "cnn")
    cond = random_cond(2, 8)
    with torch.no_grad():
        out, traj = sample(kind, net, cond, steps, torch.Generator().manual_seed(0), return_trajectory=True)
        out2, none = sample(kind, net, cond, steps, torch.Generator().manual_seed(0))
    assert none is None and torch.equal(out, out2)
    assert out.shape == (2, 1, 8, 8)
    assert len(traj) == expected
    assert all(x.shape == (2, 1, 8, 8) for x in traj)


def test_trajectory_is_the_step_x0_estimates():
    # flow: x̂_0 at step k is x_k - t_k v (eq. 7); recompute it step by step
    x1 = torch.randn(1, 1, 4, 4, generator=torch.Generator().manual_seed(0))
    cond = torch.zeros(1, 3, 4, 4)
    _, traj = sample("flow", analytic_model, cond, 4, x=x1.clone(), return_trajectory=True)
    x = x1.clone()
    for k, t in enumerate(euler_schedule(4)[:-1]):
        tt = t.reshape(1)
        v = analytic_model(x, tt, cond)
        assert torch.equal(traj[k], x - t * v)
        x = x - 0.25 * v


def test_cnn_one_shot_returns_logits():
    net = tiny_unet(use_x=False, time_embedding=False)
    cond = random_cond(2, 8)
    with torch.no_grad():
        out, _ = sample("cnn", net, cond, 1, torch.Generator().manual_seed(0))
        direct = net(torch.zeros(2, 1, 8, 8), torch.zeros(2), cond)
    assert torch.equal(out, direct)
