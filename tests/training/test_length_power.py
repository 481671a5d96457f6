"""--length-power: train mazes drawn in proportion to (A* path length)^p."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from training.data import ensure_dataset
from training.evaluate import train_data_note
from training.train import TrainConfig, batch_indices, length_weights, train
from tiny_run import TINY_DATA, tiny_run


def test_power_zero_keeps_the_uniform_draw_bit_for_bit():
    # old runs resume exactly: without weights the rows are the same randint stream
    assert length_weights(np.array([3, 5, 9]), 0.0) is None
    a = batch_indices(torch.Generator().manual_seed(7), 50, 32)
    b = torch.randint(0, 50, (32,), generator=torch.Generator().manual_seed(7))
    assert torch.equal(a, b)


def test_long_mazes_are_drawn_in_proportion_to_their_length():
    lengths = np.array([1] * 90 + [10] * 10)  # 10 long mazes, 10x the weight each
    idx = batch_indices(torch.Generator().manual_seed(0), 100, 20_000, length_weights(lengths, 1.0))
    assert idx.min() >= 0 and idx.max() < 100
    share_long = float((idx >= 90).float().mean())
    assert abs(share_long - 100 / 190) < 0.02  # uniform would give 0.10
    squared = batch_indices(torch.Generator().manual_seed(0), 100, 20_000, length_weights(lengths, 2.0))
    assert float((squared >= 90).float().mean()) > 0.85  # 1000 / 1090


def test_zero_length_rows_keep_a_weight():
    w = length_weights(np.array([0, 4]), 1.0)
    assert torch.all(w > 0)


@pytest.mark.parametrize("bad", [-0.5, 4.5])
def test_power_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="length_power"):
        TrainConfig(kind="flow", length_power=bad)


def test_a_weighted_run_trains_records_the_power_and_differs_from_uniform(tmp_path):
    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    weighted = train(tiny_run("flow", steps=3, length_power=2.0), tmp_path / "w", data_dir, progress=False)
    uniform = train(tiny_run("flow", steps=3), tmp_path / "u", data_dir, progress=False)
    assert weighted.step == 3
    saved = torch.load(tmp_path / "w" / "last.pt", weights_only=True)
    assert saved["config"]["train"]["length_power"] == 2.0
    w, u = weighted.model.state_dict(), uniform.model.state_dict()
    assert any(not torch.equal(w[k], u[k]) for k in w)  # other rows were drawn
    card = {"config": {"data": saved["config"]["data"], "train": saved["config"]["train"]}}
    assert "path length^2" in train_data_note(card)
