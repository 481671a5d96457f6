"""The exported model file (genplanner.exported): float16 on disk, float32 in use."""
from __future__ import annotations

import pytest
import torch

from genplanner import exported
from genplanner.nn.unet import UNet
from test_unet import TINY, inputs, perturbed


def rounded(net: UNet) -> UNet:
    """A copy of ``net`` whose weights went through float16 and back."""
    copy = UNet(net.cfg).eval()
    copy.load_state_dict({k: v.half().float() for k, v in net.state_dict().items()})
    return copy


def test_float16_file_loads_as_float32_and_computes_with_the_rounded_weights(tmp_path):
    net = perturbed(TINY).eval()
    scripted = torch.jit.script(net)
    path = tmp_path / "m.pt"
    exported.save(scripted, path)
    # neither the scripted module nor the eager net it shares tensors with is rounded
    assert {p.dtype for p in scripted.parameters()} == {torch.float32}
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), perturbed(TINY).state_dict().values()))
    raw = torch.jit.load(str(path))
    assert {p.dtype for p in raw.parameters()} == {torch.float16}
    loaded = exported.load(path)
    assert {p.dtype for p in loaded.parameters()} == {torch.float32}
    assert not loaded.training
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        expected = rounded(net)(x, t, c)
        assert torch.equal(loaded(x, t, c), expected)
        # the rounding is real but small next to the output scale
        diff = (net(x, t, c) - expected).abs().max()
        assert 0 < diff < 1e-2 * expected.abs().max()


def test_float32_file_round_trips_exactly(tmp_path):
    net = perturbed(TINY).eval()
    path = tmp_path / "m.pt"
    exported.save(torch.jit.script(net), path, storage="float32")
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        assert torch.equal(exported.load(path)(x, t, c), net(x, t, c))


def test_a_plain_torchscript_file_loads_too(tmp_path):
    """Models exported before the float16 format are plain float32 TorchScript."""
    net = perturbed(TINY).eval()
    path = tmp_path / "m.pt"
    torch.jit.script(net).save(str(path))
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        assert torch.equal(exported.load(path)(x, t, c), net(x, t, c))


def test_unknown_storage_is_refused(tmp_path):
    with pytest.raises(ValueError, match="storage must be one of"):
        exported.save(torch.jit.script(perturbed(TINY)), tmp_path / "m.pt", storage="int8")
    assert not (tmp_path / "m.pt").exists()
