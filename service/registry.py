"""The model registry: every ``<name>.pt`` + ``<name>.json`` card in the store.

A card (written by ``training/export.py``) says the kind (flow / diff / cnn),
the grid size and the sampler's step bounds.  Requests name a kind; the
registry picks the smallest model of that kind whose grid fits the maze (of
two at that grid, the one trained on the maze families: ``config.data.family``,
or a weight soup with such a member).
A card with ``"default": false`` is served by name only (a model whose
measured results did not earn it the default); one that also says
``"serves": "padded"`` is chosen by kind for the mazes smaller than its grid
(in either side), where it measured better than the default, while the default
keeps the full-grid mazes.
Models trained with a reduced condition (``conditioning != "all"``, the
ablations) and one-step students (``one_step`` in the card, trained at t = 1
only: ``training.onestep``) are loaded and may be asked for by name, but are
never the default.
A card that names an autoguidance guide (``model_store/guides/``, see
``genplanner.guidance``) is served guided: the loaded module makes both
network calls, so batching and sampling need nothing else.  The same net
without its guide is served as ``<name>-unguided`` (half the compute per
step; asked for by name, never the default).
Each planner runs on the service's runtime (``GENPLANNER_RUNTIME``,
:mod:`genplanner.runtimes`), converted and checked against its TorchScript
file at load; a planner that does not convert is served by TorchScript, and
its card says so (``runtime``, ``runtime_note``).
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import torch

from genplanner import canvas, runtimes, selfcond
from genplanner.guidance import Guided, load_planner
from genplanner.samplers import SAMPLERS, initial_noise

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
    runtime: str = "torchscript"  # what runs the module's nets (genplanner.runtimes)
    runtime_note: str | None = None  # why it is not the runtime the service asked for

    @property
    def sampler(self):
        return SAMPLERS[self.kind]

    @property
    def is_default(self) -> bool:
        return (self.card.get("conditioning", "all") == "all" and "unguided_of" not in self.card
                and not self.card.get("one_step") and self.card.get("default", True) is not False)

    @property
    def general(self) -> bool:
        """Trained on the maze families (``training.family_data``), not only on
        Table 1's random fields: of two default models at one grid, the one chosen."""
        return any(bool(d.get("family")) for d in _datasets(self.card))

    @property
    def multiple(self) -> int:
        """Grid sides the net accepts are multiples of this (its down-sampling
        factor); the model's own grid size when the card does not say."""
        return canvas.multiple_of(self.card)

    @property
    def convolutional(self) -> bool:
        """Whether the net runs on grids other than its own (a U-Net of
        :attr:`multiple` < grid; an ensemble's card does not say, so no)."""
        return self.multiple < self.grid_size

    def canvas(self, height: int, width: int, mode: str) -> int:
        """Side of the square grid an H x W maze runs on (:func:`genplanner.canvas.canvas_side`);
        'auto' is what the model's card names (``canvas``, set where a measured
        comparison chose it), else 'model'.  A maze larger than the model's grid
        runs at its own size rounded up (:meth:`Registry.choose` lets only
        convolutional nets take one)."""
        if mode == "auto":
            mode = self.card.get("canvas") if self.card.get("canvas") in canvas.MODES else "model"
        return canvas.canvas_side(self.grid_size, self.multiple, height, width, mode)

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
        extra = {"runtime_note": self.runtime_note} if self.runtime_note else {}
        return dict(card, default=self.is_default, trained_on=trained_on(self.card), runtime=self.runtime, **extra)


def _datasets(card: dict) -> list[dict]:
    """The ``config.data`` of the card, and of each member of a weight soup (``training.soup``)."""
    data = [(card.get("config") or {}).get("data")]
    soup = (card.get("training") or {}).get("soup") if isinstance(card.get("training"), dict) else None
    data += [(m.get("config") or {}).get("data") for m in soup or [] if isinstance(m, dict)]
    return [d for d in data if isinstance(d, dict)]


def _data_words(data: dict) -> str:
    size, n, seed = data.get("size"), data.get("n_train"), data.get("seed")
    family = data.get("family") or ""
    if family:
        what = {"mix": "the maze families' mixture",
                "mix+table1": "the maze families' mixture, a third of it Table 1's random fields of density 0.3",
                "mix+2table1": "the maze families' mixture, half of it Table 1's random fields of density 0.3",
                }.get(family, f"the maze families' mixture with more rows of {family[4:].replace('+', ', ')} ({family})"
                      if family.startswith("mix+") else f"{family} mazes")
        return (f"{what} (genplanner.families, training.family_data): {n:,} train mazes of sides up to {size}, "
                f"padded to {size}x{size}, seed {seed}")
    lo, hi = data.get("density", (0.3, 0.3))
    dens = f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"
    return f"random fields of density {dens} (the paper's Table 1): {n:,} train mazes of {size}x{size}, seed {seed}"


def trained_on(card: dict) -> str:
    """What data a model learned from, in words, from its card's ``config.data``
    (an ensemble's from its first member's; a weight soup's from each member's)."""
    soup = (card.get("training") or {}).get("soup") if isinstance(card.get("training"), dict) else None
    if soup and all(isinstance(m, dict) and (m.get("config") or {}).get("data") for m in soup):
        words = [_data_words(m["config"]["data"]) for m in soup]
        parts = [f"{words.count(w)}/{len(words)} {w}" for w in dict.fromkeys(words)]
        return "a weight soup (training.soup), its weights the mean of nets trained on: " + "; ".join(parts)
    data = (card.get("config") or {}).get("data")
    members = (card.get("ensemble") or {}).get("members") if isinstance(card.get("ensemble"), dict) else None
    if data is None and members and isinstance(members[0], dict):
        data = (members[0].get("config") or {}).get("data")
    if not isinstance(data, dict):
        return "unknown (the card records no dataset)"
    return _data_words(data)


