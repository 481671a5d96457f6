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
