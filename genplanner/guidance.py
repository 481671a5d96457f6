"""Autoguidance: steer a planner with a weaker version of itself.

Karras et al., "Guiding a Diffusion Model with a Bad Version of Itself"
(NeurIPS 2024).  With the planner ``good`` and a less trained net ``guide``
of the same kind (same time convention and output: a velocity for flow, a
noise estimate for diff),

    out(x_t, t, c) = guide(x_t, t, c) + w * (good(x_t, t, c) - guide(x_t, t, c))

w = 1 is ``good`` alone; w > 1 moves each step further from where the weaker
net would go.  Both samplers' x̂_0 is affine in the model output for a fixed
x_t and t (flow eq. 7: x̂_0 = x_t - t v; DDIM eq. 9), so the same blend holds
for the data estimates: the plan is pushed away from the errors that the guide
makes more often than the planner (broken or wandering routes), not only
sharpened.  Every sampler takes the guided model like any other model: it is a
callable ``(x_t, t, cond) -> (B, 1, H, W)`` that costs two network calls.

The guide is named in the planner's card (``training/export.py guide``) and
lives under ``model_store/guides/``, so the registry's ``model_store/*.pt``
glob never serves it on its own.  ``load_planner`` is the one reader every
sampling caller uses (eval, service, benchmarks); training reads raw weights
with ``exported.load``.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from . import exported


class Guided(torch.nn.Module):
    """``guide + weight * (good - guide)``, one call of each net per step."""

    def __init__(self, good: torch.nn.Module, guide: torch.nn.Module, weight: float):
        super().__init__()
        if not weight >= 1.0:  # also rejects NaN
            raise ValueError(f"guidance weight must be >= 1, got {weight}")
        self.good, self.guide, self.weight = good, guide, float(weight)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        g = self.good(x, t, cond).float()
        b = self.guide(x, t, cond).float()
        return torch.lerp(b, g, self.weight)  # b + w (g - b)


def guide_entry(card: dict) -> dict | None:
    """The card's ``guidance`` entry ({guide, weight, guide_sha256}) or None."""
    entry = card.get("guidance")
    if not entry:
        return None
    missing = [k for k in ("guide", "weight") if k not in entry]
    if missing:
        raise RuntimeError(f"model card {card.get('name')!r}: guidance lacks {missing}")
    return entry


def load_guide(pt_path: Path, card: dict) -> torch.nn.Module | None:
    """The guide net a card names (path relative to the planner's folder), checked
    against its sha256; None for an unguided card."""
    entry = guide_entry(card)
    if entry is None:
        return None
    path = Path(pt_path).parent / entry["guide"]
    if not path.exists():
        raise RuntimeError(f"{pt_path}: its guide {path} is missing")
    if "guide_sha256" in entry and hashlib.sha256(path.read_bytes()).hexdigest() != entry["guide_sha256"]:
        raise RuntimeError(f"{path} does not match the guide_sha256 in {pt_path}'s card")
    return exported.load(path)


def load_planner(pt_path: Path, card: dict | None = None, guidance: bool = True):
    """(callable model, card) for sampling: the exported net, wrapped in
    :class:`Guided` when its card names a guide (and ``guidance`` is on)."""
    pt_path = Path(pt_path)
    if card is None:
        card = json.loads(pt_path.with_suffix(".json").read_text())
    module = exported.load(pt_path)
    guide = load_guide(pt_path, card) if guidance else None
    if guide is None:
        return module, card
    return Guided(module, guide, float(card["guidance"]["weight"])).eval(), card
