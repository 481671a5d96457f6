"""A guided planner through HTTP: served guided by default, plain as <name>-unguided.

The planner is the flow oracle (straight velocity to x_0 = +1 on free cells,
-1 on walls); its guide flows to x_0 = 0 everywhere.  Guided with w, every
Euler step heads for 0 + w (x_0 - 0) = w x_0, so the x̂_0 trajectory reads
exactly ±w, where the plain oracle reads ±1, and the plan is the same.
"""
from __future__ import annotations

import hashlib
import json

import pytest
import torch
from svc_helpers import FlowOracle, running, write_model
from torch import nn

pytestmark = pytest.mark.anyio
ROWS = ["S..#", ".#..", "...G"]


class ToZero(nn.Module):
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return x_t / t.reshape(-1, 1, 1, 1).clamp_min(1e-6)


@pytest.fixture
def guided_store(tmp_path):
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    (tmp_path / "guides").mkdir()
    write_model(tmp_path / "guides", "flow-8", "flow", 8, torch.jit.script(ToZero()))
    card = json.loads((tmp_path / "flow-8.json").read_text())
    sha = hashlib.sha256((tmp_path / "guides" / "flow-8.pt").read_bytes()).hexdigest()
    card["guidance"] = {"guide": "guides/flow-8.pt", "weight": 3.0, "guide_sha256": sha}
    (tmp_path / "flow-8.json").write_text(json.dumps(card))
    return tmp_path


async def test_guided_by_default_and_plain_by_name(guided_store):
    async with running(guided_store) as (app, client):
        models = (await client.get("/models")).json()
        guided = await client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 1, "return_trajectory": True})
        plain = await client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 1, "return_trajectory": True,
                                                 "model": "flow-8-unguided"})
    assert guided.status_code == 200 and plain.status_code == 200, (guided.text, plain.text)
    g, p = guided.json(), plain.json()
    assert g["model"] == "flow-8" and p["model"] == "flow-8-unguided"
    assert g["validity"] and p["validity"] and g["path_mask"] == p["path_mask"]
    assert {abs(v) for row in g["trajectory"][-1] for v in row} == {3.0}
    assert {abs(v) for row in p["trajectory"][-1] for v in row} == {1.0}
    listed = {m["name"]: m for m in (models["models"] if isinstance(models, dict) else models)}
    assert listed["flow-8"]["guidance"]["weight"] == 3.0 and listed["flow-8"]["default"] is True
    assert "guidance" not in listed["flow-8-unguided"] and listed["flow-8-unguided"]["default"] is False


async def test_a_guide_that_does_not_match_its_card_stops_start_up(guided_store):
    write_model(guided_store / "guides", "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    with pytest.raises(RuntimeError, match="guide_sha256"):
        async with running(guided_store):
            pass
