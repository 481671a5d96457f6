"""How a maze meets the net: the square canvas it is padded to (the model's
grid, or with GENPLANNER_CANVAS=fit its own longer side rounded up to the net's
multiple), batching by canvas, and `reachable` for a maze with no route."""
from __future__ import annotations

import json

import pytest
import torch
from svc_helpers import FlowOracle, running, write_model

from genplanner.astar import astar
from genplanner import codec

pytestmark = pytest.mark.anyio


@pytest.fixture(scope="module")
def conv_store(tmp_path_factory):
    """An oracle flow-16 whose card says it down-samples by 4 (channel_mults of three levels)."""
    root = tmp_path_factory.mktemp("conv_store")
    write_model(root, "flow-16", "flow", 16, torch.jit.script(FlowOracle()))
    card = json.loads((root / "flow-16.json").read_text())
    card["config"] = {"model": {"channel_mults": [1, 2, 4]}}
    (root / "flow-16.json").write_text(json.dumps(card))
    return root


@pytest.mark.parametrize("mode, rows, canvas", [
    ("model", ["S..#", ".#.G"], 16),
    ("auto", ["S..#", ".#.G"], 16),
    ("fit", ["S..#", ".#.G"], 4),
    ("fit", ["S....", "....G"], 8),
    ("fit", ["S" + "." * 12, "." * 12 + "G"], 16),
])
async def test_canvas_choice_and_the_answer_on_the_maze_as_sent(conv_store, mode, rows, canvas):
    async with running(conv_store, canvas=mode) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": rows}, "samples": 3, "seed": 1})
    body = r.json()
    maze = codec.parse_grid(rows)
    assert r.status_code == 200 and body["canvas"] == canvas and r.headers.get("x-canvas") is None
    assert body["reachable"] and body["validity"] and [len(x) for x in body["path_mask"]] == [len(x) for x in rows]
    assert body["path"] == [list(c) for c in astar(maze.walls, maze.start, maze.goal)]


async def test_mazes_of_different_canvases_share_the_batcher(conv_store):
    import anyio
    small, large = ["S.", ".G"], ["S" + "." * 10, "." * 10 + "G"]
    async with running(conv_store, canvas="fit") as (app, client):
        out = {}

        async def ask(name, rows):
            out[name] = (await client.post("/plan", json={"maze": {"grid": rows}, "seed": 2})).json()
        async with anyio.create_task_group() as tg:
            for i in range(4):
                tg.start_soon(ask, f"s{i}", small)
                tg.start_soon(ask, f"l{i}", large)
    assert {out[f"s{i}"]["canvas"] for i in range(4)} == {4} and {out[f"l{i}"]["canvas"] for i in range(4)} == {12}
    assert all(v["validity"] for v in out.values())


async def test_unreachable_goal_is_said_in_its_own_field(conv_store):
    async with running(conv_store) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": ["S#.", ".#G"]}})
        ok = await client.post("/plan", json={"maze": {"grid": ["S..", ".#G"]}}, headers={"accept": "image/png"})
    assert r.status_code == 200 and r.json()["reachable"] is False and r.json()["validity"] is False
    assert r.json()["shortest_length"] is None
    assert ok.headers["x-reachable"] == "true" and ok.headers["x-canvas"] == "16"


def test_an_unknown_canvas_mode_is_refused_at_startup(conv_store):
    from pydantic import ValidationError

    from service import Settings
    with pytest.raises(ValidationError, match="canvas"):
        Settings(model_store=conv_store, canvas="tiny")


async def test_a_model_of_every_maze_is_preferred_at_its_grid(tmp_path):
    for name, size, family in (("flow-8", 8, ""), ("flow-16", 16, ""), ("flow-16-mix", 16, "mix"),
                               ("flow-32-mix", 32, "mix")):
        write_model(tmp_path, name, "flow", size, torch.jit.script(FlowOracle()))
        card = json.loads((tmp_path / f"{name}.json").read_text())
        card["config"] = {"data": {"size": size, "n_train": 10, "seed": 0, "family": family}}
        if name == "flow-32-mix":
            card["default"] = False  # by name only
        (tmp_path / f"{name}.json").write_text(json.dumps(card))
    async with running(tmp_path) as (app, client):
        chosen = {n: (await client.post("/plan", json={"maze": {"grid": ["S" + "." * (n - 1), "." * (n - 1) + "G"]}}))
                  .json()["model"] for n in (4, 12)}
        too_big = await client.post("/plan", json={"maze": {"grid": ["S" + "." * 19, "." * 19 + "G"]}})
        by_name = await client.post("/plan", json={"maze": {"grid": ["SG"]}, "model": "flow-32-mix"})
        cards = {c["name"]: c for c in (await client.get("/models")).json()["models"]}
    assert chosen == {4: "flow-8", 12: "flow-16-mix"}
    assert too_big.status_code == 422 and by_name.json()["model"] == "flow-32-mix"
    assert cards["flow-32-mix"]["default"] is False and cards["flow-16-mix"]["default"] is True
    assert "maze families" in cards["flow-16-mix"]["trained_on"] and "Table 1" in cards["flow-8"]["trained_on"]


