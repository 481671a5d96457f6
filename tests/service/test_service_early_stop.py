"""early_stop through HTTP (genplanner.early_stop): waves that stop at the first
verified candidate.  With the flow oracle every free cell is the plan, so a
maze whose free cells are one corridor verifies at once, and a maze with a
loop never does (valid, not single-path)."""
from __future__ import annotations

import pytest
from svc_helpers import running

pytestmark = pytest.mark.anyio
CORRIDOR = ["S.#", "#.#", "#.G"]  # free cells: one route
LOOP = ["S...", ".##.", "...G"]  # free cells: two routes round the block


async def test_a_verified_first_candidate_ends_the_request(oracle_store):
    async with running(oracle_store) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": CORRIDOR}, "seed": 3, "samples": 8,
                                             "early_stop": True})
        plain = await client.post("/plan", json={"maze": {"grid": CORRIDOR}, "seed": 3, "samples": 8})
        metrics = (await client.get("/metrics")).text
    a, b = r.json(), plain.json()
    assert r.status_code == 200 and a["validity"] and a["single_path"]
    assert (a["samples"], a["drawn"], a["valid_samples"], a["chosen"]) == (8, 1, 1, 0)
    assert b["drawn"] == 8 and a["path_mask"] == b["path_mask"]
    assert 'genplanner_samples_total{model="flow-8"} 9.0' in metrics  # 1 + 8 candidates sampled


async def test_without_a_verified_candidate_every_wave_runs_and_it_is_best_of_k(oracle_store):
    async with running(oracle_store) as (app, client):
        body = {"maze": {"grid": LOOP}, "seed": 5, "samples": 5, "return_candidates": True}
        waves = (await client.post("/plan", json={**body, "early_stop": True})).json()
        plain = (await client.post("/plan", json=body)).json()
    assert waves["validity"] and not waves["single_path"] and waves["drawn"] == 5
    for key in ("path_mask", "chosen", "valid_samples", "candidates"):
        assert waves[key] == plain[key], key


async def test_early_stop_is_a_documented_option(oracle_store):
    async with running(oracle_store) as (app, client):
        schema = (await client.get("/openapi.json")).json()
    names = {p["name"] for p in schema["paths"]["/plan"]["post"]["parameters"]}
    assert "early_stop" in names
