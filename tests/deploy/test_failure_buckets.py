"""scripts/failure_buckets.py counts invalid plans per A* length bucket, on the
same mazes and noise for every model it is given."""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location("failure_buckets", ROOT / "scripts" / "failure_buckets.py")
fb = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(fb)


def test_buckets_split_at_the_edges_and_count_only_invalid_plans():
    lengths = np.array([5, 29, 30, 44, 45, 59, 60, 99])
    valid = np.array([True, False, True, False, False, True, False, False])
    assert fb.failure_table(lengths, valid, (30, 45, 60)) == [
        ("<30", 2, 1), ("30-44", 2, 1), ("45-59", 2, 1), (">=60", 2, 2)]


def test_missed_cells_leave_out_start_and_goal():
    z = np.zeros((1, 4, 4), np.uint8)
    path, start, goal = z.copy(), z.copy(), z.copy()
    path[0, 0, :] = 1
    start[0, 0, 0] = goal[0, 0, 3] = 1
    out = -np.ones((1, 4, 4), np.float32)
    out[0, 0, 1] = 1.0
    assert fb.missed_cells({"path": path, "start": start, "goal": goal}, out, 0) == 1


def test_a_model_and_its_committed_file_fail_on_the_same_mazes():
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    if subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "model_store/diff-8.pt"], cwd=ROOT).returncode:
        pytest.skip("model_store/diff-8.pt differs from HEAD in this working tree")
    out = subprocess.run([sys.executable, "scripts/failure_buckets.py", "model_store/diff-8.pt",
                          "HEAD:model_store/diff-8.pt", "--limit", "20", "--edges", "8", "12"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.startswith("20 mazes of 8x8, seed 1, 10 steps")
    rows = re.findall(r"invalid by length: (.+)", out)
    assert len(rows) == 2 and rows[0] == rows[1], out
    assert [lab for lab in re.findall(r"(<8|8-11|>=12) \d+/\d+", rows[0])] == ["<8", "8-11", ">=12"]


def _plans(*flags):
    """PlanMetrics whose (validity, single_path) are the given pairs."""
    from genplanner.metrics import PlanMetrics
    return [PlanMetrics(v, sp, 0.0, None, None, None, None) for v, sp in flags]


def test_the_gate_needs_no_loss_on_either_count_and_a_gain_on_one():
    base = _plans((True, True), (True, False), (False, False))
    assert not fb.passes_gate(base, base)  # a tie is not a pass
    assert fb.passes_gate(base, _plans((True, True), (True, True), (False, False)))  # single-path +1
    assert fb.passes_gate(base, _plans((True, True), (True, False), (True, False)))  # validity +1
    # one more single-path plan bought with one fewer valid plan is a fail
    assert not fb.passes_gate(_plans((True, True), (True, False), (True, False)),
                              _plans((True, True), (True, True), (False, False)))
    with pytest.raises(ValueError, match="different maze counts"):
        fb.passes_gate(base, base[:2])


def test_several_seeds_end_with_pooled_rows_and_the_gate_verdict():
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    out = subprocess.run([sys.executable, "scripts/failure_buckets.py", "model_store/diff-8.pt",
                          "model_store/diff-8.pt", "--seed", "1", "2", "--limit", "6", "--gate"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert "6 mazes of 8x8, seed 1," in out and "6 mazes of 8x8, seed 2," in out
    pooled = out.split("pooled over seeds 1 2 (12 mazes):\n", 1)[1].splitlines()
    assert pooled[0].endswith("(incumbent)") and pooled[1].endswith(" fail"), out  # itself: a tie
    each = re.findall(r"diff-8.pt: validity ([\d.]+) single-path ([\d.]+)", out)
    per_seed, pooled_rows = each[:4], each[4:]
    mean = sum(float(v) for v, _ in per_seed[::2]) / 2  # seeds of equal size pool to their mean
    assert float(pooled_rows[0][0]) == pytest.approx(mean, abs=0.05)


def test_a_gate_needs_a_candidate():
    proc = subprocess.run([sys.executable, "scripts/failure_buckets.py", "model_store/diff-8.pt", "--gate"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0 and "--gate needs the incumbent and at least one candidate" in proc.stderr


def test_a_missing_revision_fails_loudly():
    proc = subprocess.run([sys.executable, "scripts/failure_buckets.py", "no-such-rev:model_store/flow-8.pt"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    assert "cannot read model_store/flow-8.pt at no-such-rev" in proc.stderr


def test_a_guided_card_loads_its_guide_unless_told_not_to(tmp_path):
    import json

    import torch

    from genplanner import exported
    from genplanner.guidance import Guided
    from genplanner.nn.unet import UNet, UNetConfig

    cfg = UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,))
    (tmp_path / "guides").mkdir()
    exported.save(torch.jit.script(UNet(cfg).eval()), tmp_path / "flow-8.pt")
    exported.save(torch.jit.script(UNet(cfg).eval()), tmp_path / "guides" / "flow-8.pt")
    card = {"name": "flow-8", "kind": "flow", "grid_size": 8, "guidance": {"guide": "guides/flow-8.pt", "weight": 2.0}}
    (tmp_path / "flow-8.json").write_text(json.dumps(card))
    work = tmp_path / "work"
    work.mkdir()
    module, got = fb.load(str(tmp_path / "flow-8.pt"), work)
    assert isinstance(module, Guided) and module.weight == 2.0 and got["guidance"]["weight"] == 2.0
    plain, got = fb.load(str(tmp_path / "flow-8.pt"), work, guidance=False)
    assert not isinstance(plain, Guided) and "guidance" not in got


def test_a_generalisation_split_is_planned_instead_of_table_1():
    out = subprocess.run([sys.executable, "scripts/failure_buckets.py", "model_store/flow-16.pt",
                          "--split", "corridors", "--seed", "1000", "--limit", "4", "--edges", "25"],
                         cwd=ROOT, capture_output=True, text=True, check=True, timeout=300).stdout
    assert out.startswith("4 corridors mazes of 16x16, seed 1000, 10 steps"), out
    bad = subprocess.run([sys.executable, "scripts/failure_buckets.py", "model_store/flow-8.pt", "--split", "spirals"],
                         cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode != 0 and "invalid choice" in bad.stderr
