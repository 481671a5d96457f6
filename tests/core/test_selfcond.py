"""Self-conditioning (genplanner.selfcond): the x̂_0 input, how a plain net
grows it, how the sampler feeds it and how the flow loss trains it."""
from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from genplanner import exported, flow, selfcond
from genplanner.guidance import Guided
from genplanner.nn.grow import SELF_COND_STEM, load_grown
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import euler_schedule, sample
from test_grow import SHALLOW, randomised
from training.objectives import loss_fn

SC = replace(SHALLOW, self_cond=True)


def batch(b=3, n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    cond = (torch.rand(b, 3, n, n, generator=g) < 0.3).float()
    return torch.randn(b, 1, n, n, generator=g), torch.rand(b, generator=g), cond, g


def test_condition_appends_the_clipped_estimate_or_zeros():
    _, _, cond, g = batch()
    prev = 3 * torch.randn(3, 1, 8, 8, generator=g)
    c = selfcond.condition(cond, prev)
    assert c.shape == (3, 4, 8, 8)
    assert torch.equal(c[:, :3], cond) and torch.equal(c[:, 3:], prev.clamp(-1, 1))
    assert torch.equal(selfcond.condition(cond, None)[:, 3:], torch.zeros(3, 1, 8, 8))
    assert torch.equal(selfcond.strip(c), cond)
    with pytest.raises(ValueError, match="cond must be"):
        selfcond.condition(c, prev)  # already has the fourth channel
    with pytest.raises(ValueError, match="x0_prev must be"):
        selfcond.condition(cond, prev[:2])


def test_a_self_conditioned_net_refuses_the_wrong_number_of_channels():
    x, t, cond, _ = batch()
    sc, plain = UNet(SC).eval(), UNet(SHALLOW).eval()
    with pytest.raises(RuntimeError, match="4 channels"):
        sc(x, t, cond)
    with pytest.raises(RuntimeError, match="3 channels"):
        plain(x, t, selfcond.condition(cond, None))
    assert sc(x, t, selfcond.condition(cond, None)).shape == (3, 1, 8, 8)
    with pytest.raises(ValueError, match="one-shot"):
        replace(SHALLOW, use_x=False, time_embedding=False, self_cond=True)


def test_the_estimate_reaches_the_net():
    x, t, cond, g = batch()
    net = randomised(SC)
    a = net(x, t, selfcond.condition(cond, None))
    b = net(x, t, selfcond.condition(cond, torch.ones(3, 1, 8, 8)))
    assert (a - b).abs().max() > 1e-3


@pytest.mark.parametrize("blocks", [1, 2])
def test_a_plain_net_grows_the_input_at_zero_weight(blocks):
    """Weights without the x̂_0 input load into a self-conditioned net (deeper
    too); it computes the parent's function whatever x̂_0 it is shown."""
    old = randomised(SHALLOW)
    new = UNet(replace(SC, res_blocks=blocks)).eval()
    grown = load_grown(new, old.state_dict())
    assert grown[-1] == SELF_COND_STEM and (len(grown) > 1) == (blocks > 1)
    x, t, cond, g = batch()
    prev = torch.randn(3, 1, 8, 8, generator=g)
    with torch.no_grad():
        torch.testing.assert_close(new(x, t, selfcond.condition(cond, prev)), old(x, t, cond),
                                   rtol=1e-5, atol=1e-6)
    assert torch.count_nonzero(new.stem.weight[:, -1]) == 0
    assert load_grown(UNet(replace(SC, res_blocks=blocks)), new.state_dict()) == []  # the same net as it is


def test_the_attribute_survives_script_and_export(tmp_path):
    path = tmp_path / "sc.pt"
    exported.save(torch.jit.script(randomised(SC)), path)
    assert selfcond.wants(exported.load(path))
    assert not selfcond.wants(torch.jit.script(UNet(SHALLOW)))


class Recorder(torch.nn.Module):
    """v = constant c everywhere; records the x̂_0 channel it is shown."""

    self_cond = True

    def __init__(self, c: float):
        super().__init__()
        self.c, self.seen = c, []

    def forward(self, x, t, cond):
        assert cond.shape[1] == 4
        self.seen.append(cond[:, 3:].clone())
        return torch.full_like(x, self.c)


def test_sample_feeds_each_step_the_previous_estimate():
    """Exact oracle: with v = c, x̂_0 of step k is x_k - t_k c; step k + 1
    is shown it clipped to [-1, 1], step 0 zeros."""
    _, _, cond, g = batch()
    x1 = torch.randn(3, 1, 8, 8, generator=g)
    model = Recorder(0.4)
    steps = 5
    sample("flow", model, cond, steps, x=x1.clone())
    sched = euler_schedule(steps)
    assert len(model.seen) == steps and torch.equal(model.seen[0], torch.zeros_like(x1))
    x = x1.clone()
    for k in range(steps - 1):
        t = sched[k].expand(3)
        x0_hat = flow.x0_estimate(x, torch.full_like(x, 0.4), t)
        torch.testing.assert_close(model.seen[k + 1], x0_hat.clamp(-1, 1))
        x = x + (sched[k + 1] - sched[k]) * 0.4


def test_a_plain_guide_beside_a_self_conditioned_planner_gets_three_channels():
    x, t, cond, _ = batch()
    seen = []

    def guide(x, t, c):
        seen.append(c.shape[1])
        return torch.zeros_like(x)

    planner = Recorder(1.0)
    guided = Guided(planner, guide, 2.0)
    assert selfcond.wants(guided)
    out = guided(x, t, selfcond.condition(cond, None))
    assert seen == [3] and torch.equal(out, torch.full_like(x, 2.0))
    with pytest.raises(ValueError, match="self-conditioned guide"):
        Guided(guide, planner, 2.0)  # the other way round the guide would lack its input


def test_the_flow_loss_shows_half_the_rows_their_own_estimate():
    """The no-gradient pass sees zeros; the trained pass sees its x̂_0 on the
    rows drawn for it and zeros on the others."""
    b = 64
    x0 = torch.where(torch.rand(b, 1, 8, 8) < 0.5, 1.0, -1.0)
    cond = (torch.rand(b, 3, 8, 8) < 0.3).float()
    model = Recorder(0.25)
    loss = loss_fn("flow", model, x0, cond, torch.Generator().manual_seed(0), self_cond=True)
    assert torch.isfinite(loss)
    first, trained = model.seen
    assert torch.equal(first, torch.zeros_like(first)) and 0 < len(first) < b
    shown = trained.flatten(1).abs().sum(1) > 0
    assert int(shown.sum()) == len(first)
    with pytest.raises(ValueError, match="self_cond"):
        loss_fn("diff", model, x0, cond, torch.Generator().manual_seed(0), self_cond=True)


def test_chained_passes_hand_each_pass_the_last_estimate():
    """passes K: k ~ U{1..K} chained passes without gradient, pass j shown pass
    j-1's x̂_0 (x_t - t c, clipped), the trained pass the last one; K = 1 draws the
    same rows and numbers as before."""
    b = 64
    x0 = torch.where(torch.rand(b, 1, 8, 8) < 0.5, 1.0, -1.0)
    cond = (torch.rand(b, 3, 8, 8) < 0.3).float()
    counts = set()
    for seed in range(12):
        model = Recorder(0.25)
        loss_fn("flow", model, x0, cond, torch.Generator().manual_seed(seed), self_cond=True, self_cond_passes=3)
        *chain, trained = model.seen
        counts.add(len(chain))
        assert torch.equal(chain[0], torch.zeros_like(chain[0]))
        for later in chain[1:]:  # each later pass sees the same rows' estimate, not zeros
            assert later.shape == chain[0].shape and later.abs().sum() > 0
        assert int((trained.flatten(1).abs().sum(1) > 0).sum()) == len(chain[0])
    assert counts == {1, 2, 3}
    one, same = Recorder(0.25), Recorder(0.25)
    a = loss_fn("flow", one, x0, cond, torch.Generator().manual_seed(0), self_cond=True)
    c = loss_fn("flow", same, x0, cond, torch.Generator().manual_seed(0), self_cond=True, self_cond_passes=1)
    assert torch.equal(a, c) and all(torch.equal(u, v) for u, v in zip(one.seen, same.seen))


def test_chained_passes_need_a_self_conditioned_flow_net():
    from training.train import RunConfig, TrainConfig, model_config_for
    from training.data import table1_config
    with pytest.raises(ValueError, match="1..8"):
        TrainConfig(self_cond_passes=9)
    with pytest.raises(ValueError, match="flow only"):
        TrainConfig(kind="diff", self_cond_passes=2)
    with pytest.raises(ValueError, match="self-conditioned net"):
        RunConfig(table1_config(8), model_config_for("flow"), TrainConfig(self_cond_passes=2))
    RunConfig(table1_config(8), model_config_for("flow", self_cond=True), TrainConfig(self_cond_passes=2))


def test_a_self_conditioned_net_trains():
    torch.manual_seed(0)
    net = UNet(SC)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(1)
    x0 = torch.where(torch.rand(16, 1, 8, 8, generator=g) < 0.3, 1.0, -1.0)
    cond = (torch.rand(16, 3, 8, 8, generator=g) < 0.3).float()
    losses = []
    for i in range(30):
        loss = loss_fn("flow", net, x0, cond, torch.Generator().manual_seed(i), self_cond=True)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.9 * losses[0]
    assert net.stem.weight.grad[:, -1].abs().sum() > 0  # the x̂_0 input is trained
