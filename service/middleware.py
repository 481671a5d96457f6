"""Request id and structured access log, as a plain ASGI middleware.

Every response carries ``X-Request-ID`` (the client's, if it sent a sane one,
else a fresh one), and every request leaves one JSON line on the
``genplanner.access`` logger.  Routes put ``model`` into ``request.state``;
POST /plan requests are counted per model and status here, so refusals that
never reach the planner (413, 415, ...) are counted too.
"""
from __future__ import annotations

import json
import logging
import re
import time
import uuid

from .metrics import ServiceMetrics

access_log = logging.getLogger("genplanner.access")
SANE_ID = re.compile(r"^[A-Za-z0-9._:\-]{1,128}$")


class RequestContext:
    def __init__(self, app, metrics: ServiceMetrics):
        self.app, self.metrics = app, metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        t0 = time.perf_counter()
        headers = dict((k.lower(), v) for k, v in scope.get("headers", []))
        incoming = headers.get(b"x-request-id", b"").decode("latin-1")
        request_id = incoming if SANE_ID.match(incoming) else uuid.uuid4().hex
        state = scope.setdefault("state", {})
        state["request_id"] = request_id
        status = 500

        async def send_with_id(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message = dict(message, headers=[*message.get("headers", []),
                                                 (b"x-request-id", request_id.encode())])
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            seconds = time.perf_counter() - t0
            model = state.get("model", "-")
            if scope["path"] == "/plan" and scope["method"] == "POST":
                self.metrics.on_request(model, status, seconds)
            client = scope.get("client")
            access_log.info(json.dumps({
                "request_id": request_id, "method": scope["method"], "path": scope["path"],
                "status": status, "duration_ms": round(1000 * seconds, 2), "model": model,
                "client": f"{client[0]}:{client[1]}" if client else None,
            }))
