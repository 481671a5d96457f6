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


@pytest.mark.parametrize("extra, match", [({"sampler": "heun"}, "sampled with euler"),
                                           ({"time_shift": 1.5}, "time_shift"),
                                           ({"kind": "gan"}, "kind")])
def test_a_card_asking_for_a_removed_or_unknown_sampler_is_refused(tmp_path, extra, match):
    pt = _store(tmp_path)
    card = json.loads(pt.with_suffix(".json").read_text())
    for same in ({"sampler": "euler"}, {"time_shift": 1.0}):  # the defaults, spelled out, still load
        load_planner(pt, {**card, **same})
    with pytest.raises(RuntimeError, match=match):
        load_planner(pt, {**card, **extra})


class Refuses(nn.Module):
    """A guide that must not be called."""

    def forward(self, x_t, t, cond):
        raise AssertionError("the guide was called outside its interval")


def test_outside_the_interval_the_planner_runs_alone():
    good = perturbed(TINY, seed=1).eval()
    x, _, c = inputs(3, 8)
    t = torch.full((3,), 0.8)
    with torch.no_grad():
        assert torch.equal(Guided(good, Refuses(), 3.0, (0.0, 0.5))(x, t, c), good(x, t, c).float())


def test_a_batch_at_mixed_times_is_guided_per_sample():
    """The service batches requests at different steps: each sample is guided
    exactly when its own t lies in the interval (ends included)."""
    good, bad = perturbed(TINY, seed=1).eval(), perturbed(TINY, seed=2).eval()
    x, _, c = inputs(4, 8)
    t = torch.tensor([0.9, 0.5, 0.2, 0.6])
    with torch.no_grad():
        out = Guided(good, bad, 2.0, (0.2, 0.5))(x, t, c)
        g, b = good(x, t, c), bad(x, t, c)
    blend = b + 2.0 * (g - b)
    torch.testing.assert_close(out[1:3], blend[1:3])
    assert torch.equal(out[0], g[0].float()) and torch.equal(out[3], g[3].float())


@pytest.mark.parametrize("interval, last_target", [((0.0, 1.0), -0.25 + 3.0 * 0.75),
                                                    ((0.5, 1.0), 0.5),  # last step (t = 0.1) unguided
                                                    ((0.0, 0.1), -0.25 + 3.0 * 0.75)])
def test_euler_ends_on_the_target_of_its_last_step(interval, last_target):
    """An exact Euler step to t = 0 lands on that step's x_0, whatever came before."""
    guided = Guided(StraightTo(0.5), StraightTo(-0.25), 3.0, interval)
    x, _ = sample("flow", guided, torch.zeros(2, 3, 8, 8), 10, torch.Generator().manual_seed(0))
    torch.testing.assert_close(x, torch.full_like(x, last_target))


@pytest.mark.parametrize("interval", [(0.6, 0.4), (-0.1, 0.5), (0.0, 1.5), (math.nan, 1.0), (0.5,), "ab"])
def test_bad_intervals_are_refused(interval):
    with pytest.raises(ValueError, match="interval"):
        Guided(nn.Identity(), nn.Identity(), 2.0, interval)


def test_load_planner_reads_the_cards_interval(tmp_path):
    pt = _store(tmp_path)
    card = json.loads(pt.with_suffix(".json").read_text())
    assert load_planner(pt, card)[0].lo == 0.0 and load_planner(pt, card)[0].hi == 1.0  # none named: every step
    card["guidance"]["interval"] = [0.0, 0.5]
    model, _ = load_planner(pt, card)
    assert (model.lo, model.hi) == (0.0, 0.5)
    card["guidance"]["interval"] = [0.7, 0.2]
    with pytest.raises(RuntimeError, match="interval"):
        load_planner(pt, card)


def test_runs_shorter_than_min_steps_use_the_planner_alone():
    """With min_steps = 12, a 10-step Euler run ends on the planner's x_0 and a
    12-step run on the guided one; sample() asks the model for its run."""
    guided = Guided(StraightTo(0.5), StraightTo(-0.25), 3.0, min_steps=12)
    assert guided.for_steps(11) is guided.good and guided.for_steps(12) is guided
    cond = torch.zeros(2, 3, 8, 8)
    short, _ = sample("flow", guided, cond, 10, torch.Generator().manual_seed(0))
    long, _ = sample("flow", guided, cond, 12, torch.Generator().manual_seed(0))
    torch.testing.assert_close(short, torch.full_like(short, 0.5))
    torch.testing.assert_close(long, torch.full_like(long, -0.25 + 3.0 * 0.75))


def test_a_batch_of_runs_of_different_lengths_is_guided_per_row():
    good, bad = perturbed(TINY, seed=1).eval(), perturbed(TINY, seed=2).eval()
    guided = Guided(good, bad, 2.0, min_steps=30)
    assert guided.for_rows([50, 30]) is guided and guided.for_rows([10, 29]) is good
    x, t, c = inputs(3, 8)
    with torch.no_grad():
        out = guided.for_rows([10, 50, 29])(x, t, c)
        g, b = good(x, t, c), bad(x, t, c)
    torch.testing.assert_close(out[1], (b + 2.0 * (g - b))[1])
    assert torch.equal(out[0], g[0].float()) and torch.equal(out[2], g[2].float())


@pytest.mark.parametrize("min_steps", [0, -3, 1.5, True, "10"])
def test_bad_min_steps_are_refused(min_steps, tmp_path):
    with pytest.raises(ValueError, match="min_steps"):
        Guided(nn.Identity(), nn.Identity(), 2.0, min_steps=min_steps)
    pt = _store(tmp_path)
    card = json.loads(pt.with_suffix(".json").read_text())
    card["guidance"]["min_steps"] = min_steps
    with pytest.raises(RuntimeError, match="min_steps"):
        load_planner(pt, card)
    card["guidance"]["min_steps"] = 30
    assert load_planner(pt, card)[0].min_steps == 30
