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
    assert vp.parse_preset("4x2") == (4, 2) and vp.parse_preset("1X10") == (1, 10)


def test_writes_one_row_per_preset_with_its_calls(tmp_path, capsys):
    out = tmp_path / "presets.md"
    vp.main(["--model", str(ROOT / "model_store" / "flow-8.pt"), "--mazes", "6", "--presets", "1x2", "8x1",
             "--repeats", "1", "--threads", "1", "--out", str(out)])
    text = out.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| 1 ×") or line.startswith("| 8 ×")]
    assert [r.split("|")[1:3] for r in rows] == [[" 1 × 2 ", " 2 "], [" 8 × 1 ", " 8 "]]
    assert "the first 6 of the Table-1 eval split at 8×8" in text and "flow-8" in text
    for r in rows:
        v, sp = (float(c) for c in r.split("|")[3:5])
        assert 0.0 <= sp <= v <= 100.0
