"""The Heun sampler (genplanner.samplers.heun_step) and a flow card's
``sampler`` field: exact on straight paths, second order on a curved field,
per-row last steps, the self-conditioning input of its second call, and the
card plumbing (guidance.with_sampling, sampler_for, calls_per_run)."""
from __future__ import annotations

import json

import pytest
import torch

from genplanner import exported, selfcond
from genplanner.guidance import Guided, card_sampler, load_planner, with_sampling
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import (FLOW_SAMPLERS, SAMPLERS, calls_per_run, check_sampler, euler_schedule,
                                 heun_step, sample, sampler_for)


class Field:
    """A callable model that counts its calls; optionally names a sampler."""

    def __init__(self, fn, sampler=None, self_cond=False):
        self.fn, self.calls, self.seen = fn, 0, []
        self.self_cond = self_cond
        if sampler:
            self.flow_sampler = sampler

    def __call__(self, x, t, c):
        self.calls += 1
        self.seen.append((x.shape[0], t.clone(), c.clone()))
        return self.fn(x, t, c)


def x0_x1(seed=0, b=3, n=5):
    g = torch.Generator().manual_seed(seed)
    x0 = (torch.rand(b, 1, n, n, generator=g) > 0.6).float() * 2 - 1
    return x0, torch.randn(b, 1, n, n, generator=g)


@pytest.mark.parametrize("steps", [1, 2, 5, 10])
def test_heun_is_exact_on_the_straight_path_and_counts_its_calls(steps):
    x0, x1 = x0_x1()
    model = Field(lambda x, t, c: (x - x0) / t.reshape(-1, 1, 1, 1), sampler="heun")
    out, traj = sample("flow", model, torch.zeros(3, 3, 5, 5), steps, x=x1.clone(), return_trajectory=True)
    torch.testing.assert_close(out, x0, rtol=0, atol=1e-5)
    assert len(traj) == steps and model.calls == 2 * steps - 1 == calls_per_run("flow", model, steps)


def test_heun_is_second_order_where_euler_is_first():
    # dx/dt = x (a curved field): exact x(0) = x(1) e^-1
    x1 = torch.ones(1, 1, 2, 2)
    exact = x1 * torch.exp(torch.tensor(-1.0))
    errs = {}
    for name in ("euler", "heun"):
        for steps in (8, 16):
            m = Field(lambda x, t, c: x, sampler=name)
            out, _ = sample("flow", m, torch.zeros(1, 3, 2, 2), steps, x=x1.clone())
            errs[name, steps] = float((out - exact).abs().max())
    assert errs["heun", 16] < errs["euler", 16] / 5
    # halving the step: the error falls ~2x for euler; heun's last step is an
    # Euler step of size 1/steps, so its error falls at least as fast
    assert errs["euler", 8] / errs["euler", 16] == pytest.approx(2, rel=0.2)
    assert errs["heun", 8] / errs["heun", 16] > 1.8


def test_rows_at_their_last_step_take_euler_alone():
    x0, x1 = x0_x1(b=4)
    model = Field(lambda x, t, c: torch.full_like(x, 0.5) + t.reshape(-1, 1, 1, 1))
    t = torch.tensor([1.0, 0.5, 0.25, 0.25])
    t_next = torch.tensor([0.5, 0.0, 0.0, 0.125])
    x_next, x0_hat = heun_step(model, x1, torch.zeros(4, 3, 5, 5), t, t_next)
    assert model.calls == 2 and model.seen[1][0] == 4  # one corrector call for the batch
    v = 0.5 + t.reshape(-1, 1, 1, 1)
    dt = (t_next - t).reshape(-1, 1, 1, 1)
    euler = x1 + dt * v
    v2 = 0.5 + t_next.reshape(-1, 1, 1, 1)
    want = torch.where((t_next > 0).reshape(-1, 1, 1, 1), x1 + dt * (v + v2) / 2, euler)
    torch.testing.assert_close(x_next, want)
    # x̂_0: the first call's for the Euler rows, the corrector's for the others
    torch.testing.assert_close(x0_hat[1:3], (x1 - t.reshape(-1, 1, 1, 1) * v)[1:3])
    torch.testing.assert_close(x0_hat[[0, 3]], (euler - t_next.reshape(-1, 1, 1, 1) * v2)[[0, 3]])


