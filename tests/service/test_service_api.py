"""The service through HTTP (httpx on the ASGI app, lifespan run): round trips
per model kind, batching equivalence, every error code, overload, metrics."""
from __future__ import annotations

import asyncio
import json
import logging
import random
import re

import numpy as np
import pytest
from svc_helpers import MAZE, client_for, gate_model, metric, running, settings, until

from genplanner import codec
from genplanner.astar import astar
from service import create_app

pytestmark = pytest.mark.anyio
KINDS = ["flow", "diff", "cnn"]


def plan_json(**options):
    return {"maze": {"grid": MAZE}, **options}


# --- round trips ---------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
async def test_json_grid_round_trip(store, kind):
    async with running(store) as (app, client):
        r = await client.post("/plan", json=plan_json(model=kind, seed=3, samples=2))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"] == f"{kind}-8" and body["grid_size"] == 8 and body["seed"] == 3
    assert body["samples"] == 2 and 0 <= body["valid_samples"] <= 2
    assert body["steps"] == (1 if kind == "cnn" else 4)
    rows = body["path_mask"]
    assert [len(r) for r in rows] == [4, 4, 4] and rows[0][0] == "S" and rows[2][3] == "G"
    back = codec.parse_grid(rows)  # '*' reads as free: the same maze
    assert np.array_equal(back.walls, codec.parse_grid(MAZE).walls)
    assert body["shortest_length"] == 5 and set(body["timing_ms"]) == {"queue", "compute", "total"}
    assert (body["path"] is None) == (not body["validity"])


async def test_walls_form_answers_a_matrix_and_unsolvable_is_not_an_error(oracle_store):
    maze = {"walls": [[0, 1, 0], [0, 1, 0]], "start": [0, 0], "goal": [1, 2]}
    async with running(oracle_store) as (app, client):
        r = await client.post("/plan", json={"maze": maze, "seed": 1})
        ok = await client.post("/plan", json={"maze": dict(maze, walls=[[0, 1, 0], [0, 0, 0]])})
    body = r.json()
    assert r.status_code == 200 and body["path_mask"] == [[1, 0, 1], [1, 0, 1]]
    assert body["validity"] is False and body["path"] is None and body["shortest_length"] is None
    assert ok.json()["path"] == [[0, 0], [1, 0], [1, 1], [1, 2]] and ok.json()["length_ratio"] == 1.0


async def test_oracle_plan_is_the_shortest_route(oracle_store):
    rows = ["S....#..", ".###.#..", "...#...G"]
    async with running(oracle_store) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": rows}, "steps": 5, "samples": 3})
    body = r.json()
    maze = codec.parse_grid(rows)
    assert body["validity"] and body["valid_samples"] == 3
    assert body["path"] == [list(c) for c in astar(maze.walls, maze.start, maze.goal)]
    assert body["path_mask"] == [r.replace(".", "*") for r in rows]  # P is every free cell


@pytest.mark.parametrize("kind", KINDS)
async def test_png_in_png_out(store, kind):
    maze = codec.parse_grid(MAZE)
    png = codec.encode_png(maze, cell_px=4)
    async with running(store) as (app, client):
        r = await client.post(f"/plan?model={kind}&seed=2", content=png,
                              headers={"content-type": "image/png", "accept": "image/png"})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    back, k = codec.decode_png_cells(r.content)  # the path drawn over the same maze, same cell size
    assert k == 4 and np.array_equal(back.walls, maze.walls) and back.start == maze.start
    assert r.headers["x-model"] == f"{kind}-8" and r.headers["x-seed"] == "2"
    assert r.headers["x-validity"] in ("true", "false") and r.headers["x-shortest-length"] == "5"
    assert "total=" in r.headers["x-timing-ms"]


async def test_multipart_png_with_form_options_and_trajectory(store):
    png = codec.encode_png(codec.parse_grid(MAZE), cell_px=1)
    async with running(store) as (app, client):
        r = await client.post("/plan?seed=5", files={"maze": ("maze.png", png, "image/png")},
                              data={"model": "diff", "steps": "3", "return_trajectory": "true"})
    body = r.json()
    assert r.status_code == 200, r.text
    assert body["model"] == "diff-8" and body["steps"] == 3 and body["seed"] == 5
    assert len(body["trajectory"]) == 3 and np.array(body["trajectory"]).shape == (3, 3, 4)
    assert body["path_mask"][0][0] == "S"


