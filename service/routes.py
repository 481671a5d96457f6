"""HTTP routes: thin wrappers over inputs -> planner -> rendering."""
from __future__ import annotations

import asyncio
import time
from typing import Annotated

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from genplanner import codec

from .errors import ServiceError, unavailable
from .inputs import PlanInput, parse_plan_input
from .metrics import ServiceMetrics
from .planner import Plan, Planner
from .schemas import CandidateScore, PlanResponse, Schemas
from .settings import Settings

router = APIRouter()


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_metrics(request: Request) -> ServiceMetrics:
    return request.app.state.metrics


def get_planner(request: Request) -> Planner:
    state = request.app.state
    if getattr(state, "draining", False):
        raise unavailable("the service is shutting down")
    if not getattr(state, "ready", False):
        raise unavailable("models are not loaded yet")
    return state.planner


SettingsDep = Annotated[Settings, Depends(get_settings)]
MetricsDep = Annotated[ServiceMetrics, Depends(get_metrics)]
PlannerDep = Annotated[Planner, Depends(get_planner)]

ERRORS = {code: {"description": text} for code, text in (
    (413, "body larger than GENPLANNER_MAX_BODY_BYTES"), (415, "content type not accepted"),
    (422, "bad option or maze; the message names the field and value"),
    (503, "queue full, not ready or shutting down; see Retry-After"), (504, "deadline passed"))}


@router.post("/plan", response_model=PlanResponse, summary="Plan a path through a maze",
             responses={200: {"content": {"image/png": {}}}, **ERRORS})
async def plan(request: Request, planner: PlannerDep, settings: SettingsDep, metrics: MetricsDep):
    """Body: JSON (maze + options), a raw PNG, or multipart with a PNG file field `maze`
    (options then in the query string or as form fields).  `Accept: image/png` answers
    with the maze and path drawn, metrics in `X-` headers."""
    t0 = time.monotonic()
    schemas: Schemas = request.app.state.schemas
    inp = await parse_plan_input(request, schemas, settings)
    o = inp.options
    job = planner.prepare(inp.maze, o.model, o.steps, o.samples, o.seed, o.return_trajectory,
                          o.return_candidates, o.early_stop)
    request.state.model = job.model.name
    timeout_ms = min(o.timeout_ms or settings.request_timeout_ms, settings.request_timeout_ms)
    client_gone = asyncio.ensure_future(_wait_disconnect(request))
    try:
        result = await planner.run(job, t0 + timeout_ms / 1000.0, client_gone)
    finally:
        client_gone.cancel()
    metrics.on_plan(result)
    total_ms = 1000 * (time.monotonic() - t0)
    if _wants_png(request.headers.get("accept")):
        # drawn at the input's cell size, capped at what the encoder draws (64 px)
        png = await asyncio.to_thread(codec.encode_png, inp.maze, result.mask, min(inp.cell_px, codec.MAX_CELL_PX))
        return Response(png, media_type="image/png", headers=_metric_headers(result, total_ms))
    return JSONResponse(_body(result, inp, total_ms).model_dump())


async def _wait_disconnect(request: Request) -> None:
    """Returns when the client goes away (the body has been read already)."""
    while (await request.receive())["type"] != "http.disconnect":
        pass


def _wants_png(accept: str | None) -> bool:
    """True when the Accept header rates image/png above application/json."""
    q: dict[str, float] = {}
    for part in (accept or "").lower().split(","):
        media, *params = [p.strip() for p in part.split(";")]
        weight = 1.0
        for p in params:
            if p.startswith("q="):
                try:
                    weight = float(p[2:])
                except ValueError:
                    weight = 0.0
        q[media] = max(q.get(media, 0.0), weight)
    png = q.get("image/png", q.get("image/*", 0.0))
    json_ = q.get("application/json", q.get("application/*", q.get("*/*", 0.0)))
    return png > json_


