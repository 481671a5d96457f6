"""Learning curves rendered from the cards' training history."""
from __future__ import annotations

import json

from training.curves import curve_rows, render


def test_curves_table_from_card_history(tmp_path):
    card = {"kind": "flow", "grid_size": 16,
            "training": {"steps": 1000, "cpu_hours": 0.5, "threads": 1, "history": [
                {"init_from": "runs/flow-8/last.pt", "seconds": 100.0},
                {"step": 1000, "seconds": 1800.0, "loss": 0.05, "validity": 64.0, "single_path": 50.0},
                {"step": 500, "seconds": 900.0, "loss": 0.07, "validity": 41.0, "single_path": 28.0}]}}
    (tmp_path / "flow-16.json").write_text(json.dumps(card))
    assert [h["step"] for h in curve_rows(card)] == [500, 1000]
    md = render(tmp_path)
    assert "## flow-16" in md and "runs/flow-8/last.pt" in md
    assert "| 500 | 0.250 | 0.0700 | 41.0 | 28.0 |" in md
    assert md.index("| 500 |") < md.index("| 1000 |")


def test_curves_name_every_parent_of_a_grown_run(tmp_path):
    card = {"kind": "flow", "grid_size": 48,
            "training": {"steps": 300, "cpu_hours": 2.0, "threads": 1, "history": [
                {"init_from": "runs/flow-32/last.pt", "seconds": 10.0},
                {"step": 500, "seconds": 1000.0, "loss": 0.05, "validity": 60.0, "single_path": 50.0},
                {"init_from": "model_store/flow-48.pt", "seconds": 1000.0, "grown_blocks": 10},
                {"step": 300, "seconds": 1500.0, "loss": 0.04, "validity": 70.0, "single_path": 60.0}]}}
    (tmp_path / "flow-48.json").write_text(json.dumps(card))
    md = render(tmp_path)
    assert "started from `runs/flow-32/last.pt`" in md
    assert "then from `model_store/flow-48.pt` (10 blocks grown" in md
    assert md.index("| 500 |") < md.index("| 300 |")  # in compute order, across the init row


def test_curves_use_cpu_seconds_where_rows_have_them(tmp_path):
    """Rows with a CPU-time count plot it; older rows fall back to wall seconds × threads."""
    card = {"kind": "flow", "grid_size": 16,
            "training": {"steps": 2000, "cpu_hours": 1.5, "threads": 2, "history": [
                {"step": 500, "seconds": 900.0, "loss": 0.07, "validity": 41.0, "single_path": 28.0},
                {"step": 1000, "seconds": 1800.0, "cpu_seconds": 5400.0, "loss": 0.05,
                 "validity": 64.0, "single_path": 50.0}]}}
    (tmp_path / "flow-16.json").write_text(json.dumps(card))
    md = render(tmp_path)
    assert "| 500 | 0.500 |" in md  # 900 s × 2 threads
    assert "| 1000 | 1.500 |" in md  # the recorded CPU time, not 1800 s × 2