async def test_candidates_on_request_in_the_input_form(store):
    walls = {"walls": [[0, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0]], "start": [0, 0], "goal": [2, 3]}
    async with running(store) as (app, client):
        plain = (await client.post("/plan", json=plan_json(seed=4, samples=3))).json()
        body = (await client.post("/plan", json=plan_json(seed=4, samples=3, return_candidates=True))).json()
        matrix = (await client.post("/plan", json={"maze": walls, "samples": 2, "return_candidates": True})).json()
    assert plain["candidates"] is None and plain["chosen"] == body["chosen"]
    cands = body["candidates"]
    assert len(cands) == 3 and sum(c["validity"] for c in cands) == body["valid_samples"]
    best = cands[body["chosen"]]
    assert best["path_mask"] == body["path_mask"] == plain["path_mask"]
    assert {k: best[k] for k in best if k != "path_mask"} == {k: body[k] for k in best if k != "path_mask"}
    assert [np.array(c["path_mask"]).shape for c in matrix["candidates"]] == [(3, 4), (3, 4)]  # 0/1 matrices


async def test_rectangular_maze_uses_the_smallest_fitting_model(store):
    rows = ["S" + "." * 10, "." * 10 + "G"]
    async with running(store) as (app, client):
        r = await client.post("/plan", json={"maze": {"grid": rows}, "model": "flow"})
    assert r.json()["model"] == "flow-16" and [len(x) for x in r.json()["path_mask"]] == [11, 11]


async def test_same_seed_same_answer_alone_or_in_a_crowd(store):
    ask = plan_json(model="flow", seed=7, samples=2, return_trajectory=True)
    others = [{"maze": {"grid": ["S.......", "...#...G"]}, "model": "flow", "seed": s, "steps": 2 + s, "samples": 3}
              for s in range(5)]
    async with running(store) as (app, client):
        alone = (await client.post("/plan", json=ask)).json()
        crowd = await asyncio.gather(*[client.post("/plan", json=o) for o in others],
                                     client.post("/plan", json=ask))
    together = crowd[-1].json()
    assert all(r.status_code == 200 for r in crowd)
    a, b = np.array(alone["trajectory"][-1]), np.array(together["trajectory"][-1])  # = final output
    np.testing.assert_allclose(a, b, atol=2e-3)
    clear = np.abs(a) > 2e-3
    pa, pb = (np.array([list(r) for r in x["path_mask"]]) for x in (alone, together))
    assert np.array_equal(pa[clear], pb[clear])


# --- health, models, docs, request id ----------------------------------------------

async def test_health_ready_models_docs(store):
    app = create_app(settings(store))
    async with client_for(app) as client:
        for path in ("/healthz", "/v2/health/live", "/readyz", "/v2/health/ready", "/docs"):
            assert (await client.get(path)).status_code == 200, path
        listed = (await client.get("/models")).json()
        cards = listed["models"]
        spec = (await client.get("/openapi.json")).json()
    assert {c["name"] for c in cards} >= {"flow-8", "diff-8", "cnn-8", "flow-8-walls"}
    assert all("history" not in c["training"] for c in cards)
    assert listed["max_side"] == settings(store).max_grid  # GENPLANNER_MAX_GRID: mazes past every grid run convolutionally
    op = spec["paths"]["/plan"]["post"]
    assert set(op["requestBody"]["content"]) == {"application/json", "image/png", "multipart/form-data"}
    steps = next(p for p in op["parameters"] if p["name"] == "steps")
    assert steps["schema"]["anyOf"][0]["maximum"] == 50


async def test_not_ready_before_startup_and_while_draining(store, tmp_path):
    import httpx

    app = create_app(settings(store))  # lifespan not run: nothing loaded
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://planner") as client:
        assert (await client.get("/healthz")).status_code == 200
        r = await client.get("/readyz")
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        r = await client.post("/plan", json=plan_json())
        assert r.status_code == 503 and r.headers["retry-after"]
    async with running(tmp_path) as (app, client):  # an empty store is never ready
        assert (await client.get("/v2/health/ready")).status_code == 503
    async with running(store) as (app, client):
        app.state.draining = True
        assert (await client.get("/readyz")).status_code == 503
        assert (await client.post("/plan", json=plan_json())).status_code == 503


