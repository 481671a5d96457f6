"""The exported model file: TorchScript whose weights are stored in half precision.

A 4-block U-Net holds 4.7M parameters: 19 MB as float32, 9.7 MB as float16.
Sampling runs in float32 (the samplers, the service and the eval all feed
float32 tensors), so ``load`` casts the weights back up on the way in. A
weight rounded to float16 is off by at most 2^-11 of itself (by under 3e-8 for
the few below 6e-5 in magnitude, which float16 holds as subnormals).
A float32 file (every model exported before this format) loads unchanged.
Every reader of ``model_store/*.pt`` goes through ``load``: training (eval,
export, --init, ensemble, guide), the service, the benchmarks.
"""
from __future__ import annotations

import io
import warnings
from pathlib import Path

import torch

STORAGE = {"float16": torch.float16, "float32": torch.float32}
DEFAULT_STORAGE = "float16"


def save(scripted: torch.jit.ScriptModule, path: Path, storage: str = DEFAULT_STORAGE) -> None:
    """Write ``scripted`` with its floating-point weights and buffers as ``storage``.
    The cast is made on a copy: a scripted module shares its tensors with the
    eager net it came from, and neither is touched."""
    if storage not in STORAGE:
        raise ValueError(f"storage must be one of {sorted(STORAGE)}, got {storage!r}")
    buffer = io.BytesIO()
    torch.jit.save(scripted, buffer)
    buffer.seek(0)
    copy = torch.jit.load(buffer, map_location="cpu")
    copy.to(STORAGE[storage])
    copy.save(str(path))


def load(path: Path) -> torch.jit.ScriptModule:
    """An exported model on the CPU, in eval mode, with float32 weights."""
    with warnings.catch_warnings():  # TorchScript is deprecated upstream but is our export format
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(path), map_location="cpu")
    module.float()
    return module.eval()
