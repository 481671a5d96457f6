"""scripts/weight_mean.py averages the EMA nets of runs from one parent."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location("weight_mean", ROOT / "scripts" / "weight_mean.py")
wm = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(wm)


def ckpt(w: float, cpu: float, steps: int = 0):
    return {"config": {"model": {"x": 1}, "train": {"seed": w}}, "ema": {"w": torch.full((2, 2), w), "n": torch.tensor([steps])},
            "cpu_seconds": cpu, "train_seconds": cpu, "history": [{"seconds": cpu}]}


def test_the_mean_averages_float_weights_and_counts_every_run_beyond_the_parent():
    out = wm.weight_mean([ckpt(1.0, 150.0, 7), ckpt(3.0, 130.0, 9)], parent_cpu_seconds=100.0)
    assert torch.equal(out["ema"]["w"], torch.full((2, 2), 2.0))
    assert out["ema"]["n"].item() == 7  # integer buffers from the first run
    assert out["cpu_seconds"] == 150.0 + 30.0
    assert out["history"] == [{"seconds": 150.0}]


def test_runs_of_other_shapes_or_configs_and_single_runs_are_refused():
    a, b = ckpt(1.0, 1.0), ckpt(1.0, 1.0)
    b["ema"]["w"] = torch.zeros(3, 2)
    with pytest.raises(ValueError, match="w is"):
        wm.weight_mean([a, b], 0.0)
    c = ckpt(1.0, 1.0)
    c["config"] = {"model": {"x": 2}, "train": {"seed": 1.0}}
    with pytest.raises(ValueError, match="model configs"):
        wm.weight_mean([a, c], 0.0)
    with pytest.raises(ValueError, match="at least two"):
        wm.weight_mean([a], 0.0)


def test_the_cli_writes_a_checkpoint(tmp_path):
    import json
    torch.save(ckpt(0.0, 20.0), tmp_path / "a.pt")
    torch.save(ckpt(2.0, 20.0), tmp_path / "b.pt")
    (tmp_path / "p.json").write_text(json.dumps({"training": {"cpu_hours": 10.0 / 3600}}))
    wm.main([str(tmp_path / "a.pt"), str(tmp_path / "b.pt"), "--parent-card", str(tmp_path / "p.json"),
             "--out", str(tmp_path / "m" / "last.pt")])
    out = torch.load(tmp_path / "m" / "last.pt", weights_only=True)
    assert torch.equal(out["ema"]["w"], torch.ones(2, 2)) and out["cpu_seconds"] == 30.0
