"""Overload, deadlines and shutdown under load, made deterministic with a gated model.

tests/service covers one 503 with a 4-row queue, a 504 for a row stuck in a
running step, and a graceful shutdown with one request in flight.  Here:

- a burst of 10x the queue capacity (in rows, for 1-row and 4-row requests)
  while the worker is busy: exactly the rows that fit are queued and answered
  200, all the others get 503 + Retry-After at once, the queue never passes
  its bound, memory stays bounded, and the next request is answered normally
  (the oracle's exact plan);
- a request whose deadline passes while it is still *queued*: 504, and its
  rows never reach the model;
- SIGTERM-style drain of a real uvicorn with many requests in flight across
  connections: every one of them completes with its exact answer.
"""
from __future__ import annotations

import asyncio
import time
from pathlib import Path

import anyio
import httpx
import pytest
from svc_helpers import gate_model, metric, running, settings, until, loopback_server

from genplanner import codec
from genplanner.astar import astar
from service import create_app

pytestmark = pytest.mark.anyio
MAZE = ["S....#..", ".###.#..", "...#...G"]
ROUTE = [list(c) for c in astar(codec.parse_grid(MAZE).walls, (0, 0), (2, 7))]


def ask(**options) -> dict:
    return {"maze": {"grid": MAZE}, "model": "flow", "steps": 2, **options}


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0  # pragma: no cover - not Linux


@pytest.mark.parametrize("samples", [1, 4])
async def test_burst_of_ten_times_the_queue_gets_503s_for_the_excess(exact_store, samples):
    queue = 8
    async with running(exact_store, max_batch_rows=4, max_queue_rows=queue, max_samples=4) as (app, client):
        gate = gate_model(app, "flow-8")
        first = asyncio.ensure_future(client.post("/plan", json=ask(samples=samples)))
        await until(lambda: gate.waiting == 1)  # the worker is inside a model call: nothing is admitted
        before = rss_mb()
        burst = [asyncio.ensure_future(client.post("/plan", json=ask(samples=samples, seed=i)))
                 for i in range(10 * queue // samples)]
        fits = queue // samples
        await until(lambda: sum(t.done() for t in burst) == len(burst) - fits)
        assert app.state.batcher.queued_rows == fits * samples <= queue
        refused = [t.result() for t in burst if t.done()]
        queued = [t for t in burst if not t.done()]
        assert all(r.status_code == 503 and r.headers["retry-after"] == "1" for r in refused)
        assert all("overloaded" in r.json()["error"]["message"] for r in refused)
        grown = rss_mb() - before
        gate.open()
        answered = [await t for t in queued] + [await first]
        assert [r.status_code for r in answered] == [200] * (fits + 1)
        assert all(r.json()["path"] == ROUTE for r in answered)
        after = await client.post("/plan", json=ask(samples=samples, steps=3))  # normal service right after
        assert after.status_code == 200 and after.json()["path"] == ROUTE and after.json()["validity"]
        text = (await client.get("/metrics")).text
    assert grown < 50, f"the burst grew the process by {grown:.0f} MiB"
    assert metric(text, "genplanner_requests_total", model="flow-8", status="503") == len(burst) - fits
    assert metric(text, "genplanner_requests_total", model="flow-8", status="200") == fits + 2
    assert metric(text, "genplanner_queue_rows") == 0


async def test_deadline_passing_in_the_queue_gives_504_and_the_rows_never_run(exact_store):
    async with running(exact_store, max_batch_rows=1) as (app, client):
        gate = gate_model(app, "flow-8")
        holder = asyncio.ensure_future(client.post("/plan", json=ask(steps=2)))
        await until(lambda: gate.waiting == 1)
        t0 = time.monotonic()
        late = asyncio.ensure_future(client.post("/plan", json=ask(timeout_ms=100)))
        await until(lambda: app.state.batcher.queued_rows == 1)
        # the deadline (arrival + 0.1 s) is set before the rows are queued, so it
        # is at most 0.1 s after this point, however slowly the request was parsed
        queued_at = time.monotonic()
        await until(lambda: time.monotonic() > max(t0 + 0.25, queued_at + 0.15))
        gate.open()
        r = await late
        assert r.status_code == 504 and r.json()["error"]["type"] == "deadline_exceeded"
        assert (await holder).status_code == 200
        await until(lambda: app.state.batcher.active_rows == 0 and app.state.batcher.queued_rows == 0)
        assert len(gate.calls) == 2  # the holder's two steps only
        text = (await client.get("/metrics")).text
    dropped = sum(metric(text, "genplanner_dropped_rows_total", model="flow-8", reason=why)
                  for why in ("deadline", "cancelled"))
    assert dropped == 1
    assert metric(text, "genplanner_requests_total", model="flow-8", status="504") == 1


async def test_drain_with_many_requests_in_flight_completes_all_of_them(exact_store):
    n = 8
    app = create_app(settings(exact_store, max_batch_rows=4, max_queue_rows=64))
    async with loopback_server(app, graceful_s=20) as (server, port, serving):
        gate = gate_model(app, "flow-8")
        clients = [httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=30) for _ in range(n)]
        try:
            flights = [asyncio.ensure_future(c.post("/plan", json=ask(steps=3, seed=i)))
                       for i, c in enumerate(clients)]
            b = app.state.batcher
            await until(lambda: gate.waiting == 1 and b.queued_rows + b.active_rows == n)
            server.drain()  # what SIGTERM does, without re-raising the signal at exit
            gate.open()
            answers = await asyncio.gather(*flights)
        finally:
            for c in clients:
                await c.aclose()
        assert [r.status_code for r in answers] == [200] * n
        assert all(r.json()["path"] == ROUTE and r.json()["seed"] == i for i, r in enumerate(answers))
        with anyio.fail_after(30):
            await serving
