"""The FastAPI app: settings in, models loaded and warmed up in ``lifespan``.

Start-up: load every model of the store, run a warm-up step on each, start the
batcher's worker thread, then report ready.  Shut-down: stop taking requests
(503), let in-flight rows finish (up to ``shutdown_timeout_s``), stop the worker.

Only the batcher's worker runs torch on ``threads`` threads.  The event loop
and the threads of ``asyncio.to_thread`` (model loading, candidate scoring)
run torch on one: a second OpenMP team anywhere in the process, even an idle
one, made every model call of the worker slower (measured 2026-12-18, commit e0397dd: a
10-step ``flow-48`` request took ~700 ms in the batcher after a 2-thread team
had converted float16 weights at load, ~210 ms without one).
"""
from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from . import errors, mazes, page
from .batcher import Batcher
from .metrics import ServiceMetrics
from .middleware import RequestContext
from .planner import Planner
from .registry import Registry, warm_up
from .routes import router
from .schemas import build_schemas, openapi_extra
from .settings import Settings
from .threads import one_torch_thread

log = logging.getLogger("genplanner.service")


@asynccontextmanager
async def lifespan(app: FastAPI):
    s: Settings = app.state.settings
    metrics: ServiceMetrics = app.state.metrics
    one_torch_thread()  # the event loop's thread; the batcher's worker sets its own `threads`
    asyncio.get_running_loop().set_default_executor(
        ThreadPoolExecutor(thread_name_prefix="genplanner-io", initializer=one_torch_thread))
    registry = await asyncio.to_thread(Registry.load, s.model_store, s.runtime, s.threads, s.runtime_cache)
    # Nets on ONNX Runtime run in its own thread pool (genplanner.runtimes); torch is then left with
    # the samplers' elementwise updates, and a torch team of `threads` beside that pool slowed each
    # call (flow-48, batch 8: 87-89 ms with 2 torch threads, 70-71 ms with one; 2026-12-24).
    torch_threads = s.threads if any(m.runtime == "torchscript" for m in registry.models.values()) else 1
    batcher = Batcher(s.max_batch_rows, s.max_wait_ms, s.max_queue_rows, torch_threads,
                      on_step=metrics.on_step, on_drop=metrics.on_drop)
    # warm up on the batcher's own thread: it is then the only thread with an OpenMP team
    await asyncio.wrap_future(batcher.start(lambda: [warm_up(m) for m in registry.models.values()]))
    metrics.watch_batcher(batcher)
    app.state.registry, app.state.batcher = registry, batcher
    app.state.planner = Planner(registry, batcher, s.max_steps, s.max_samples, s.canvas, s.max_grid)
    app.state.ready = bool(registry.models)
    metrics.models_loaded.set(len(registry.models))
    metrics.watch_runtimes(registry.models.values())
    metrics.ready.set(int(app.state.ready))
    if not registry.models:
        log.warning("no models in %s: /readyz stays 503", s.model_store)
    log.info("ready: %s", ", ".join(registry.models) or "no models")
    try:
        yield
    finally:
        app.state.draining, app.state.ready = True, False
        metrics.ready.set(0)
        await asyncio.to_thread(batcher.close, s.shutdown_timeout_s)
        log.info("batcher stopped")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    app = FastAPI(title="GenPlanner", version="0.1.0", lifespan=lifespan,
                  description="Generative path planning in grid mazes: POST /plan with a maze (JSON or PNG).")
    app.state.settings = settings
    app.state.metrics = ServiceMetrics()
    app.state.schemas = build_schemas(settings)
    app.state.ready = app.state.draining = False
    errors.install(app)
    app.include_router(router)
    app.include_router(mazes.router)
    page.install(app)
    app.add_middleware(RequestContext, metrics=app.state.metrics)

    def openapi():  # /plan reads its own body (3 content types): describe it here
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description,
                                 routes=app.routes)
            op = schema["paths"]["/plan"]["post"]
            op.update(openapi_extra(app.state.schemas))
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app
