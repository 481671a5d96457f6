"""bench/loadgen.py against a real loopback uvicorn: closed loop, bounded, and
its counts agree with what the server saw."""
from __future__ import annotations

import base64
import json

import httpx
import pytest
from svc_helpers import MAZE, metric, settings, loopback_server

from bench import loadgen
from service import create_app

pytestmark = pytest.mark.anyio


async def test_loadgen_closed_loop_is_bounded_and_counts_every_answer(store):
    app = create_app(settings(store))
    body = json.dumps({"maze": {"grid": MAZE}, "steps": 2, "seed": 3}).encode()
    async with loopback_server(app) as (server, port, serving):
        res = await loadgen.run({"url": f"http://127.0.0.1:{port}/plan",
                                 "bodies_b64": [base64.b64encode(body).decode()], "clients": 4,
                                 "duration_s": 0.5, "warmup_s": 0.1, "max_warmup_s": 5, "max_requests": 40})
        async with httpx.AsyncClient() as client:
            text = (await client.get(f"http://127.0.0.1:{port}/metrics")).text
    assert res["issued"] <= 40 and res["answered"] == sum(res["status"].values())
    assert res["status"].get("200", 0) == res["answered"] > 0 and not res["errors"]
    assert res["steady"] and res["ok_in_window"] <= res["answered"]
    assert res["cpu_window_s"] is not None and res["cpu_window_s"] >= 0
    assert len(res["latencies_ms"]) == res["ok_in_window"]
    # every answer the load generator counted is a plan the server counted
    assert metric(text, "genplanner_plans_total", model="flow-8") >= res["answered"]


async def test_loadgen_refuses_non_loopback_targets():
    with pytest.raises(SystemExit, match="loopback only"):
        await loadgen.run({"url": "http://example.com/plan", "bodies_b64": [], "clients": 1, "duration_s": 1})
