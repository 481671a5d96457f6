"""Service settings, read from ``GENPLANNER_*`` environment variables.

Built where the app is built (``create_app`` / ``python -m service``), never
at import, so tests pass their own ``Settings(...)``.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from genplanner.runtimes import DEFAULT_RUNTIME, RUNTIMES, check_runtime


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GENPLANNER_", protected_namespaces=())

    model_store: Path = Field(Path("model_store"), description="folder of <name>.pt (TorchScript) + <name>.json cards")
    host: str = Field("127.0.0.1", description="address uvicorn binds")
    port: int = Field(8000, ge=0, le=65535)
    runtime: str = Field(DEFAULT_RUNTIME, description=f"what runs the nets: one of {list(RUNTIMES)}; "
                         "torchscript is the export format and the reference (genplanner.runtimes)")
    runtime_cache: Path | None = Field(None, description="folder of converted nets, by sha256 of the .pt "
                                       "(default: <model_store>/.runtime-cache)")
    threads: int = Field(max(1, os.cpu_count() or 1), ge=1, le=256, description="torch intra-op threads of the worker")
    max_batch_rows: int = Field(64, ge=1, le=4096, description="rows per model call; 1 turns batching off")
    max_wait_ms: float = Field(2.0, ge=0, le=1000,
                               description="how long a fresh batch waits for more rows before its first step")
    max_queue_rows: int = Field(512, ge=1, description="rows waiting to join a batch; beyond this requests get 503")
    request_timeout_ms: int = Field(30_000, ge=1, description="deadline of a request (a request may ask for less)")
    max_body_bytes: int = Field(2_000_000, ge=64, description="largest request body; larger gets 413")
    max_image_pixels: int = Field(2048 * 2048, ge=1,
                                  description="largest PNG (width x height), checked before decoding")
    max_steps: int = Field(50, ge=1, le=1000, description="upper bound of `steps` (the card's max_steps also applies)")
    canvas: Literal["auto", "model", "fit"] = Field(
        "auto", description="grid a maze is padded to: 'model' = the model's square grid; 'fit' = the square of "
                            "the maze's longer side rounded up to the net's down-sampling multiple (fully "
                            "convolutional nets; less compute for small mazes); 'auto' = the canvas the model's "
                            "card names (`canvas`), else 'model'")
    max_grid: int = Field(128, ge=1, le=1024,
                          description="largest maze side served; a maze larger than every model's grid runs on "
                                      "the largest fully convolutional net at its own size rounded up to the net's "
                                      "multiple (larger gets 422)")
    max_samples: int = Field(16, ge=1, le=1024, description="upper bound of `samples` (best-of-K)")
    shutdown_timeout_s: float = Field(30.0, ge=0, description="how long shutdown waits for in-flight rows")
    log_level: str = Field("info", description="python logging level")

    @field_validator("runtime")
    @classmethod
    def _known_runtime(cls, v: str) -> str:
        return check_runtime(v)

    @model_validator(mode="after")
    def _samples_fit_queue(self) -> "Settings":
        if self.max_samples > self.max_queue_rows:
            raise ValueError(f"max_samples ({self.max_samples}) must be <= max_queue_rows ({self.max_queue_rows}), "
                             "or a request of max_samples could never be queued")
        return self
