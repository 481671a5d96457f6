"""Helpers of the service tests: tiny and oracle models, a running app behind
httpx, and a gated model (each call waits for the test's permission)."""
from __future__ import annotations

import json
import threading
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path

import httpx
import torch
from torch import nn

from genplanner import selfcond
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import SAMPLERS
from service import Settings, create_app

MAZE = ["S..#", ".#..", "..#G"]  # 3x4, padded to 8x8
TINY = dict(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(1,))


def tiny_unet(kind: str, seed: int, conditioning: str = "all", self_cond: bool = False) -> UNet:
    torch.manual_seed(seed)
    cnn = kind == "cnn"
    net = UNet(UNetConfig(**TINY, time_embedding=not cnn, use_x=not cnn, conditioning=conditioning,
                          self_cond=self_cond))
    nn.init.normal_(net.head.weight, std=0.3)  # the head starts at zero; make outputs non-trivial
    if self_cond:  # the x̂_0 input matters from the start
        nn.init.normal_(net.stem.weight[:, -1:], std=1.0)
    return net.eval()


def write_model(store: Path, name: str, kind: str, size: int, scripted, conditioning: str = "all") -> None:
    scripted.save(str(store / f"{name}.pt"))
    sampler = SAMPLERS[kind]
    card = {"name": name, "kind": kind, "grid_size": size, "sampler": sampler.name,
            "default_steps": min(sampler.default_steps, 4), "max_steps": sampler.max_steps,
            "conditioning": conditioning, "parameters": 0, "config": {}, "training": {"steps": 0, "history": [1]},
            "data_seed": 0, "eval": {}, "latency_ms_per_call": {}, "torch_version": torch.__version__}
    (store / f"{name}.json").write_text(json.dumps(card))


class FlowOracle(nn.Module):
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        x0 = 1.0 - 2.0 * cond[:, :1]
        return (x_t - x0) / t.reshape(-1, 1, 1, 1).clamp_min(1e-6)


class CnnOracle(nn.Module):
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return 1.0 - 2.0 * cond[:, :1]


def settings(store, **overrides) -> Settings:
    values = dict(model_store=store, threads=1, max_wait_ms=0.0, max_batch_rows=16, max_queue_rows=64,
                  max_samples=8, max_steps=50, request_timeout_ms=20_000, shutdown_timeout_s=5.0)
    return Settings(**{**values, **overrides})


@asynccontextmanager
async def client_for(app):
    """Run the app's lifespan and talk to it over ASGI."""
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://planner") as client:
            yield client


@asynccontextmanager
async def running(store, **overrides):
    app = create_app(settings(store, **overrides))
    async with client_for(app) as client:
        yield app, client


class Gate:
    """Wraps a model so each call waits for a permit (``release``) unless the
    gate is ``open``.  Records the t of every call, and counts waiting callers."""

    def __init__(self, fn):
        self.fn = fn
        self.self_cond = selfcond.wants(fn)  # a gated self-conditioned net is fed as the net is
        self.cv = threading.Condition()
        self.permits = 0
        self.is_open = False
        self.waiting = 0
        self.calls: list = []

    def __call__(self, x, t, cond):
        with self.cv:
            self.waiting += 1
            self.cv.notify_all()
            ok = self.cv.wait_for(lambda: self.is_open or self.permits > 0, timeout=20)
            assert ok, "gate never opened"
            if not self.is_open:
                self.permits -= 1
            self.waiting -= 1
            self.calls.append(t.clone())
            self.cv.notify_all()
        return self.fn(x, t, cond)

    def release(self, n: int = 1) -> None:
        with self.cv:
            self.permits += n
            self.cv.notify_all()

    def open(self) -> None:
        with self.cv:
            self.is_open = True
            self.cv.notify_all()

    def wait_until(self, predicate, timeout: float = 20.0) -> None:
        with self.cv:
            assert self.cv.wait_for(lambda: predicate(self), timeout=timeout), "gate condition not reached"


def gate_model(app, name: str) -> Gate:
    """Swap a loaded model's module for a gated one (the registry hands it out)."""
    models = app.state.registry.models
    gate = Gate(models[name].module)
    models[name] = replace(models[name], module=gate)
    return gate


def metric(text: str, name: str, **labels) -> float:
    """The value of one sample in Prometheus text (0 if absent)."""
    want = ",".join(f'{k}="{v}"' for k, v in labels.items())
    for line in text.splitlines():
        if line.startswith(name + ("{" + want + "}" if want else " ")):
            return float(line.rsplit(" ", 1)[1])
    return 0.0


async def until(predicate, timeout: float = 20.0) -> None:
    """Poll ``predicate`` on the event loop (other tasks keep running)."""
    import anyio

    with anyio.fail_after(timeout):
        while not predicate():
            await anyio.sleep(0.002)


@asynccontextmanager
async def loopback_server(app, graceful_s: float = 10.0):
    """A real uvicorn (DrainingServer) for ``app`` on a free 127.0.0.1 port.

    Yields (server, port, serving) once it has started; on exit it forces the
    server down if the test did not already wait for it to finish."""
    import asyncio
    import socket

    import anyio
    import uvicorn

    from service.__main__ import DrainingServer

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(app, lifespan="on", log_level="warning", access_log=False,
                            timeout_graceful_shutdown=graceful_s)
    server = DrainingServer(config, app)
    serving = asyncio.ensure_future(server.serve(sockets=[sock]))
    try:
        with anyio.fail_after(30):
            while not server.started:
                assert not serving.done(), "server failed to start"
                await asyncio.sleep(0.01)
        yield server, port, serving
    finally:
        if not serving.done():
            server.should_exit = server.force_exit = True
            await serving