def _mask(inp: PlanInput, mask) -> list[str] | list[list[int]]:
    """A path mask in the input's form."""
    return codec.format_grid(inp.maze, mask) if inp.form == "grid" else codec.mask_matrix(inp.maze, mask)


def _body(p: Plan, inp: PlanInput, total_ms: float) -> PlanResponse:
    m, job = p.metrics, p.job
    candidates = None if p.candidates is None else [
        CandidateScore(path_mask=_mask(inp, c.mask), validity=c.metrics.validity,
                       single_path=c.metrics.single_path, branch_rate=c.metrics.branch_rate,
                       length_ratio=c.metrics.length_ratio, path_length=c.metrics.path_length)
        for c in p.candidates]
    return PlanResponse(
        model=job.model.name, grid_size=job.model.grid_size, sampler=job.model.sampler.name,
        steps=job.steps, samples=job.samples, valid_samples=p.valid_samples, drawn=p.drawn, seed=job.seed,
        path_mask=_mask(inp, p.mask), path=None if m.route is None else [list(c) for c in m.route],
        reachable=m.shortest_length is not None,
        validity=m.validity, single_path=m.single_path, branch_rate=m.branch_rate,
        length_ratio=m.length_ratio, path_length=m.path_length, shortest_length=m.shortest_length,
        canvas=job.canvas, timing_ms={"queue": round(1000 * p.queue_s, 3), "compute": round(1000 * p.compute_s, 3),
                   "total": round(total_ms, 3)},
        trajectory=None if p.trajectory is None else p.trajectory.round(3).tolist(),
        chosen=p.chosen, candidates=candidates)


def _metric_headers(p: Plan, total_ms: float) -> dict[str, str]:
    m, job = p.metrics, p.job
    values = {"Model": job.model.name, "Grid-Size": job.model.grid_size, "Sampler": job.model.sampler.name,
              "Steps": job.steps, "Samples": job.samples, "Valid-Samples": p.valid_samples, "Drawn": p.drawn,
              "Seed": job.seed,
              "Reachable": m.shortest_length is not None, "Canvas": job.canvas,
              "Validity": m.validity, "Single-Path": m.single_path, "Branch-Rate": m.branch_rate,
              "Length-Ratio": m.length_ratio, "Path-Length": m.path_length,
              "Shortest-Length": m.shortest_length,
              "Timing-Ms": f"queue={1000 * p.queue_s:.3f}, compute={1000 * p.compute_s:.3f}, total={total_ms:.3f}"}
    fmt = {True: "true", False: "false", None: "null"}
    return {f"X-{k}": fmt[v] if v is None or isinstance(v, bool) else str(v) for k, v in values.items()}


@router.get("/healthz", summary="Liveness")
@router.get("/v2/health/live", summary="Liveness (KServe v2)")
async def live():
    return {"status": "live"}


@router.get("/readyz", summary="Readiness: models loaded and warmed up")
@router.get("/v2/health/ready", summary="Readiness (KServe v2)")
async def ready(request: Request):
    state = request.app.state
    if getattr(state, "ready", False) and not getattr(state, "draining", False):
        return {"status": "ready", "models": list(state.registry.models),
                "runtimes": {m.name: m.runtime for m in state.registry.models.values()}}
    reason = "shutting down" if getattr(state, "draining", False) else "models not loaded"
    raise ServiceError(503, "not_ready", reason, headers={"Retry-After": "1"})


@router.get("/models", summary="Loaded models and their cards, and the largest maze side planned")
async def models(request: Request):
    registry = getattr(request.app.state, "registry", None)
    planner = getattr(request.app.state, "planner", None)
    return {"models": [] if registry is None else [m.public_card() for m in registry.models.values()],
            "max_side": None if planner is None or registry is None else planner.largest_side}


@router.get("/metrics", summary="Prometheus metrics", response_class=Response)
async def prometheus(metrics: MetricsDep):
    return Response(metrics.render(), media_type=CONTENT_TYPE_LATEST)