async def test_request_id_is_echoed_and_access_logged(store, caplog):
    caplog.set_level(logging.INFO, logger="genplanner.access")
    async with running(store) as (app, client):
        mine = await client.post("/plan", json=plan_json(), headers={"X-Request-ID": "req-42"})
        fresh = await client.get("/healthz")
        odd = await client.get("/healthz", headers={"X-Request-ID": "no spaces allowed"})
    assert mine.headers["x-request-id"] == "req-42"
    assert re.fullmatch(r"[0-9a-f]{32}", fresh.headers["x-request-id"])
    assert odd.headers["x-request-id"] != "no spaces allowed"
    lines = [json.loads(r.getMessage()) for r in caplog.records if r.name == "genplanner.access"]
    entry = next(e for e in lines if e["request_id"] == "req-42")
    assert entry["status"] == 200 and entry["path"] == "/plan" and entry["model"] == "flow-8"


# --- errors ----------------------------------------------------------------------

BAD_JSON = [
    (b"{not json", "body", "not valid JSON"),
    (b"[1, 2]", "body", "JSON object"),
    (b"{}", "maze", "required"),
    (plan_json(colour=1), "colour", "colour"),
    (plan_json(steps=0), "steps", "0"),
    (plan_json(steps=51), "steps", "51"),
    (plan_json(samples=9), "samples", "9"),
    (plan_json(seed=-1), "seed", "-1"),
    (plan_json(timeout_ms=0), "timeout_ms", "0"),
    (plan_json(return_trajectory="maybe"), "return_trajectory", "maybe"),
    (plan_json(model="gan"), "model", "gan"),
    (plan_json(model="cnn", steps=3), "steps", "3"),
    ({"maze": {"grid": ["S.x", "..G"]}}, "maze.grid", "'x'"),
    ({"maze": {"grid": ["S..", "..."]}}, "maze.goal", "goal"),
    ({"maze": {"grid": MAZE, "start": [0, 0]}}, "maze", "start and goal go with walls"),
    ({"maze": {"walls": [[0, 2]], "start": [0, 0], "goal": [0, 1]}}, "maze.walls.0.1", "2"),
    ({"maze": {"walls": [[0, 1]], "start": [0, 0], "goal": [0, 1]}}, "maze.goal", "[0, 1]"),
    ({"maze": {"walls": [[0, 0]], "start": [0, 0], "goal": [0, 7]}}, "maze.goal", "[0, 7]"),
    ({"maze": {"grid": ["S" + "." * 16, "." * 16 + "G"]}}, "maze", "2x17"),
]


async def test_422_names_the_field_and_value(store):
    async with running(store) as (app, client):
        for body, field, words in BAD_JSON:
            kw = {"content": body, "headers": {"content-type": "application/json"}} if isinstance(body, bytes) \
                else {"json": body}
            r = await client.post("/plan", **kw)
            err = r.json()["error"]
            assert r.status_code == 422 and err["field"] == field and words in err["message"], (body, err)
        png = codec.encode_png(codec.parse_grid(MAZE))
        for url, content, ctype, field in (("/plan?steps=abc", png, "image/png", "steps"),
                                           ("/plan?bogus=1", png, "image/png", "bogus"),
                                           ("/plan", b"\x89PNG\r\n\x1a\n garbage", "image/png", "maze"),
                                           ("/plan", b"--x\r\n", "multipart/form-data", "body")):
            r = await client.post(url, content=content, headers={"content-type": ctype})
            assert r.status_code == 422 and r.json()["error"]["field"] == field, (url, r.text)
        r = await client.post("/plan", files={"other": ("m.png", png, "image/png")})
        assert r.status_code == 422 and r.json()["error"]["field"] == "maze"