def test_the_corrector_of_a_self_conditioned_net_sees_this_steps_estimate():
    x0, x1 = x0_x1(b=2)
    model = Field(lambda x, t, c: torch.zeros_like(x) + 0.3, self_cond=True)
    prev = torch.full((2, 1, 5, 5), 0.7)
    cond = selfcond.condition(torch.zeros(2, 3, 5, 5), prev)
    t, t_next = torch.full((2,), 0.8), torch.full((2,), 0.4)
    heun_step(model, x1, cond, t, t_next)
    first, second = model.seen
    torch.testing.assert_close(first[2][:, 3:], prev)  # the first call: the previous step's x̂_0
    want = (x1 - 0.8 * 0.3).clamp(-1, 1)  # the second: this step's first x̂_0, clipped as selfcond does
    torch.testing.assert_close(second[2][:, 3:], want)
    torch.testing.assert_close(second[2][:, :3], cond[:, :3])


def test_heun_on_a_real_net_matches_a_hand_written_loop():
    torch.manual_seed(0)
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(), self_cond=True)).eval()
    with torch.no_grad():
        net.head.weight.normal_(0, 0.1)
    net.flow_sampler = "heun"
    cond = torch.zeros(2, 3, 8, 8)
    cond[:, 1, 0, 0] = cond[:, 2, -1, -1] = 1
    x1 = torch.randn(2, 1, 8, 8, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        out, _ = sample("flow", net, cond, 4, x=x1.clone())
        sched, x, prev = euler_schedule(4), x1.clone(), None
        for k in range(4):
            t, tn = sched[k].expand(2), sched[k + 1].expand(2)
            v = net(x, t, selfcond.condition(cond, prev))
            prev = x - t.reshape(-1, 1, 1, 1) * v
            xe = x + (tn - t).reshape(-1, 1, 1, 1) * v
            if k < 3:
                v2 = net(xe, tn, selfcond.condition(cond, prev))
                prev = xe - tn.reshape(-1, 1, 1, 1) * v2
                x = x + (tn - t).reshape(-1, 1, 1, 1) * (v + v2) / 2
            else:
                x = xe
    torch.testing.assert_close(out, x)


def test_sampler_names_and_cards():
    assert sampler_for("flow", object()) is SAMPLERS["flow"]
    assert sampler_for("flow", Field(None, sampler="heun")) is FLOW_SAMPLERS["heun"]
    assert sampler_for("diff", Field(None, sampler="heun")) is SAMPLERS["diff"]
    assert check_sampler("diff", "ddim") == "ddim"
    for kind, name in (("diff", "heun"), ("cnn", "euler"), ("flow", "ddim"), ("flow", None), ("nope", "euler")):
        with pytest.raises(ValueError):
            check_sampler(kind, name)
    assert calls_per_run("cnn", object(), 1) == 1 and calls_per_run("diff", object(), 7) == 7
    assert card_sampler({"kind": "flow"}) == "euler" and card_sampler({"kind": "diff"}) == "ddim"
    with pytest.raises(RuntimeError, match="heun"):
        card_sampler({"name": "d", "kind": "diff", "sampler": "heun"})
    with pytest.raises(RuntimeError):
        card_sampler({"name": "f", "kind": "flow", "sampler": "rk4"})
    net = Field(None)
    assert with_sampling(net, {"kind": "flow", "sampler": "euler"}) is net and not hasattr(net, "flow_sampler")
    assert with_sampling(net, {"kind": "flow", "sampler": "heun"}).flow_sampler == "heun"


def test_a_heun_card_loads_as_heun_and_its_guided_planner_keeps_it(tmp_path):
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=())).eval()
    for name, sampler in (("h", "heun"), ("e", "euler")):
        exported.save(torch.jit.script(net), tmp_path / f"{name}.pt")
        (tmp_path / f"{name}.json").write_text(json.dumps({"name": name, "kind": "flow", "grid_size": 8,
                                                            "sampler": sampler}))
    h, _ = load_planner(tmp_path / "h.pt")
    e, _ = load_planner(tmp_path / "e.pt")
    assert sampler_for("flow", h).name == "heun" and sampler_for("flow", e).name == "euler"
    assert sampler_for("flow", Guided(h, e, 2.0)).name == "heun"
    assert sampler_for("flow", Guided(e, h, 2.0)).name == "euler"  # the planner's sampler, not the guide's


def test_eval_rows_name_the_heun_sampler():
    from training.evaluate import guidance_note
    assert guidance_note({"kind": "flow", "sampler": "heun"}, 6) == " (Heun sampler: 11 network calls)"
    assert guidance_note({"kind": "flow", "sampler": "euler"}, 6) == ""
    assert guidance_note({"kind": "diff", "sampler": "ddim"}, 6) == ""
