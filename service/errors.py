"""Typed HTTP errors: every refusal is JSON ``{"error": {status, type, field, message}}``.

Input is checked where it enters and mapped here to 413 / 415 / 422 / 503 /
504; nothing a client sends should reach the generic 500 handler.
"""
from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from genplanner.maze import MazeError

log = logging.getLogger("genplanner.service")


class ServiceError(Exception):
    """An error with an HTTP status, a machine-readable type and the field at fault."""

    def __init__(self, status: int, type_: str, message: str, field: str | None = None,
                 headers: dict[str, str] | None = None):
        super().__init__(message)
        self.status, self.type, self.message, self.field = status, type_, message, field
        self.headers = headers or {}

    def response(self) -> JSONResponse:
        body = {"status": self.status, "type": self.type, "field": self.field, "message": self.message}
        return JSONResponse({"error": body}, status_code=self.status, headers=self.headers)


def unavailable(message: str, retry_after_s: int = 1) -> ServiceError:
    return ServiceError(503, "unavailable", message, headers={"Retry-After": str(retry_after_s)})


def maze_error(exc: MazeError, prefix: str = "maze") -> ServiceError:
    field = prefix if exc.field in ("maze", prefix) else f"{prefix}.{exc.field}"
    return ServiceError(422, "invalid_maze", str(exc), field)


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def validation_error(exc: ValidationError | RequestValidationError, prefix: str = "") -> ServiceError:
    """422 naming the first bad field and its value (pydantic's own message)."""
    err = exc.errors()[0]
    loc = [str(p) for p in err.get("loc", ()) if p not in ("body", "query")]
    field = ".".join(([prefix] if prefix else []) + loc) or (prefix or "body")
    message = f"{field}: {err.get('msg', 'invalid')}"
    if "input" in err and err.get("type") != "missing":
        message += f" (got {_short(err['input'])})"
    return ServiceError(422, "invalid_request", message, field)


def install(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service(request: Request, exc: ServiceError):
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def _request_validation(request: Request, exc: RequestValidationError):
        return validation_error(exc).response()

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        err = ServiceError(exc.status_code, "http", str(exc.detail), headers=dict(exc.headers or {}))
        return err.response()

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):  # a bug, not bad input
        log.exception("unhandled error", extra={"path": request.url.path})
        return ServiceError(500, "internal", "internal error").response()
