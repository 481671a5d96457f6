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


async def run_against_app(store, steps: int, **spec) -> tuple[dict, str]:
    """loadgen.run against a loopback server of the test store; (result, /metrics text after).
    The window starts once every client has an answer, so a generous max_warmup_s costs
    nothing on an idle machine and keeps a loaded one (every core busy) steady."""
    body = json.dumps({"maze": {"grid": MAZE}, "steps": steps, "seed": 3}).encode()
    async with loopback_server(create_app(settings(store))) as (server, port, serving):
        res = await loadgen.run({"url": f"http://127.0.0.1:{port}/plan",
                                 "bodies_b64": [base64.b64encode(body).decode()], "max_warmup_s": 60, **spec})
        async with httpx.AsyncClient() as client:
            text = (await client.get(f"http://127.0.0.1:{port}/metrics")).text
    return res, text


async def test_loadgen_closed_loop_is_bounded_and_counts_every_answer(store):
    res, text = await run_against_app(store, 2, clients=4, duration_s=0.5, warmup_s=0.1, max_requests=40)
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


async def test_loadgen_reads_the_servers_batch_counters_over_the_window(store):
    res, text = await run_against_app(store, 2, clients=2, duration_s=0.6, warmup_s=0.1, max_requests=10**6,
                                      metrics_model="flow-8")
    total_rows = metric(text, "genplanner_batch_rows_sum", model="flow-8")
    # the window saw some, not all, of the rows; each call carries 1..2 rows (2 clients)
    assert 0 < res["window_rows"] < total_rows
    assert res["window_calls"] <= res["window_rows"] <= 2 * res["window_calls"]
    assert res["window_rows_s"] >= 0.6
    # 2 steps per plan.  Every answer in the window had its rows there, but for the plan
    # each client had in flight when it opened; and every row belongs to a request that
    # was answered or was one of the 2 cut off at the end
    assert res["ok_in_window"] >= 1
    assert res["ok_in_window"] - 2 <= res["window_rows"] / 2 <= res["answered"] + 2


async def test_loadgen_without_a_metrics_model_reads_no_counters(store):
    res, _ = await run_against_app(store, 1, clients=1, duration_s=0.2, warmup_s=0.05, max_requests=50)
    assert res["window_rows"] is None and res["window_calls"] is None
