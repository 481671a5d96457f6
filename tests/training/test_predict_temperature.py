"""training.predict.predict: the starting noise's temperature."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from training.predict import predict


class Still(torch.nn.Module):
    """A flow whose velocity is zero: its one-step plan is its starting noise."""

    def forward(self, x, t, cond):
        return torch.zeros_like(x)


def _arrays(n=3, size=6):
    z = np.zeros((n, size, size), np.uint8)
    start, goal = z.copy(), z.copy()
    start[:, 0, 0] = goal[:, -1, -1] = 1
    return {"walls": z.copy(), "start": start, "goal": goal}


def test_the_noise_is_scaled_and_one_is_the_protocols_draw():
    arrays = _arrays()
    plain = predict("flow", Still(), arrays, steps=1, seed=3)
    assert np.array_equal(predict("flow", Still(), arrays, steps=1, seed=3, temperature=1.0), plain)
    np.testing.assert_allclose(predict("flow", Still(), arrays, steps=1, seed=3, temperature=0.5), plain * 0.5)
    gen = torch.Generator().manual_seed(3)
    np.testing.assert_array_equal(plain, torch.randn(3, 1, 6, 6, generator=gen)[:, 0].numpy())


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, "1"])
def test_a_bad_temperature_is_refused(bad):
    with pytest.raises(ValueError, match="temperature"):
        predict("flow", Still(), _arrays(), steps=1, temperature=bad)