async def test_auto_canvas_is_the_one_the_card_names(conv_store, tmp_path):
    import shutil
    for name in ("flow-16.pt", "flow-16.json"):
        shutil.copy(conv_store / name, tmp_path / name)
    card = json.loads((tmp_path / "flow-16.json").read_text())
    card["canvas"] = "fit"
    (tmp_path / "flow-16.json").write_text(json.dumps(card))
    ask = {"maze": {"grid": ["S..#", ".#.G"]}}
    async with running(conv_store) as (app, client):
        table1 = (await client.post("/plan", json=ask)).json()
    async with running(tmp_path) as (app, client):
        general = (await client.post("/plan", json=ask)).json()
    assert table1["canvas"] == 16 and general["canvas"] == 4 and general["validity"]


async def test_a_maze_larger_than_every_model_runs_at_its_own_size_on_a_convolutional_net(conv_store):
    """flow-16 down-samples by 4: a 2 x 22 corridor runs on a 24 x 24 canvas, by kind or by name."""
    rows = ["S" + "." * 21, "." * 21 + "G"]
    async with running(conv_store) as (app, client):
        by_kind = await client.post("/plan", json={"maze": {"grid": rows}, "samples": 2, "seed": 3})
        by_name = await client.post("/plan", json={"maze": {"grid": rows}, "model": "flow-16"},
                                    headers={"accept": "image/png"})
    body = by_kind.json()
    assert by_kind.status_code == 200 and body["model"] == "flow-16" and body["canvas"] == 24
    assert body["validity"] and [len(x) for x in body["path_mask"]] == [22, 22]
    assert by_name.status_code == 200 and by_name.headers["x-canvas"] == "24"


async def test_a_maze_past_the_largest_served_side_is_refused_with_the_setting_named(conv_store):
    async with running(conv_store, max_grid=20) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": ["S" + "." * 21, "." * 21 + "G"]}})
        ok = await client.post("/plan", json={"maze": {"grid": ["S" + "." * 19, "." * 19 + "G"]}})
        random = await client.get("/mazes/random", params={"family": "open", "height": 21, "width": 4})
        listed = (await client.get("/models")).json()
    assert listed["max_side"] == 20 and max(c["grid_size"] for c in listed["models"]) == 16  # what the page offers
    assert r.status_code == 422 and r.json()["error"]["type"] == "maze_too_large"
    assert "GENPLANNER_MAX_GRID" in r.json()["error"]["message"] and "20x20" in r.json()["error"]["message"]
    assert ok.status_code == 200 and ok.json()["canvas"] == 20
    assert random.status_code == 422 and "at most 20" in random.json()["error"]["message"]


async def test_a_net_without_a_downsampling_factor_plans_its_own_grid_only(tmp_path):
    """No channel_mults in the card (or an ensemble): not known to be convolutional, so 422, by kind and by name."""
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    rows = {"maze": {"grid": ["S" + "." * 9, "." * 9 + "G"]}}
    async with running(tmp_path) as (app, client):
        by_kind = await client.post("/plan", json=rows)
        by_name = await client.post("/plan", json={**rows, "model": "flow-8"})
    assert by_kind.status_code == by_name.status_code == 422
    assert "up to 8x8" in by_kind.json()["error"]["message"] and "8x8 grids only" in by_name.json()["error"]["message"]


def test_a_weight_soup_says_what_each_member_learned_from_and_counts_as_general():
    from service.registry import LoadedModel, trained_on
    t1 = {"size": 16, "n_train": 10000, "seed": 0, "density": [0.3, 0.3]}
    mix = {"size": 16, "n_train": 40000, "seed": 0, "family": "mix"}
    card = {"name": "flow-16-soup", "config": {"data": t1},
            "training": {"soup": [{"config": {"data": mix}}] + [{"config": {"data": t1}}] * 3}}
    words = trained_on(card)
    assert words.startswith("a weight soup") and "1/4 the maze families' mixture" in words
    assert "3/4 random fields of density 0.3 (the paper's Table 1)" in words
    m = LoadedModel("flow-16-soup", "flow", 16, card, module=None)
    assert m.general
    plain = LoadedModel("flow-16", "flow", 16, {**card, "training": {"soup": [{"config": {"data": t1}}] * 2}}, None)
    assert not plain.general and trained_on({"config": {"data": t1}}).startswith("random fields")


def test_a_net_of_the_mixture_with_table1_says_so_and_is_general():
    from service.registry import LoadedModel, trained_on
    data = {"size": 16, "n_train": 40000, "seed": 0, "family": "mix+table1"}
    words = trained_on({"config": {"data": data}})
    assert words.startswith("the maze families' mixture, a third of it Table 1's random fields") and "40,000" in words
    assert LoadedModel("flow-16-all", "flow", 16, {"config": {"data": data}}, module=None).general
    more = trained_on({"config": {"data": {**data, "family": "mix+2table1+dfs"}}})
    assert more.startswith("the maze families' mixture with more rows of 2table1, dfs (mix+2table1+dfs)")
