"""A flow card that names the heun sampler, through HTTP: the response names
it, runs of any length (batched together, so some rows take their last, Euler
only, step beside rows that take a corrector) land on the oracle's plan, and a
guided heun planner blends both of each step's calls."""
from __future__ import annotations

import asyncio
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


def heun_store(root, guided: bool = False):
    write_model(root, "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    card = json.loads((root / "flow-8.json").read_text())
    card["sampler"] = "heun"
    if guided:
        (root / "guides").mkdir()
        write_model(root / "guides", "flow-8", "flow", 8, torch.jit.script(ToZero()))
        sha = hashlib.sha256((root / "guides" / "flow-8.pt").read_bytes()).hexdigest()
        card["guidance"] = {"guide": "guides/flow-8.pt", "weight": 3.0, "guide_sha256": sha, "min_steps": 3}
    (root / "flow-8.json").write_text(json.dumps(card))
    return root


async def test_a_heun_card_is_served_with_heun(tmp_path):
    async with running(heun_store(tmp_path), max_wait_ms=20.0) as (app, client):
        replies = await asyncio.gather(*[
            client.post("/plan", json={"maze": {"grid": ROWS}, "seed": s, "steps": steps, "return_trajectory": True})
            for s, steps in enumerate([1, 2, 3, 5, 8, 2, 1, 4])])
        models = (await client.get("/models")).json()
    for r, steps in zip(replies, [1, 2, 3, 5, 8, 2, 1, 4]):
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["sampler"] == "heun" and body["validity"] and body["single_path"] is not None
        assert len(body["trajectory"]) == steps
        assert {abs(v) for row in body["trajectory"][-1] for v in row} == {1.0}
    listed = {m["name"]: m for m in (models["models"] if isinstance(models, dict) else models)}
    assert listed["flow-8"]["sampler"] == "heun"


async def test_a_guided_heun_planner(tmp_path):
    async with running(heun_store(tmp_path, guided=True), max_wait_ms=20.0) as (app, client):
        long, short = await asyncio.gather(
            client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 1, "steps": 4, "return_trajectory": True}),
            client.post("/plan", json={"maze": {"grid": ROWS}, "seed": 2, "steps": 2, "return_trajectory": True}))
    assert long.status_code == 200 and short.status_code == 200, (long.text, short.text)
    # guided (a run of 3+ steps): both calls of every step head for w x_0; too short a run: the planner alone
    assert {abs(v) for row in long.json()["trajectory"][-1] for v in row} == {3.0}
    assert {abs(v) for row in short.json()["trajectory"][-1] for v in row} == {1.0}
    assert long.json()["path_mask"] == short.json()["path_mask"]


async def test_a_card_naming_a_sampler_its_kind_cannot_run_stops_start_up(tmp_path):
    write_model(tmp_path, "diff-8", "diff", 8, torch.jit.script(FlowOracle()))
    card = json.loads((tmp_path / "diff-8.json").read_text())
    (tmp_path / "diff-8.json").write_text(json.dumps(dict(card, sampler="heun")))
    with pytest.raises(RuntimeError, match="heun"):
        async with running(tmp_path):
            pass
