"""The conditional U-Net (genplanner.nn.unet)."""
from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from genplanner.nn.unet import CONDITIONING, UNet, UNetConfig, check_size
from training.train import model_config_for


def perturbed(cfg: UNetConfig, seed: int = 0) -> UNet:
    """A UNet in eval mode whose zero-initialised head is given random weights,
    so outputs actually depend on the input."""
    torch.manual_seed(seed)
    net = UNet(cfg).eval()
    with torch.no_grad():
        net.head.weight.normal_(0, 0.2)
        net.head.bias.normal_(0, 0.2)
    return net


def inputs(b, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, 1, n, n, generator=g)
    t = torch.rand(b, generator=g)
    walls = (torch.rand(b, 1, n, n, generator=g) < 0.3).float()
    start = torch.zeros(b, 1, n, n)
    goal = torch.zeros(b, 1, n, n)
    for k in range(b):
        start[k, 0, k % n, 0] = 1
        goal[k, 0, n - 1, (k + 1) % n] = 1
    return x, t, torch.cat([walls, start, goal], 1)


TINY = UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,))


@pytest.mark.parametrize("kind", ["flow", "diff", "cnn"])
@pytest.mark.parametrize("size", [8, 16, 32, 48])
def test_output_shape_default_training_config(kind, size):
    cfg = model_config_for(kind)
    check_size(cfg, size, size)  # Table-1 sizes all divide by the factor
    net = UNet(cfg).eval()
    x, t, c = inputs(2, size)
    with torch.no_grad():
        y = net(x, t, c)
    assert y.shape == (2, 1, size, size) and y.dtype == torch.float32


def test_zero_initialised_head_outputs_zero():
    net = UNet(TINY).eval()
    with torch.no_grad():
        assert torch.equal(net(*inputs(1, 8)), torch.zeros(1, 1, 8, 8))


def test_check_size():
    cfg = model_config_for("flow")
    assert cfg.downsample_factor == 8
    with pytest.raises(ValueError, match="12x12.*8"):
        check_size(cfg, 12, 12)
    with pytest.raises(ValueError):
        check_size(cfg, 16, 12)
    check_size(cfg, 16, 24)
    assert TINY.downsample_factor == 2


@pytest.mark.parametrize("kind", ["flow", "cnn"])
def test_torchscript_equals_eager(kind):
    net = perturbed(replace(model_config_for(kind), base_channels=8))
    scripted = torch.jit.script(net)
    x, t, c = inputs(3, 16, seed=1)
    with torch.no_grad():
        eager = net(x, t, c)
        assert eager.abs().max() > 0
        for _ in range(3):  # the profiling executor re-optimises on later calls
            assert torch.equal(scripted(x, t, c), eager)  # same ATen ops, same bits


def test_torchscript_save_load_roundtrip(tmp_path):
    net = perturbed(TINY)
    path = tmp_path / "m.pt"
    torch.jit.script(net).save(str(path))
    loaded = torch.jit.load(str(path))
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        assert torch.equal(loaded(x, t, c), net(x, t, c))


def test_time_and_x_are_used_or_ignored():
    net = perturbed(TINY)
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        y = net(x, t, c)
        assert not torch.equal(net(x, t + 0.3, c), y)
        assert not torch.equal(net(x + 1, t, c), y)
    cnn = perturbed(replace(TINY, time_embedding=False, use_x=False))
    with torch.no_grad():
        y = cnn(x, t, c)
        assert torch.equal(cnn(torch.randn_like(x), torch.rand(2), c), y)
        assert not torch.equal(cnn(x, t, 1 - c), y)


def swap_channels(c, keep):
    """Replace the condition channels *not* in ``keep`` with other content."""
    other = c.clone()
    for ch in range(3):
        if ch not in keep:
            other[:, ch] = torch.roll(c[:, ch], shifts=(2, 3), dims=(1, 2)) + (1 - c[:, ch]) * 0.5
    return other


@pytest.mark.parametrize("conditioning,shown", [("all", (0, 1, 2)), ("walls", (0,)),
                                                ("start_goal", (1, 2)), ("none", ())])
def test_conditioning_ablation_hides_channels(conditioning, shown):
    net = perturbed(replace(TINY, conditioning=conditioning))
    x, t, c = inputs(2, 8, seed=2)
    with torch.no_grad():
        y = net(x, t, c)
        # changing only hidden channels changes nothing
        assert torch.equal(net(x, t, swap_channels(c, shown)), y)
        # changing a shown channel does change the output
        for ch in shown:
            keep = tuple(k for k in range(3) if k != ch)
            assert not torch.equal(net(x, t, swap_channels(c, keep)), y), f"channel {ch} ignored"


def test_conditioning_ablation_survives_torchscript():
    net = perturbed(replace(TINY, conditioning="walls"))
    scripted = torch.jit.script(net)
    x, t, c = inputs(2, 8, seed=3)
    with torch.no_grad():
        assert torch.equal(scripted(x, t, swap_channels(c, (0,))), net(x, t, c))


def test_bad_conditioning():
    with pytest.raises(ValueError, match="conditioning"):
        UNet(replace(TINY, conditioning="goal_only"))
    assert set(CONDITIONING) == {"all", "walls", "start_goal", "none"}


def test_config_roundtrip():
    from dataclasses import asdict
    cfg = model_config_for("cnn", conditioning="walls")
    assert UNetConfig.from_dict(asdict(cfg)) == cfg
    # lists (as after JSON) become tuples again
    d = asdict(cfg)
    d["channel_mults"] = list(d["channel_mults"])
    d["attn_levels"] = list(d["attn_levels"])
    assert UNetConfig.from_dict(d) == cfg


@pytest.mark.parametrize("bad, message", [
    (dict(attn_levels=(4,)), "outside the U-Net's levels 0..3"),
    (dict(attn_levels=(-1,)), "outside"),
    (dict(res_blocks=0), "at least 1"),
])
def test_config_refuses_impossible_shapes(bad, message):
    with pytest.raises(ValueError, match=message):
        UNetConfig(channel_mults=(1, 2, 4, 8), **bad)