async def test_413_415_404(store):
    async with running(store, max_body_bytes=2000) as (app, client):
        big = plan_json(pad="x" * 3000)
        r = await client.post("/plan", json=big)
        assert r.status_code == 413 and r.json()["error"]["field"] == "body"

        async def chunks():  # no content-length: counted while streaming
            for _ in range(10):
                yield b" " * 500

        r = await client.post("/plan", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        for headers in ({"content-type": "text/plain"}, {}):
            r = await client.post("/plan", content=b"S.G", headers=headers)
            assert r.status_code == 415 and "application/json" in r.json()["error"]["message"]
        assert (await client.get("/nowhere")).status_code == 404
        assert (await client.get("/plan")).status_code == 405


async def test_hostile_bodies_never_give_500(store):
    rng = random.Random(0)
    good_json = json.dumps(plan_json(samples=2)).encode()
    good_png = codec.encode_png(codec.parse_grid(MAZE), cell_px=2)
    async with running(store) as (app, client):
        for i in range(60):
            base, ctype = (good_json, "application/json") if i % 2 else (good_png, "image/png")
            data = bytearray(base)
            for _ in range(rng.randint(1, 4)):
                data[rng.randrange(len(data))] = rng.randrange(256)
            if rng.random() < 0.3:
                data = data[: rng.randrange(len(data))]
            r = await client.post("/plan", content=bytes(data), headers={"content-type": ctype})
            assert r.status_code in (200, 413, 422), (i, r.status_code, r.text)
        for body in ('{"maze": {"grid": "' + "[" * 5000 + '"}}', "[" * 100000, '{"maze": 1e999}',
                     '{"maze": {"walls": [[' + "0," * 5000 + "0]], \"start\": [0, 0], \"goal\": [0, 1]}}"):
            r = await client.post("/plan", content=body, headers={"content-type": "application/json"})
            assert r.status_code in (413, 422), body[:40]


# --- overload, deadlines, metrics ----------------------------------------------------

async def test_overload_503_then_recovery(store):
    async with running(store, max_batch_rows=1, max_queue_rows=4, max_samples=4) as (app, client):
        gate = gate_model(app, "flow-8")
        first = asyncio.ensure_future(client.post("/plan", json=plan_json(samples=4, steps=2)))
        await until(lambda: gate.waiting == 1 and app.state.batcher.queued_rows == 3)
        r = await client.post("/plan", json=plan_json(samples=2))
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert "overloaded" in r.json()["error"]["message"]
        gate.open()
        assert (await first).status_code == 200
        assert (await client.post("/plan", json=plan_json(samples=2))).status_code == 200
        text = (await client.get("/metrics")).text
    assert metric(text, "genplanner_requests_total", model="flow-8", status="503") == 1


async def test_deadline_504_and_rows_dropped(store):
    async with running(store) as (app, client):
        gate = gate_model(app, "flow-8")
        r = await client.post("/plan", json=plan_json(timeout_ms=30))
        assert r.status_code == 504 and r.json()["error"]["type"] == "deadline_exceeded"
        gate.open()
        await until(lambda: app.state.batcher.active_rows == 0)
        assert (await client.post("/plan", json=plan_json(timeout_ms=5000))).status_code == 200
        text = (await client.get("/metrics")).text
    assert metric(text, "genplanner_requests_total", model="flow-8", status="504") == 1


async def test_metrics_counters_move(store):
    async with running(store) as (app, client):
        before = (await client.get("/metrics")).text
        for _ in range(2):
            await client.post("/plan", json=plan_json(model="diff", samples=3))
        await client.post("/plan", json=plan_json(steps=0))
        after = (await client.get("/metrics")).text
    assert metric(before, "genplanner_requests_total", model="diff-8", status="200") == 0
    assert metric(after, "genplanner_requests_total", model="diff-8", status="200") == 2
    assert metric(after, "genplanner_requests_total", model="-", status="422") == 1
    assert metric(after, "genplanner_plans_total", model="diff-8") == 2
    assert metric(after, "genplanner_samples_total", model="diff-8") == 6
    assert metric(after, "genplanner_plans_valid_total", model="diff-8") <= 2
    assert metric(after, "genplanner_batch_rows_count", model="diff-8") == 2 * 4  # 4 steps each
    assert metric(after, "genplanner_batch_rows_sum", model="diff-8") == 2 * 4 * 3
    assert metric(after, "genplanner_request_duration_seconds_count", model="diff-8") == 2
    assert metric(after, "genplanner_compute_duration_seconds_count", model="diff-8") == 2
    assert metric(after, "genplanner_queue_rows") == 0 and metric(after, "genplanner_ready") == 1
    assert 'le="25.0"' in after  # buckets reach tens of seconds
