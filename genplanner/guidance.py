"""Autoguidance: steer a planner with a weaker version of itself.

Karras et al., "Guiding a Diffusion Model with a Bad Version of Itself"
(NeurIPS 2024).  With the planner ``good`` and a less trained net ``guide``
of the same kind (same time convention and output: a velocity for flow, a
noise estimate for diff),

    out(x_t, t, c) = guide(x_t, t, c) + w * (good(x_t, t, c) - guide(x_t, t, c))

w = 1 is ``good`` alone; w > 1 moves each step further from where the weaker
net would go.  An optional interval [lo, hi] of network time (t in [0, 1],
noise at 1: the flow time, or DDPM (i + 1) / T) limits the guidance to the
steps whose t lies in it; the other steps call ``good`` alone (Kynkäänniemi et
al., "Applying Guidance in a Limited Interval Improves Sample and Distribution
Quality in Diffusion Models", NeurIPS 2024).  An optional ``min_steps`` limits
it to whole runs of at least that many sampler steps: a shorter run calls
``good`` alone at every step (measured on ``diff-48``: guided DDIM gains at 50
steps and loses single-path at 10, where each step jumps a tenth of the way).
``sample`` asks :meth:`Guided.for_steps` for the model of a run, and the
service's batcher, whose batches mix runs, asks :meth:`Guided.for_rows`.

Both samplers' x̂_0 is affine in the model output for a fixed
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

from . import exported, samplers, selfcond


FULL = (0.0, 1.0)


def check_interval(interval) -> tuple[float, float]:
    """(lo, hi) as floats with 0 <= lo <= hi <= 1, else ValueError."""
    try:
        lo, hi = (float(v) for v in interval)
    except (TypeError, ValueError):
        raise ValueError(f"guidance interval must be two numbers [lo, hi], got {interval!r}") from None
    if not 0.0 <= lo <= hi <= 1.0:  # also rejects NaN
        raise ValueError(f"guidance interval must satisfy 0 <= lo <= hi <= 1, got [{lo}, {hi}]")
    return lo, hi


def check_min_steps(n) -> int:
    """n if it is an integer >= 1, else ValueError."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"guidance min_steps must be an integer >= 1, got {n!r}")
    return n


class Guided(torch.nn.Module):
    """``guide + weight * (good - guide)`` where t lies in ``interval``, ``good``
    alone elsewhere; one call of each net per guided step.  t is per sample (the
    service batches requests at different steps), so a batch may be partly
    guided: the guide then runs on those samples only.  Runs of fewer than
    ``min_steps`` steps are not guided (:meth:`for_steps`, :meth:`for_rows`)."""

    def __init__(self, good: torch.nn.Module, guide: torch.nn.Module, weight: float,
                 interval=FULL, min_steps: int = 1):
        super().__init__()
        if not weight >= 1.0:  # also rejects NaN
            raise ValueError(f"guidance weight must be >= 1, got {weight}")
        self.good, self.guide, self.weight = good, guide, float(weight)
        self.lo, self.hi = check_interval(interval)
        self.min_steps = check_min_steps(min_steps)
        # a self-conditioned planner may have a guide without the x̂_0 input;
        # the other way round the guide would lack its input
        if selfcond.wants(guide) and not selfcond.wants(good):
            raise ValueError("a self-conditioned guide needs a self-conditioned planner (it takes x̂_0 as input)")
        self.self_cond = selfcond.wants(good)
        self._strip = self.self_cond and not selfcond.wants(guide)

    def for_steps(self, steps: int):
        """The model for a whole run of ``steps`` sampler steps."""
        return self if steps >= self.min_steps else self.good

    def for_rows(self, steps: list[int]):
        """The model for one batch whose row i belongs to a run of steps[i] steps."""
        guided = [s >= self.min_steps for s in steps]
        if all(guided):
            return self
        if not any(guided):
            return self.good
        rows = torch.tensor(guided)
        return lambda x, t, cond: self._blend(x, t, cond, rows)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self._blend(x, t, cond, None)

    def _blend(self, x, t, cond, rows: torch.Tensor | None) -> torch.Tensor:
        g = self.good(x, t, cond).float()
        if self._strip:
            cond = selfcond.strip(cond)
        inside = (t >= self.lo) & (t <= self.hi)
        if rows is not None:
            inside = inside & rows
        if bool(inside.all()):
            return torch.lerp(self.guide(x, t, cond).float(), g, self.weight)  # b + w (g - b)
        if not bool(inside.any()):
            return g
        idx = inside.reshape(-1).nonzero().reshape(-1)
        b = self.guide(x[idx], t.reshape(-1)[idx], cond[idx]).float()
        return g.index_copy(0, idx, torch.lerp(b, g[idx], self.weight))


def guide_entry(card: dict) -> dict | None:
    """The card's ``guidance`` entry ({guide, weight, guide_sha256}) or None."""
    entry = card.get("guidance")
    if not entry:
        return None
    missing = [k for k in ("guide", "weight") if k not in entry]
    if missing:
        raise RuntimeError(f"model card {card.get('name')!r}: guidance lacks {missing}")
    return entry


def guide_min_steps(entry: dict) -> int:
    """The fewest sampler steps a run needs to be guided (1: every run)."""
    try:
        return check_min_steps(entry.get("min_steps", 1))
    except ValueError as e:
        raise RuntimeError(f"model card guidance: {e}") from None


def guide_interval(entry: dict) -> tuple[float, float]:
    """The entry's guided t-interval, [0, 1] (every step) when it names none."""
    try:
        return check_interval(entry.get("interval", FULL))
    except ValueError as e:
        raise RuntimeError(f"model card guidance: {e}") from None


def guided(module: torch.nn.Module, guide: torch.nn.Module, entry: dict) -> Guided:
    """The planner ``module`` steered by ``guide`` as a card's guidance entry says."""
    return Guided(module, guide, float(entry["weight"]), guide_interval(entry), guide_min_steps(entry)).eval()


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


def check_sampling(card: dict) -> None:
    """RuntimeError for a card that asks to be sampled in a way this code has
    no sampler for: a kind outside ``samplers.SAMPLERS``, a ``sampler`` other
    than its kind's, or an Euler ``time_shift`` other than 1 (a Heun sampler
    and the time shift were measured, refused and removed: docs/experiments/)."""
    kind, name = card.get("kind"), card.get("name")
    if kind not in samplers.SAMPLERS:
        raise RuntimeError(f"model card {name!r}: kind must be one of {sorted(samplers.SAMPLERS)}, got {kind!r}")
    own = samplers.SAMPLERS[kind].name
    if card.get("sampler", own) != own:
        raise RuntimeError(f"model card {name!r}: a {kind} model is sampled with {own}, not {card['sampler']!r}")
    if card.get("time_shift", 1.0) != 1.0:
        raise RuntimeError(f"model card {name!r}: time_shift {card['time_shift']!r} is not supported "
                           "(the Euler time shift was removed; only uniform times are sampled)")


def load_planner(pt_path: Path, card: dict | None = None, guidance: bool = True):
    """(callable model, card) for sampling: the exported net (its card checked by
    :func:`check_sampling`), wrapped in :class:`Guided` when its card names a
    guide (and ``guidance`` is on)."""
    pt_path = Path(pt_path)
    if card is None:
        card = json.loads(pt_path.with_suffix(".json").read_text())
    check_sampling(card)
    module = exported.load(pt_path)
    guide = load_guide(pt_path, card) if guidance else None
    if guide is None:
        return module, card
    return guided(module, guide, card["guidance"]), card
