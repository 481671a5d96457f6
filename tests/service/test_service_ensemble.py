"""An output-space ensemble (genplanner.nn.ensemble) served through HTTP like any net.

Members: the flow oracle (straight velocity to x_0 = +1 on free cells, -1 on
walls) and the same oracle aimed at 3 x_0. Their mean velocity heads for
2 x_0, so the x̂_0 trajectory reads exactly ±2 and the plan is the oracle's.
"""
from __future__ import annotations

import json

import pytest
import torch
from svc_helpers import FlowOracle, running, write_model
from torch import nn

from genplanner.nn.ensemble import Ensemble

pytestmark = pytest.mark.anyio
ROWS = ["S..#", ".#..", "...G"]


class Scaled(nn.Module):
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        x0 = 3.0 * (1.0 - 2.0 * cond[:, :1])
        return (x_t - x0) / t.reshape(-1, 1, 1, 1).clamp_min(1e-6)


async def test_ensemble_is_served_as_one_model(tmp_path):
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(Ensemble([FlowOracle(), Scaled()])))
    write_model(tmp_path, "flow-16", "flow", 16, torch.jit.script(FlowOracle()))
    async with running(tmp_path) as (app, client):
        ens = await client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 1, "return_trajectory": True,
                                               "samples": 3})
        single = await client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 1, "model": "flow-16"})
    assert ens.status_code == 200 and single.status_code == 200, (ens.text, single.text)
    e = ens.json()
    assert e["model"] == "flow-8" and e["validity"]
    assert {abs(v) for row in e["trajectory"][-1] for v in row} == {2.0}
    assert e["path_mask"] == [r.replace(".", "*") for r in ROWS]  # the oracle's plan: every free cell
    assert e["path_mask"] == single.json()["path_mask"]


async def test_models_lists_an_ensemble_without_member_histories(tmp_path):
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(Ensemble([FlowOracle(), Scaled()])))
    card = json.loads((tmp_path / "flow-8.json").read_text())
    card["ensemble"] = {"calls_per_step": 2, "members": [
        {"source": s, "training": {"steps": 3, "history": [{"step": 1, "validity": 50.0}]}} for s in ("a", "b")]}
    (tmp_path / "flow-8.json").write_text(json.dumps(card))
    async with running(tmp_path) as (app, client):
        r = await client.get("/models")
    assert r.status_code == 200, r.text
    text = r.text
    assert '"calls_per_step":2' in text.replace(" ", "") and "history" not in text
    assert text.count('"steps":3') == 2
