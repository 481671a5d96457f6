"""The page: ``GET /`` redirects to ``/ui/``, which serves ``service/static``.

Plain HTML, JavaScript and CSS, no build step: the page talks to this service
only (POST /plan, GET /models, GET /mazes/...), never to another host.
"""
from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import RedirectResponse
from fastapi.staticfiles import StaticFiles

STATIC = Path(__file__).with_name("static")


def install(app: FastAPI) -> None:
    app.mount("/ui", StaticFiles(directory=STATIC, html=True), name="ui")

    @app.get("/", include_in_schema=False)
    async def home():
        return RedirectResponse("ui/")  # relative: works behind a path prefix too
