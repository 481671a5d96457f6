"""Depth growth (genplanner.nn.grow): a deeper net starts as the same function."""
from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from genplanner.nn.grow import load_grown
from genplanner.nn.unet import UNet, UNetConfig
from test_unet import inputs

SHALLOW = UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,))


def randomised(cfg: UNetConfig, seed: int = 0) -> UNet:
    """A net with every weight random (the zero head too), so nothing is trivially 0."""
    torch.manual_seed(seed)
    net = UNet(cfg).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0, 0.3)
    return net


@pytest.mark.parametrize("blocks", [2, 3])
def test_grown_net_computes_the_same_function(blocks):
    old = randomised(SHALLOW)
    new = UNet(replace(SHALLOW, res_blocks=blocks)).eval()
    grown = load_grown(new, old.state_dict())
    # one new block per level of the encoder and decoder for each extra res block
    # (the middle level keeps its single block), and an attention after each at level 1
    levels = len(SHALLOW.channel_mults) * 2
    n_res = sum(".blocks." in p for p in grown)
    n_attn = sum(".attn." in p for p in grown)
    assert n_res == levels * (blocks - 1)
    assert n_attn == 2 * (blocks - 1)  # down.1 and up.0 are the attention level 1
    x, t, cond = inputs(4, 8)
    with torch.no_grad():
        a, b = old(x, t, cond), new(x, t, cond)
    assert a.abs().mean() > 0.1  # the check below compares real outputs
    torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)
    # the grown net has more parameters, and all old ones are loaded as they were
    old_sd, new_sd = old.state_dict(), new.state_dict()
    assert len(new_sd) > len(old_sd)
    assert all(torch.equal(new_sd[k], v) for k, v in old_sd.items())


def test_grown_net_trains_its_new_blocks():
    old = randomised(SHALLOW)
    new = UNet(replace(SHALLOW, res_blocks=2))
    grown = load_grown(new, old.state_dict())
    x, t, cond = inputs(4, 8)
    new(x, t, cond).pow(2).mean().backward()
    zeroed = dict(new.named_modules())[next(p for p in grown if ".blocks." in p)].conv2
    assert zeroed.weight.grad is not None and zeroed.weight.grad.abs().sum() > 0


def test_same_net_loads_unchanged():
    old = randomised(SHALLOW)
    new = UNet(SHALLOW)
    assert load_grown(new, old.state_dict()) == []
    assert all(torch.equal(new.state_dict()[k], v) for k, v in old.state_dict().items())


@pytest.mark.parametrize("target, message", [
    (replace(SHALLOW, base_channels=16), "only depth can grow"),
    (replace(SHALLOW, channel_mults=(1, 2, 2)), "only growing deeper"),  # another level layout
])
def test_other_changes_are_refused(target, message):
    with pytest.raises(ValueError, match=message):
        load_grown(UNet(target), randomised(SHALLOW).state_dict())


def test_shallower_is_refused():
    deep = randomised(replace(SHALLOW, res_blocks=2))
    with pytest.raises(ValueError, match="only growing deeper"):
        load_grown(UNet(SHALLOW), deep.state_dict())


def test_partial_block_is_refused():
    sd = randomised(replace(SHALLOW, res_blocks=2)).state_dict()
    del sd["down.0.blocks.1.conv2.weight"]
    with pytest.raises(ValueError, match="partly in the weights"):
        load_grown(UNet(replace(SHALLOW, res_blocks=2)), sd)


def test_missing_non_block_weight_is_refused():
    sd = randomised(SHALLOW).state_dict()
    del sd["stem.weight"]
    with pytest.raises(ValueError, match="not part of a level's block"):
        load_grown(UNet(replace(SHALLOW, res_blocks=2)), sd)


def test_new_attention_levels_start_as_the_identity():
    """Attention added at a level that had none (attn_levels (1,) -> (0, 1)),
    together with a deeper net, still computes the parent's function."""
    old = randomised(SHALLOW)
    new = UNet(replace(SHALLOW, res_blocks=2, attn_levels=(0, 1))).eval()
    grown = load_grown(new, old.state_dict())
    # level 0 gains attention after each of its 2 down blocks and 2 up blocks
    assert {p for p in grown if p.startswith(("down.0.attn.", "up.1.attn."))} == {
        "down.0.attn.0", "down.0.attn.1", "up.1.attn.0", "up.1.attn.1"}
    x, t, cond = inputs(4, 8)
    with torch.no_grad():
        a, b = old(x, t, cond), new(x, t, cond)
    assert a.abs().mean() > 0.1
    torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)


def test_attention_is_not_removed_by_growth():
    with pytest.raises(ValueError, match="only growing deeper"):
        load_grown(UNet(replace(SHALLOW, attn_levels=())), randomised(SHALLOW).state_dict())
