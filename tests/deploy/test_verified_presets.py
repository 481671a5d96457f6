"""bench.verified_presets: verified best-of-K at few steps beside one long sample."""
from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from bench import verified_presets as vp

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("text", ["0x2", "4x0", "4", "ax2", "4x2x1", ""])
def test_bad_presets_are_refused(text):
    with pytest.raises(argparse.ArgumentTypeError):
        vp.parse_preset(text)


def test_presets_parse():
    assert vp.parse_preset("4x2") == vp.Preset(4, 2) and vp.parse_preset("1X10") == vp.Preset(1, 10)
    assert vp.parse_preset("16x2-stop") == vp.Preset(16, 2, early_stop=True)
    assert str(vp.Preset(16, 2, True)) == "16x2-stop"
    assert vp.parse_preset("flow-48-1step:16x1-stop") == vp.Preset(16, 1, True, "flow-48-1step")


def test_writes_one_row_per_preset_with_its_calls(tmp_path, capsys):
    out = tmp_path / "presets.md"
    vp.main(["--model", str(ROOT / "model_store" / "flow-8.pt"), "--mazes", "6", "--presets", "1x2", "8x1",
             "8x1-stop", "--latency-mazes", "2", "--threads", "1", "--out", str(out)])
    text = out.read_text()
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith(("| 1x", "| 8x"))]
    assert [(r[0].strip(), r[1].strip(), r[2].strip()) for r in rows[:2]] == [("1x2", "1.00 (1)", "2.00"),
                                                                              ("8x1", "8.00 (8)", "8.00")]
    assert rows[2][0].strip() == "8x1-stop" and 1.0 <= float(rows[2][1].split()[0]) <= 8.0
    assert "the first 6 of the Table-1 eval split at 8×8" in text and "flow-8" in text
    for r in rows:
        v, sp = (float(c) for c in r[4:6])
        assert 0.0 <= sp <= v <= 100.0
