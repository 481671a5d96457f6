"""The service under a real uvicorn on a loopback port: a round trip, a client
that disconnects mid-plan, and graceful shutdown with a request in flight."""
from __future__ import annotations

import asyncio
import json

import anyio
import httpx
import pytest
from svc_helpers import MAZE, gate_model, metric, settings, until, loopback_server

from genplanner import codec
from service import create_app

pytestmark = pytest.mark.anyio


async def test_real_server_round_trip_disconnect_and_shutdown(store):
    app = create_app(settings(store))
    async with loopback_server(app, graceful_s=10) as (server, port, serving):
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=20) as client:
            # a round trip, JSON in and PNG out
            r = await client.post("/plan", json={"maze": {"grid": MAZE}, "seed": 1}, headers={"accept": "image/png"})
            assert r.status_code == 200 and r.headers["x-model"] == "flow-8" and r.headers["x-request-id"]
            assert codec.decode_png(r.content).shape == (3, 4)
            assert (await client.get("/readyz")).status_code == 200

            # a client that hangs up mid-plan: its rows are dropped
            gate = gate_model(app, "flow-8")
            body = json.dumps({"maze": {"grid": MAZE}, "samples": 2, "steps": 10}).encode()
            _, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.write(b"POST /plan HTTP/1.1\r\nHost: planner\r\nContent-Type: application/json\r\n"
                         b"Content-Length: %d\r\n\r\n" % len(body) + body)
            await writer.drain()
            await until(lambda: gate.waiting == 1)
            writer.close()
            text = lambda: app.state.metrics.render().decode()  # noqa: E731
            await until(lambda: metric(text(), "genplanner_requests_total", model="flow-8", status="499") == 1)
            gate.open()
            await until(lambda: metric(text(), "genplanner_dropped_rows_total",
                                       model="flow-8", reason="cancelled") == 2)
            assert len(gate.calls) < 10

            # graceful shutdown: the request in flight finishes, new ones are refused
            gate = gate_model(app, "flow-8")
            in_flight = asyncio.ensure_future(client.post("/plan", json={"maze": {"grid": MAZE}}))
            await until(lambda: gate.waiting == 1)
            server.drain()  # what SIGTERM does (handle_exit), without re-raising the signal at exit
            assert app.state.draining
            try:
                late = await client.post("/plan", json={"maze": {"grid": MAZE}})
                assert late.status_code == 503
            except httpx.TransportError:  # or the listener is already closed
                pass
            gate.open()
            assert (await in_flight).status_code == 200
        with anyio.fail_after(30):
            await serving
