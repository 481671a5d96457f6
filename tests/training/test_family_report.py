"""docs/results/families.md is composed from family_eval's JSON rows (training.family_report)."""
from __future__ import annotations

import json

import pytest

from training import family_report as FR


def row(model, family, h, w, k, n, v, sp, lr=1.0, br=0.5, command="python -m training.family_eval X"):
    return {"model": model, "family": family, "height": h, "width": w, "samples": k, "n": n, "validity": v,
            "single_path": sp, "length_ratio": lr, "branch_rate": br, "canvas": 48, "command": command}


def test_tables_by_k_and_shape_keep_the_larger_measurement_and_list_their_commands(tmp_path):
    a, b = tmp_path / "families_a.json", tmp_path / "families_b.json"
    a.write_text(json.dumps([row("flow-48", "dfs", 48, 48, 1, 30, 3.3, 3.3, command="cmd-a"),
                             row("flow-48", "table1", 48, 48, 1, 30, 98.0, 97.0, command="cmd-a"),
                             row("cnn-48", "dfs", 48, 48, 1, 30, 0.0, 0.0, lr=None, command="cmd-a")]))
    b.write_text(json.dumps([row("flow-48", "dfs", 48, 48, 1, 100, 5.0, 4.0, command="cmd-b"),
                             row("flow-8", "open", 8, 8, 8, 10, 100.0, 90.0, command="cmd-b")]))
    out = tmp_path / "families.md"
    assert FR.main([str(a), str(b), "--out", str(out)]) == 0
    text = out.read_text()
    s48 = text[text.index("## 48x48, one sample"):text.index("## 8x8, verified best-of-8")]
    assert "| family | `cnn-48` | `flow-48` |" in s48
    assert "| dfs | 0.0 / 0.0 (30) · - · 0.50 | 5.0 / 4.0 (100) · 1.000 · 0.50 |" in s48  # 100 mazes beat 30
    assert s48.index("| table1 |") < s48.index("| dfs |")
    assert "- `cmd-a`" in s48 and "- `cmd-b`" in s48
    assert "| open | 100.0 / 90.0 (10) · 1.000 · 0.50 |" in text[text.index("## 8x8, verified best-of-8"):]


def test_the_figure_and_its_command(tmp_path):
    src = tmp_path / "families_a.json"
    src.write_text(json.dumps([row("flow-48", "dfs", 48, 48, 1, 30, 3.3, 3.3)]))
    fig = tmp_path / "families_plans.png"
    fig.write_bytes(b"png")
    fig.with_suffix(".json").write_text(json.dumps({"command": "python -m training.family_figure --n 2",
                                                    "verdicts": {}}))
    out = tmp_path / "families.md"
    FR.main([str(src), str(fig.with_suffix(".json")), "--figure", str(fig), "--out", str(out)])
    text = out.read_text()
    assert "![plans per family](families_plans.png)" in text
    assert "Command: `python -m training.family_figure --n 2`" in text


def test_a_file_that_is_not_rows_is_refused(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"a": 1}))
    with pytest.raises(SystemExit):
        FR.main([str(bad), "--out", str(tmp_path / "o.md")])


def test_notes_go_under_the_title(tmp_path):
    src = tmp_path / "families_a.json"
    src.write_text(json.dumps([row("flow-48", "dfs", 48, 48, 1, 30, 3.3, 3.3)]))
    out = tmp_path / "families.md"
    FR.main([str(src), "--out", str(out), "--note", "first", "--note", "second"])
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# Maze families")
    assert lines[2] == "> **Note:** first" and lines[4] == "> **Note:** second"
    FR.main([str(src), "--out", str(out)])
    assert "**Note:**" not in out.read_text()
