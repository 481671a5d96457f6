"""Random mazes of :mod:`genplanner.families`, for the page's editor and for
anyone who wants a maze to try: ``GET /mazes/families`` and ``GET /mazes/random``.

A random maze answers in the walls form that POST /plan reads as its ``maze``,
with the seed that drew it (the same seed, family and size draw the same maze).
Sides are bounded by the largest served model: no model plans a larger maze.
"""
from __future__ import annotations

import asyncio
import secrets
from typing import Annotated, Literal

import numpy as np
from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

from genplanner import codec, families

from .errors import ServiceError
from .routes import ERRORS, PlannerDep

router = APIRouter(prefix="/mazes")
Family = Literal[families.FAMILIES]  # the OpenAPI schema lists the names; others get 422


class WallsMaze(BaseModel):
    walls: list[list[int]] = Field(description="H x W matrix, 1 = wall")
    start: list[int] = Field(description="[row, col]")
    goal: list[int] = Field(description="[row, col]")


class RandomMaze(BaseModel):
    family: str
    seed: int = Field(description="the seed used (drawn at random when not given)")
    maze: WallsMaze = Field(description="POST /plan's `maze`, walls form")


class Families(BaseModel):
    families: list[str]


@router.get("/families", response_model=Families, summary="The maze families of GET /mazes/random")
async def family_names():
    return Families(families=list(families.FAMILIES))


@router.get("/random", response_model=RandomMaze, summary="A random maze of one family",
            responses={code: ERRORS[code] for code in (422, 503)})
async def random_maze(
        planner: PlannerDep,
        family: Annotated[Family, Query(description="one of GET /mazes/families")],
        height: Annotated[int, Query(ge=1, description="rows, at most the largest maze served (GENPLANNER_MAX_GRID)")],
        width: Annotated[int, Query(ge=1, description="columns, at most the largest maze served (GENPLANNER_MAX_GRID)")],
        seed: Annotated[int | None, Query(ge=0, le=2**63 - 1, description="same seed, same maze")] = None):
    largest = planner.largest_side
    for name, side in (("height", height), ("width", width)):
        if side > largest:
            raise ServiceError(422, "invalid_request",
                               f"{name}: at most {largest} (the largest maze served), got {side}", name)
    seed = secrets.randbits(63) if seed is None else seed
    try:  # a large lattice maze takes a while: off the event loop
        maze = await asyncio.to_thread(families.sample_maze, family, height, width, np.random.default_rng(seed))
    except (ValueError, RuntimeError) as exc:  # too small for the family, or no route found
        raise ServiceError(422, "invalid_request", str(exc), "height" if height <= width else "width") from None
    return RandomMaze(family=family, seed=seed, maze=WallsMaze(**codec.format_walls(maze)))