def load_model(pt_path: Path, runtime: str = "torchscript", threads: int = 1,
               cache_dir: Path | None = None) -> LoadedModel:
    """Load one TorchScript file and its card (checks the card and the sha256),
    on ``runtime`` with ``threads`` threads (converted nets cached in ``cache_dir``)."""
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
    guide = card.get("guidance")
    done = runtimes.convert(module, runtime, int(card["grid_size"]), threads, pt_path,
                            pt_path.parent / guide["guide"] if guide else None, cache_dir, card)
    if done.fallback:
        log.warning("model %s is served by %s: %s", card["name"], done.runtime, done.fallback)
    return LoadedModel(str(card["name"]), card["kind"], int(card["grid_size"]), card, done.module,
                       done.runtime, done.fallback)


def unguided(model: LoadedModel) -> LoadedModel | None:
    """``<name>-unguided``: a guided model's own net alone (None if not guided)."""
    if not isinstance(model.module, Guided):
        return None
    card = {k: v for k, v in model.card.items() if k != "guidance"}
    card.update(name=f"{model.name}-unguided", unguided_of=model.name)
    return LoadedModel(card["name"], model.kind, model.grid_size, card, model.module.good,
                       model.runtime, model.runtime_note)


def warm_up(model: LoadedModel, calls: int = 2) -> None:
    """Run the sampler's step on one row (TorchScript optimises on first calls)."""
    n = model.grid_size
    sched = model.sampler.schedule(model.sampler.default_steps)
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
    def load(cls, store: Path, runtime: str = "torchscript", threads: int = 1,
             cache_dir: Path | None = None) -> "Registry":
        models = []
        cache_dir = Path(store) / runtimes.CACHE_DIR if cache_dir is None else cache_dir
        cpu = runtimes.cpu_features()  # no AMX: bf16 would be emulated, so every runtime runs fp32
        log.info("runtime %s, %d threads; CPU AVX2 %s, AVX-512 %s, AMX %s", runtime, threads,
                 *("yes" if cpu[k] else "no" for k in ("avx2", "avx512", "amx_bf16")))
        for pt in sorted(Path(store).glob("*.pt")):
            if not pt.with_suffix(".json").exists():
                log.warning("skipping %s: no model card beside it", pt)
                continue
            models.append(load_model(pt, runtime, threads, cache_dir))
            log.info("loaded model %s (%s)", models[-1].name, models[-1].runtime)
            plain = unguided(models[-1])
            if plain is not None:
                models.append(plain)
                log.info("loaded model %s (guide: %s)", models[-2].name, models[-2].card["guidance"]["guide"])
        return cls(models)

    def choose(self, model: str, height: int, width: int, max_grid: int | None = None) -> LoadedModel:
        """The model named ``model``, or the smallest default model of kind
        ``model`` whose grid holds a ``height`` x ``width`` maze (of two at that
        grid, the one trained on the maze families).  A maze larger than every
        such grid, up to ``max_grid`` a side, goes to the largest of them that is
        fully convolutional, which runs it at its own size (:meth:`LoadedModel.canvas`)."""
        need = max(height, width)
        if max_grid is not None and need > max_grid:
            raise ServiceError(422, "maze_too_large", f"maze is {height}x{width}; this service plans grids up to "
                               f"{max_grid}x{max_grid} (GENPLANNER_MAX_GRID)", "maze")
        if model in self.models:
            m = self.models[model]
            if m.grid_size < need and not m.convolutional:
                raise ServiceError(422, "maze_too_large", f"maze is {height}x{width} but model {m.name} "
                                   f"plans {m.grid_size}x{m.grid_size} grids only", "maze")
            return m
        kinds = sorted({m.kind for m in self.models.values()} | set(self.models))
        candidates = [m for m in self.models.values() if m.kind == model and m.is_default]
        if not candidates:
            raise ServiceError(422, "unknown_model", f"model {model!r} is not loaded; choose one of {kinds}", "model")
        fitting = [m for m in candidates if m.grid_size >= need]
        if not fitting:  # larger than every grid: the largest convolutional net, at the maze's size
            conv = [m for m in candidates if m.convolutional]
            if not conv:
                sizes = sorted(m.grid_size for m in candidates)
                raise ServiceError(422, "maze_too_large", f"maze is {height}x{width}; {model} models support "
                                   f"grids up to {sizes[-1]}x{sizes[-1]} (sizes {sizes})", "maze")
            largest = max(m.grid_size for m in conv)
            fitting = [m for m in conv if m.grid_size == largest]
        # the smallest grid; at equal grids a planner of every maze (trained on the families) first
        chosen = min(fitting, key=lambda m: (m.grid_size, not m.general))
        if need <= chosen.grid_size and (height, width) != (chosen.grid_size, chosen.grid_size):  # padded
            padded = [m for m in self.models.values() if m.kind == model and m.grid_size == chosen.grid_size
                      and m.card.get("serves") == "padded" and m.card.get("conditioning", "all") == "all"]
            if padded:
                return min(padded, key=lambda m: m.name)
        return chosen
