"""Reading POST /plan: body size limit, content types, maze decoding, options.

Accepted bodies: ``application/json`` (maze + options), ``image/png`` (options
in the query string) and ``multipart/form-data`` with a file field ``maze``
(options as form fields or in the query string).  Everything is checked here;
errors are :class:`~service.errors.ServiceError` 413 / 415 / 422.
"""
from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass

from pydantic import BaseModel, ValidationError
from starlette.datastructures import UploadFile
from starlette.requests import ClientDisconnect, Request

from genplanner import codec
from genplanner.maze import Maze, MazeError

from .errors import ServiceError, maze_error, validation_error
from .schemas import Schemas
from .settings import Settings

CONTENT_TYPES = ("application/json", "image/png", "multipart/form-data")


@dataclass(frozen=True)
class PlanInput:
    maze: Maze
    options: BaseModel  # a Schemas.options instance
    form: str  # "grid" or "walls": the form the answer's path_mask takes
    cell_px: int  # cell size of a PNG answer (the input's, for PNG input)


async def read_body(request: Request, limit: int) -> bytes:
    """The whole body, refusing (413) past ``limit`` bytes, before reading them if declared."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise _too_large(int(declared), limit)
    chunks, size = [], 0
    try:
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise _too_large(size, limit)
            chunks.append(chunk)
    except ClientDisconnect:
        raise ServiceError(499, "client_closed_request", "the client closed the connection") from None
    return b"".join(chunks)


def _too_large(size: int, limit: int) -> ServiceError:
    return ServiceError(413, "body_too_large", f"body is {size} bytes or more; the limit is {limit}", "body")


def _options(schemas: Schemas, values: dict) -> BaseModel:
    try:
        return schemas.options.model_validate(values)
    except ValidationError as exc:
        raise validation_error(exc) from None


async def _decode_png(data: bytes, settings: Settings) -> tuple[Maze, int]:
    """Off the event loop: a large image takes a while to decode and classify."""
    try:
        return await asyncio.to_thread(codec.decode_png_cells, data, max_pixels=settings.max_image_pixels)
    except MazeError as exc:
        raise maze_error(exc) from None


async def parse_plan_input(request: Request, schemas: Schemas, settings: Settings) -> PlanInput:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype not in CONTENT_TYPES:
        raise ServiceError(415, "unsupported_media_type",
                           f"content-type {ctype or '(none)'!r} is not accepted; use one of {list(CONTENT_TYPES)}",
                           "content-type")
    body = await read_body(request, settings.max_body_bytes)
    query = dict(request.query_params)
    if ctype == "image/png":
        options = _options(schemas, query)  # checked first: cheaper than the image
        maze, k = await _decode_png(body, settings)
        return PlanInput(maze, options, "grid", k)
    if ctype == "multipart/form-data":
        return await _parse_multipart(request, body, query, schemas, settings)
    # JSON parsing and validation of a body up to MAX_BODY_BYTES can take a while: off the event loop
    return await asyncio.to_thread(_parse_json, body, query, schemas)


def _parse_json(body: bytes, query: dict, schemas: Schemas) -> PlanInput:
    try:
        data = json.loads(body)
    except (ValueError, RecursionError) as exc:
        raise ServiceError(422, "invalid_json", f"body is not valid JSON: {exc}", "body") from None
    if not isinstance(data, dict):
        raise ServiceError(422, "invalid_json", f"body must be a JSON object, got {type(data).__name__}", "body")
    try:
        req = schemas.request.model_validate({**query, **data})
    except ValidationError as exc:
        raise validation_error(exc) from None
    options = schemas.options.model_validate(req.model_dump(exclude={"maze"}))
    m = req.maze
    try:
        if m.grid is not None:
            return PlanInput(codec.parse_grid(m.grid), options, "grid", 8)
        return PlanInput(codec.parse_walls(m.model_dump()), options, "walls", 8)
    except MazeError as exc:
        raise maze_error(exc) from None


async def _parse_multipart(request: Request, body: bytes, query: dict, schemas: Schemas,
                           settings: Settings) -> PlanInput:
    sent = False

    async def replay():  # hand the body we already read (and size-checked) to the form parser
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return {"type": "http.disconnect"}

    try:
        form = await Request(request.scope, replay).form(max_files=1, max_fields=16,
                                                         max_part_size=settings.max_body_bytes)
    except Exception as exc:  # noqa: BLE001 - HTTPException(400) or the parser's own errors: bad input
        detail = getattr(exc, "detail", None) or str(exc)
        raise ServiceError(422, "invalid_multipart", f"multipart body could not be parsed: {detail}", "body") from None
    try:
        upload = form.get("maze")
        if not isinstance(upload, UploadFile):
            raise ServiceError(422, "invalid_request", "multipart body needs a file field 'maze' (a PNG)", "maze")
        fields = {k: v for k, v in form.items() if k != "maze"}
        if any(not isinstance(v, str) for v in fields.values()):
            raise ServiceError(422, "invalid_request", "only the field 'maze' may be a file", "body")
        options = _options(schemas, {**query, **fields})
        data = await upload.read()
    finally:
        await form.close()
    maze, k = await _decode_png(data, settings)
    return PlanInput(maze, options, "grid", k)
