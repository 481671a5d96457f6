"""Autoguidance (genplanner.guidance): the blend, exact on an analytic flow,
and the card-driven loader every sampling caller uses."""
from __future__ import annotations

import hashlib
import json
import math

import pytest
import torch
from torch import nn

from genplanner import exported
from genplanner.guidance import Guided, guide_entry, load_planner
from genplanner.samplers import sample
from test_unet import TINY, inputs, perturbed


class StraightTo(nn.Module):
    """The exact flow velocity towards the constant plan x_0 = value (eq. 4, 7):
    v = (x_t - x_0) / t, so Euler lands on x_0 from any noise."""

    def __init__(self, value: float):
        super().__init__()
        self.value = value

    def forward(self, x_t, t, cond):
        return (x_t - self.value) / t.reshape(-1, 1, 1, 1).clamp_min(1e-6)


def test_weight_one_is_the_planner_and_the_blend_is_linear():
    good, bad = perturbed(TINY, seed=1).eval(), perturbed(TINY, seed=2).eval()
    x, t, c = inputs(3, 8)
    with torch.no_grad():
        g, b = good(x, t, c), bad(x, t, c)
        assert torch.equal(Guided(good, bad, 1.0)(x, t, c), g)
        torch.testing.assert_close(Guided(good, bad, 2.5)(x, t, c), b + 2.5 * (g - b))
        # a net guided by itself is itself, whatever the weight
        torch.testing.assert_close(Guided(good, good, 3.0)(x, t, c), g)


def test_guided_euler_lands_on_the_extrapolated_plan():
    """Velocities towards x_0 = a (planner) and b (guide) blend into the velocity
    towards b + w (a - b), so 10 Euler steps end there exactly."""
    guided = Guided(StraightTo(0.5), StraightTo(-0.25), 3.0)
    cond = torch.zeros(4, 3, 8, 8)
    x, _ = sample("flow", guided, cond, 10, torch.Generator().manual_seed(0))
    torch.testing.assert_close(x, torch.full_like(x, -0.25 + 3.0 * 0.75))


@pytest.mark.parametrize("weight", [0.5, 0.0, -1.0, math.nan])
def test_weights_below_one_are_refused(weight):
    with pytest.raises(ValueError, match="weight"):
        Guided(nn.Identity(), nn.Identity(), weight)


def _store(tmp_path, weight=2.0, with_sha=True):
    good, bad = perturbed(TINY, seed=1).eval(), perturbed(TINY, seed=2).eval()
    (tmp_path / "guides").mkdir()
    exported.save(torch.jit.script(good), tmp_path / "flow-8.pt")
    exported.save(torch.jit.script(bad), tmp_path / "guides" / "flow-8.pt")
    entry = {"guide": "guides/flow-8.pt", "weight": weight}
    if with_sha:
        entry["guide_sha256"] = hashlib.sha256((tmp_path / "guides" / "flow-8.pt").read_bytes()).hexdigest()
    card = {"name": "flow-8", "kind": "flow", "grid_size": 8, "guidance": entry}
    (tmp_path / "flow-8.json").write_text(json.dumps(card))
    return tmp_path / "flow-8.pt"


def test_load_planner_follows_the_card(tmp_path):
    pt = _store(tmp_path)
    model, card = load_planner(pt)
    assert isinstance(model, Guided) and model.weight == 2.0 and guide_entry(card)["guide"] == "guides/flow-8.pt"
    plain, _ = load_planner(pt, guidance=False)
    x, t, c = inputs(2, 8)
    with torch.no_grad():
        g, b = exported.load(pt)(x, t, c), exported.load(tmp_path / "guides" / "flow-8.pt")(x, t, c)
        torch.testing.assert_close(model(x, t, c), b + 2.0 * (g - b))
        assert torch.equal(plain(x, t, c), g)


def test_a_changed_or_missing_guide_is_refused(tmp_path):
    pt = _store(tmp_path)
    guide = tmp_path / "guides" / "flow-8.pt"
    exported.save(torch.jit.script(perturbed(TINY, seed=3).eval()), guide)
    with pytest.raises(RuntimeError, match="guide_sha256"):
        load_planner(pt)
    guide.unlink()
    with pytest.raises(RuntimeError, match="missing"):
        load_planner(pt)
    assert not isinstance(load_planner(pt, guidance=False)[0], Guided)  # the plain net still loads


def test_a_card_without_a_weight_is_refused(tmp_path):
    pt = _store(tmp_path)
    card = json.loads(pt.with_suffix(".json").read_text())
    del card["guidance"]["weight"]
    with pytest.raises(RuntimeError, match="weight"):
        load_planner(pt, card)
