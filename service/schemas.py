"""Request and response schemas of POST /plan.

The option bounds come from the settings, so the classes are built per app by
:func:`build_schemas`; /docs then shows the bounds this server enforces.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .settings import Settings

Bit = Annotated[int, Field(ge=0, le=1)]
# strict: a cell is two JSON integers, not "0" or true
Cell = Annotated[list[Annotated[int, Field(strict=True)]], Field(min_length=2, max_length=2, description="[row, col]")]


class MazeInput(BaseModel):
    """Either ``grid`` or ``walls`` + ``start`` + ``goal``."""

    model_config = ConfigDict(extra="forbid")
    grid: list[str] | str | None = Field(
        None, description="rows of '#' wall, '.' free, 'S' start, 'G' goal ('*' reads as free)",
        examples=[["S..#", ".#..", "..#G"]])
    walls: list[list[Bit]] | None = Field(None, description="H x W matrix, 1 = wall")
    start: Cell | None = None
    goal: Cell | None = None

    @model_validator(mode="after")
    def _one_form(self) -> "MazeInput":
        if (self.grid is None) == (self.walls is None):
            raise ValueError("give either grid, or walls with start and goal")
        if self.grid is not None and (self.start is not None or self.goal is not None):
            raise ValueError("start and goal go with walls; in a grid they are the 'S' and 'G' cells")
        if self.walls is not None and (self.start is None or self.goal is None):
            raise ValueError("walls needs start and goal")
        return self


class Timing(BaseModel):
    queue: float = Field(description="ms from submit to the first model call")
    compute: float = Field(description="ms from the first model call to the last")
    total: float = Field(description="ms in the service, parsing and scoring included")


PathMask = Annotated[list[str] | list[list[int]], Field(
    description="predicted path cells P on free cells, in the input's form: grid rows with '*', "
                "or a 0/1 matrix for walls input")]


class CandidateScore(BaseModel):
    """One best-of-K candidate: its path cells and metrics."""

    path_mask: PathMask
    validity: bool
    single_path: bool
    branch_rate: float
    length_ratio: float | None
    path_length: int | None


class PlanResponse(BaseModel):
    model: str
    grid_size: int
    sampler: str
    steps: int
    samples: int
    valid_samples: int = Field(description="how many of the K candidates were valid")
    drawn: int = Field(description="candidates sampled: samples, or fewer with early_stop")
    seed: int = Field(description="the seed used (drawn at random when not given)")
    path_mask: PathMask
    path: list[list[int]] | None = Field(description="executable start->goal route inside P; null if invalid")
    reachable: bool = Field(description="whether any route joins start and goal (A* on the maze); "
                                        "false means no plan can be valid")
    validity: bool
    single_path: bool
    branch_rate: float
    length_ratio: float | None
    path_length: int | None
    shortest_length: int | None
    canvas: int = Field(description="side of the square grid the net ran on (the maze padded with walls)")
    timing_ms: Timing
    trajectory: list[list[list[float]]] | None = Field(
        None, description="x̂_0 estimate per step (steps x H x W), when return_trajectory is true")
    chosen: int = Field(0, description="index of the chosen candidate (0..samples-1)")
    candidates: list[CandidateScore] | None = Field(
        None, description="every candidate in sampling order, when return_candidates is true; "
                          "the answer's path_mask and metrics are those of candidates[chosen]")


@dataclass(frozen=True)
class Schemas:
    options: type[BaseModel]  # the options alone (query parameters / form fields)
    request: type[BaseModel]  # the JSON body: options + maze


def build_schemas(s: Settings) -> Schemas:
    class PlanOptions(BaseModel):
        model_config = ConfigDict(extra="forbid", protected_namespaces=())
        model: str = Field("flow", min_length=1, max_length=64,
                           description="'flow', 'diff' or 'cnn' (smallest fitting model of that kind), "
                                       "or a loaded model's name")
        steps: int | None = Field(None, ge=1, le=s.max_steps,
                                  description="sampler steps; default from the model card, at most its max_steps")
        samples: int = Field(1, ge=1, le=s.max_samples,
                             description="best-of-K: candidates sampled in one batch, candidate i on symmetry "
                                         "i mod 8 of the maze (turned or mirrored, then mapped back); a one-shot "
                                         "CNN is deterministic, so its candidates 8 and up repeat 0-7")
        seed: int | None = Field(None, ge=0, le=2**63 - 1, description="same seed, same answer")
        early_stop: bool = Field(False, description="draw the K candidates in waves of 1, 1, 2, 4, ... and "
                                 "stop after the first wave with a valid single-path candidate (the answer is "
                                 "then the best drawn; `drawn` says how many). The verified preset at 48x48: "
                                 "model=flow-48-1step&samples=16&early_stop=true")
        return_trajectory: bool = Field(False, description="include x̂_0 per step (JSON answers only)")
        return_candidates: bool = Field(False, description="include every candidate's path_mask and "
                                                           "metrics (JSON answers only)")
        timeout_ms: int | None = Field(None, ge=1, le=s.request_timeout_ms,
                                       description="deadline for this request; 504 when it passes")

    class PlanRequest(PlanOptions):
        maze: MazeInput

    return Schemas(PlanOptions, PlanRequest)


def inline_refs(schema: dict) -> dict:
    """A JSON schema with its ``$defs`` substituted in (for openapi_extra)."""
    defs = schema.pop("$defs", {})

    def sub(node):
        if isinstance(node, dict):
            if "$ref" in node:
                return sub(dict(defs[node["$ref"].rsplit("/", 1)[-1]]))
            return {k: sub(v) for k, v in node.items()}
        if isinstance(node, list):
            return [sub(v) for v in node]
        return node

    return sub(schema)


def openapi_extra(schemas: Schemas) -> dict:
    """Request body (three content types) and query parameters of POST /plan."""
    options = inline_refs(schemas.options.model_json_schema())
    params = [{"name": name, "in": "query", "required": False, "schema": prop,
               "description": prop.get("description", "")}
              for name, prop in options["properties"].items()]
    form = {"type": "object", "required": ["maze"],
            "properties": {"maze": {"type": "string", "format": "binary", "description": "the maze as a PNG"},
                           **options["properties"]}}
    return {
        "parameters": params,
        "requestBody": {"required": True, "content": {
            "application/json": {"schema": inline_refs(schemas.request.model_json_schema())},
            "image/png": {"schema": {"type": "string", "format": "binary"}},
            "multipart/form-data": {"schema": form},
        }},
    }
