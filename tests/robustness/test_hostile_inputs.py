"""Hostile inputs, each with its expected status, against the ASGI app.

The cases are ``bench.hostile_inputs.CASES`` (the same bytes the benchmark
sends to a real server for the table in docs/benchmarks.md): truncated and
corrupt PNGs, 1x1 and 10,000 x 10,000-pixel headers (a few bytes, never
decoded), palette / 16-bit / alpha PNGs, JSON with NaN, deep nesting, 10 MB
strings (413 under the default 2 MB limit), wrong row lengths, two starts,
start on a wall, unsolvable mazes (200: validity false, shortest_length null).
Every refusal must be the typed JSON error; every answer a plan.  A case that
exposes a known bug in service/ is a strict xfail naming it.

Settings are the service defaults (body limit, pixel limit) except that the
store holds one tiny flow-8 net.
"""
from __future__ import annotations

import httpx
import pytest
from svc_helpers import settings as svc_settings
from svc_helpers import tiny_unet, write_model

from bench.hostile_inputs import CASES, Case
from service import Settings, create_app

pytestmark = pytest.mark.anyio


@pytest.fixture(scope="module")
def anyio_backend():  # one event loop for the module, so one app serves every case
    return "asyncio"


@pytest.fixture(scope="module")
async def client(tmp_path_factory):
    import torch

    store = tmp_path_factory.mktemp("hostile_store")
    write_model(store, "flow-8", "flow", 8, torch.jit.script(tiny_unet("flow", 1)))
    defaults = Settings(model_store=store)  # the real limits, not the test helper's smaller ones
    app = create_app(svc_settings(store, max_body_bytes=defaults.max_body_bytes,
                                  max_image_pixels=defaults.max_image_pixels, max_samples=defaults.max_samples,
                                  max_queue_rows=defaults.max_queue_rows))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)  # a bug shows as a 500
        async with httpx.AsyncClient(transport=transport, base_url="http://planner", timeout=60) as c:
            yield c


def _param(case: Case):
    marks = [pytest.mark.xfail(strict=True, reason=f"bug in service/: {case.known_bug}")] if case.known_bug else []
    return pytest.param(case, id=case.name, marks=marks)


async def send(client: httpx.AsyncClient, case: Case) -> httpx.Response:
    body = case.body()
    headers = dict(case.headers)
    if case.content_type is not None:
        headers["content-type"] = case.content_type
    content = body
    if case.chunked:
        async def pieces():
            for i in range(0, len(body), 256 * 1024):
                yield body[i:i + 256 * 1024]
        content = pieces()
    return await client.post(case.target, content=content, headers=headers)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
async def test_hostile_input_gets_its_status(client, case):
    r = await send(client, case)
    again = await client.post("/plan", json={"maze": {"grid": ["S..#", ".#..", "..#G"]}, "seed": 1})
    assert again.status_code == 200 and again.json()["shortest_length"] == 5  # still answering normally
    assert r.status_code == case.expect, r.text[:300]
    if case.expect != 200:
        err = r.json()["error"]
        assert err["status"] == case.expect and err["type"] and err["message"]
    elif case.check:
        data = r.json() if r.headers["content-type"].startswith("application/json") else None
        assert case.check(r.status_code, data) is None, case.check(r.status_code, data)


async def test_nothing_is_left_queued_after_the_cases(client):
    metrics = (await client.get("/metrics")).text
    assert "genplanner_queue_rows 0.0" in metrics and "genplanner_active_rows 0.0" in metrics
