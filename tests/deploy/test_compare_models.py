"""scripts/compare_models.py reads the old model from git and the new one from
model_store/, and scores both on the same mazes and noise: a model compared
with its own committed file scores exactly the same."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NAME = "flow-8"


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


@pytest.mark.skipif(_git("rev-parse", "HEAD").returncode != 0, reason="not a git checkout")
def test_an_unchanged_model_scores_the_same_as_its_committed_file():
    if _git("diff", "--quiet", "HEAD", "--", f"model_store/{NAME}.pt").returncode != 0:
        pytest.skip(f"model_store/{NAME}.pt differs from HEAD in this working tree")
    out = subprocess.run([sys.executable, "scripts/compare_models.py", NAME, "--limit", "6", "--seeds", "1"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    rows = dict(re.findall(r"seed 1 (old|new): (.+)", out))
    assert set(rows) == {"old", "new"}, out
    assert "(6 mazes, 10 steps)" in rows["new"]
    assert rows["old"] == rows["new"]


def test_a_missing_revision_fails_loudly():
    proc = subprocess.run([sys.executable, "scripts/compare_models.py", NAME, "--base", "no-such-rev",
                           "--limit", "1"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    assert "cannot read model_store/flow-8.pt at no-such-rev" in proc.stderr
