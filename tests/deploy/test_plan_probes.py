"""scripts/plan_probes.py: an output shift, a symmetry-averaged velocity and the
reasons a valid plan is not single-path."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from genplanner.maze import Maze
from genplanner.symmetry import dihedral

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location("plan_probes", ROOT / "scripts" / "plan_probes.py")
pp = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(pp)

OPEN = Maze(np.zeros((5, 5), bool), (0, 0), (0, 4))


def _plan(cells):
    out = -np.ones((5, 5), np.float32)
    for c in cells:
        out[c] = 1.0
    return out


ROUTE = [(0, c) for c in range(5)]


def test_a_clean_route_breaks_no_rule_and_each_defect_is_named():
    assert pp.causes(OPEN, _plan(ROUTE)) == []
    assert pp.causes(OPEN, _plan(ROUTE + [(1, 2)])) == ["branch", "spur"]
    assert pp.causes(OPEN, _plan(ROUTE + [(4, 4)])) == ["island"]
    walled = Maze(np.pad(np.ones((1, 1), bool), ((2, 2), (2, 2))), (0, 0), (0, 4))
    assert pp.causes(walled, _plan(ROUTE + [(2, 1), (2, 2), (2, 3)])) == ["wall", "spur", "island"]


def _arrays(plans):
    n = len(plans)
    z = np.zeros((n, 5, 5), np.uint8)
    start, goal = z.copy(), z.copy()
    start[:, 0, 0] = goal[:, 0, 4] = 1
    return {"walls": z.copy(), "start": start, "goal": goal, "length": np.full(n, 4)}


def test_not_single_path_counts_only_valid_plans_with_a_defect():
    plans = np.stack([_plan(ROUTE), _plan(ROUTE + [(1, 2)]), _plan(ROUTE + [(1, 2), (2, 2)]),
                      _plan([(0, 0), (0, 1)])])  # clean, 1 extra cell, 2 extra cells, broken
    arrays = _arrays(plans)
    combos, extra = pp.not_single_path(arrays, plans, pp.score(arrays, plans))
    assert combos == {"branch+spur": 2} and extra == [1, 2]


def test_a_shift_moves_the_threshold():
    plans = np.stack([_plan(ROUTE) * 0.5, _plan(ROUTE)])  # route cells at 0.5 and at 1
    arrays = _arrays(plans)
    assert pp.shifted(arrays, plans, 0.0)["validity"] == 100.0
    assert pp.shifted(arrays, plans, 0.75)["validity"] == 50.0
    assert pp.shifted(arrays, plans, 1.5)["validity"] == 0.0


class Ramp(torch.nn.Module):
    """Not equivariant: x plus a ramp along the columns."""

    def forward(self, x, t, cond):
        return x + torch.arange(x.shape[-1], dtype=x.dtype)


@pytest.mark.parametrize("k", [2, 4, 8])
def test_the_average_is_equivariant_to_its_group_and_k1_is_the_net(k):
    g = torch.Generator().manual_seed(0)
    x, cond, t = torch.randn(2, 1, 5, 5, generator=g), torch.randn(2, 3, 5, 5, generator=g), torch.ones(2)
    avg = pp.SymmetryAverage(Ramp(), k)
    for s in pp.GROUPS[k]:
        torch.testing.assert_close(avg(dihedral(x, s), t, dihedral(cond, s)), dihedral(avg(x, t, cond), s))
    torch.testing.assert_close(pp.SymmetryAverage(Ramp(), 1)(x, t, cond), Ramp()(x, t, cond))
    assert not torch.allclose(pp.SymmetryAverage(Ramp(), 8)(x, t, cond), Ramp()(x, t, cond))
    for bad in (0, 3, True, 9):
        with pytest.raises(ValueError):
            pp.SymmetryAverage(Ramp(), bad)


def test_the_script_runs_on_a_committed_model():
    out = subprocess.run([sys.executable, "scripts/plan_probes.py", "model_store/flow-8.pt", "--seed", "1",
                          "--limit", "20", "--steps", "2", "--shifts", "0", "5", "--symmetries", "1", "2",
                          "--causes"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert lines[0] == "model_store/flow-8.pt: 20 mazes, seed 1, 2 steps"
    assert lines[1].startswith("shift +0.00: validity") and lines[2].startswith("shift +5.00: validity")
    validity = [float(line.split()[3]) for line in lines[1:3]]
    assert validity[1] < validity[0]  # far above every cell, only start and goal are left
    assert lines[3].startswith("symmetries 1: ") and lines[3][len("symmetries 1"):] == lines[1][len("shift +0.00"):]
    assert lines[4].startswith("symmetries 2: validity")
    assert lines[5].startswith("valid ")
