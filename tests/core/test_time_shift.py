"""The Euler time shift (genplanner.samplers.schedule_for) and its card field,
read by the one sampling loader (genplanner.guidance.load_planner)."""
from __future__ import annotations

import json
import math

import pytest
import torch

from genplanner import exported
from genplanner.guidance import Guided, card_time_shift, load_planner, with_sampling
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import (check_time_shift, euler_schedule, sample, schedule_for, shift_times,
                                 time_shift)


class Net:
    """A callable model that records the times it is called at."""

    def __init__(self, shift=None):
        self.times = []
        if shift is not None:
            self.time_shift = shift

    def __call__(self, x, t, c):
        self.times.append(float(t[0]))
        return torch.zeros_like(x)


def test_shift_keeps_the_ends_and_is_monotone():
    t = euler_schedule(10)
    for s in (0.5, 1.5, 2.0, 3.0):
        w = shift_times(t, s)
        assert w[0].item() == 1.0 and w[-1].item() == 0.0
        assert bool((w[1:] < w[:-1]).all())
        if s > 1:  # every inner time moves toward the noise end
            assert bool((w[1:-1] > t[1:-1]).all())
        else:
            assert bool((w[1:-1] < t[1:-1]).all())
    assert torch.equal(shift_times(t, 1.0), t)


@pytest.mark.parametrize("s", [1e-3, 0.01, 100.0, 1e3])
def test_extreme_allowed_shifts_keep_the_ends_exactly(s):
    w = shift_times(euler_schedule(10), s)
    assert w[0].item() == 1.0 and w[-1].item() == 0.0 and bool(torch.isfinite(w).all())
    assert bool((w[1:] <= w[:-1]).all())


def test_shift_formula_and_inverse():
    t = torch.tensor([0.25, 0.5, 0.75])
    s = 1.5
    want = [s * v / (1 + (s - 1) * v) for v in t.tolist()]
    assert shift_times(t, s).tolist() == pytest.approx(want, abs=1e-7)
    # shifting by s then by 1/s is the identity (the maps form a group)
    torch.testing.assert_close(shift_times(shift_times(t, s), 1 / s), t, rtol=0, atol=1e-6)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "2", None, True, 1e-17, 1e-4, 1e4, 10**400])
def test_bad_shifts_are_refused(bad):
    with pytest.raises(ValueError, match="time_shift"):
        check_time_shift(bad)


def test_sample_calls_the_model_at_the_shifted_times():
    plain, shifted = Net(), Net(1.5)
    cond = torch.zeros(1, 3, 4, 4)
    sample("flow", plain, cond, 4)
    sample("flow", shifted, cond, 4)
    assert plain.times == pytest.approx([1.0, 0.75, 0.5, 0.25])
    assert shifted.times == pytest.approx([1.0] + [1.5 * v / (1 + 0.5 * v) for v in (0.75, 0.5, 0.25)])
    assert schedule_for("flow", shifted, 4).tolist() == pytest.approx(shifted.times + [0.0])


def test_the_shift_changes_the_plan_of_a_state_dependent_field():
    """Same noise, same net: a nonlinear field integrated on other times gives
    another output (so a shift on the card is not silently ignored)."""
    model = lambda x, t, c: torch.sin(4 * x) + t.reshape(-1, 1, 1, 1)  # noqa: E731
    shifted = lambda x, t, c: model(x, t, c)  # noqa: E731
    shifted.time_shift = 2.0
    x1 = torch.randn(2, 1, 4, 4, generator=torch.Generator().manual_seed(0))
    cond = torch.zeros(2, 3, 4, 4)
    a, _ = sample("flow", model, cond, 5, x=x1.clone())
    b, _ = sample("flow", shifted, cond, 5, x=x1.clone())
    assert not torch.allclose(a, b)


def test_shift_is_refused_for_other_kinds():
    with pytest.raises(ValueError, match="flow models only"):
        schedule_for("diff", Net(1.5), 10)
    assert schedule_for("diff", Net(), 10).shape == (11,)  # no shift: the DDIM schedule as is


def test_card_field():
    assert card_time_shift({"kind": "flow"}) == 1.0
    assert card_time_shift({"kind": "flow", "time_shift": 1.5}) == 1.5
    with pytest.raises(RuntimeError, match="flow models only"):
        card_time_shift({"name": "d", "kind": "diff", "time_shift": 2})
    with pytest.raises(RuntimeError, match="time_shift"):
        card_time_shift({"name": "f", "kind": "flow", "time_shift": -1})
    net = Net()
    assert with_sampling(net, {"kind": "flow"}) is net and time_shift(net) == 1.0
    assert time_shift(with_sampling(net, {"kind": "flow", "time_shift": 3})) == 3.0


def _export(tmp_path, name, card_extra=None):
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=())).eval()
    path = tmp_path / f"{name}.pt"
    exported.save(torch.jit.script(net), path)
    card = {"name": name, "kind": "flow", "grid_size": 8, **(card_extra or {})}
    path.with_suffix(".json").write_text(json.dumps(card))
    return path


def test_load_planner_attaches_the_cards_shift(tmp_path):
    plain, _ = load_planner(_export(tmp_path, "p"))
    assert time_shift(plain) == 1.0
    module, _ = load_planner(_export(tmp_path, "s", {"time_shift": 1.5}))
    assert time_shift(module) == 1.5
    sched = schedule_for("flow", module, 10)
    assert sched.tolist() == pytest.approx(shift_times(euler_schedule(10), 1.5).tolist())
    assert not math.isclose(sched[5].item(), 0.5)


def test_guided_planner_keeps_the_shift_of_its_planner():
    good, guide = Net(1.5), Net()
    g = Guided(good, guide, 2.0, min_steps=3)
    assert time_shift(g) == 1.5
    # a run too short for the guide runs the planner alone, on the shifted times all the same
    cond = torch.zeros(1, 3, 4, 4)
    sample("flow", g, cond, 2)
    assert good.times == pytest.approx([1.0, 1.5 * 0.5 / 1.25]) and guide.times == []
