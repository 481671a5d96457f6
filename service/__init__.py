"""The GenPlanner planning service (FastAPI): ``python -m service``.

Modules: settings (environment), registry (models + cards), batcher (step-level
batching, no HTTP), planner (pad, sample, verify, select; no HTTP), inputs and
schemas (the request), routes, mazes (random mazes of genplanner.families),
page (the browser page in static/), metrics (Prometheus), middleware (request
id, access log), app (lifespan and assembly).
"""
from .app import create_app
from .settings import Settings

__all__ = ["Settings", "create_app"]
