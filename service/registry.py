"""The model registry: every ``<name>.pt`` + ``<name>.json`` card in the store.

A card (written by ``training/export.py``) says the kind (flow / diff / cnn),
the grid size and the sampler's step bounds.  Requests name a kind; the
registry picks the smallest model of that kind whose grid fits the maze.
Models trained with a reduced condition (``conditioning != "all"``, the
ablations) and one-step students (``one_step`` in the card, trained at t = 1
only: ``training.onestep``) are loaded and may be asked for by name, but are
never the default.
A card that names an autoguidance guide (``model_store/guides/``, see
``genplanner.guidance``) is served guided: the loaded module makes both
network calls, so batching and sampling need nothing else.  The same net
without its guide is served as ``<name>-unguided`` (half the compute per
step; asked for by name, never the default).
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import torch

from genplanner import selfcond
from genplanner.guidance import Guided, load_planner
from genplanner.samplers import SAMPLERS, initial_noise, sampler_for, schedule_for

from .errors import ServiceError

log = logging.getLogger("genplanner.service")
CARD_FIELDS = ("name", "kind", "grid_size", "default_steps", "max_steps")


@dataclass(frozen=True, eq=False)
class LoadedModel:
    name: str
    kind: str  # a key of genplanner.samplers.SAMPLERS
    grid_size: int
    card: dict
    module: torch.nn.Module = field(repr=False)

    @property
    def sampler(self):
        return sampler_for(self.kind, self.module)  # a flow card may name heun

    @property
    def is_default(self) -> bool:
        return (self.card.get("conditioning", "all") == "all" and "unguided_of" not in self.card
                and not self.card.get("one_step"))

    @property
    def max_steps(self) -> int:
        return min(int(self.card["max_steps"]), self.sampler.max_steps)

    def public_card(self) -> dict:
        """The card without the (long) training histories, plus ``default``."""
        card = dict(self.card)
        if isinstance(card.get("training"), dict):
            card["training"] = {k: v for k, v in card["training"].items() if k != "history"}
        if isinstance(card.get("ensemble"), dict):  # and the members' (training.ensemble)
            card["ensemble"] = dict(card["ensemble"], members=[
                dict(m, training={k: v for k, v in m["training"].items() if k != "history"})
                if isinstance(m, dict) and isinstance(m.get("training"), dict) else m
                for m in card["ensemble"].get("members") or []])
        return dict(card, default=self.is_default)


def load_model(pt_path: Path) -> LoadedModel:
    """Load one TorchScript file and its card; checks the card and the sha256."""
    card_path = pt_path.with_suffix(".json")
    card = json.loads(card_path.read_text())
    missing = [f for f in CARD_FIELDS if f not in card]
    if missing:
        raise RuntimeError(f"model card {card_path} lacks {missing}")
    if card["kind"] not in SAMPLERS:
        raise RuntimeError(f"model card {card_path}: kind {card['kind']!r} is not one of {sorted(SAMPLERS)}")
    if "sha256" in card and hashlib.sha256(pt_path.read_bytes()).hexdigest() != card["sha256"]:
        raise RuntimeError(f"{pt_path} does not match the sha256 in its card")
    module, card = load_planner(pt_path, card)  # checks the guide's sha256 too
    return LoadedModel(str(card["name"]), card["kind"], int(card["grid_size"]), card, module)


def unguided(model: LoadedModel) -> LoadedModel | None:
    """``<name>-unguided``: a guided model's own net alone (None if not guided)."""
    if not isinstance(model.module, Guided):
        return None
    card = {k: v for k, v in model.card.items() if k != "guidance"}
    if card.get("time_shift_eval", {}).get("guided"):  # measured with the guide: not this net's score
        card.pop("time_shift_eval")
    card.update(name=f"{model.name}-unguided", unguided_of=model.name)
    return LoadedModel(card["name"], model.kind, model.grid_size, card, model.module.good)


def warm_up(model: LoadedModel, calls: int = 2) -> None:
    """Run the sampler's step on one row (TorchScript optimises on first calls)."""
    n = model.grid_size
    sched = schedule_for(model.kind, model.module, model.sampler.default_steps)
    with torch.inference_mode():
        x = initial_noise(1, n, n, torch.Generator().manual_seed(0))
        cond = selfcond.input_for(model.module, torch.zeros(1, 3, n, n))
        for _ in range(calls):
            model.sampler.step(model.module, x, cond, sched[:1], sched[1:2])


class Registry:
    """Loaded models by name, and the choice of a model for a request."""

    def __init__(self, models: list[LoadedModel]):
        self.models = {m.name: m for m in sorted(models, key=lambda m: (m.kind, m.grid_size, m.name))}

    @classmethod
    def load(cls, store: Path) -> "Registry":
        models = []
        for pt in sorted(Path(store).glob("*.pt")):
            if not pt.with_suffix(".json").exists():
                log.warning("skipping %s: no model card beside it", pt)
                continue
            models.append(load_model(pt))
            log.info("loaded model %s", models[-1].name)
            plain = unguided(models[-1])
            if plain is not None:
                models.append(plain)
                log.info("loaded model %s (guide: %s)", models[-2].name, models[-2].card["guidance"]["guide"])
        return cls(models)

    def choose(self, model: str, height: int, width: int) -> LoadedModel:
        """The model named ``model``, or the smallest default model of kind ``model``
        whose grid holds a ``height`` x ``width`` maze."""
        need = max(height, width)
        if model in self.models:
            m = self.models[model]
            if m.grid_size < need:
                raise ServiceError(422, "maze_too_large", f"maze is {height}x{width} but model {m.name} "
                                   f"plans {m.grid_size}x{m.grid_size} grids", "maze")
            return m
        kinds = sorted({m.kind for m in self.models.values()} | set(self.models))
        candidates = [m for m in self.models.values() if m.kind == model and m.is_default]
        if not candidates:
            raise ServiceError(422, "unknown_model", f"model {model!r} is not loaded; choose one of {kinds}", "model")
        fitting = [m for m in candidates if m.grid_size >= need]
        if not fitting:
            sizes = sorted(m.grid_size for m in candidates)
            raise ServiceError(422, "maze_too_large", f"maze is {height}x{width}; {model} models support "
                               f"grids up to {sizes[-1]}x{sizes[-1]} (sizes {sizes})", "maze")
        return min(fitting, key=lambda m: m.grid_size)
