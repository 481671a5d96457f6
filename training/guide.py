"""``python -m training guide``: give an exported planner an autoguidance guide.

    python -m training guide flow-48 --guide OLD/flow-48.pt --weight 2 [--interval LO HI] [--min-steps N] [--eval-mazes 200]

The guide (an exported net of the same kind, grid size and conditioning,
usually an earlier, less trained export of the same model) is copied with its
card to ``model_store/guides/NAME.pt``, and the planner's card gets a
``guidance`` entry: the guide's path and sha256, the weight, the t-interval
it applies in (``--interval``; every step by default), the fewest steps a run
needs to be guided (``--min-steps``; every run by default), and the guided
planner's own measured eval and per-step latency (two network calls).  The
planner's weights, sha256 and unguided ``eval`` are left as they are.
``--remove`` takes the entry (and the copied guide) away again.
See ``genplanner.guidance`` for the formula.
"""
from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import torch

from genplanner.guidance import FULL, check_interval, check_min_steps, load_planner
from genplanner.metrics import summarize

from .data import DataConfig, ensure_dataset
from .ensemble import member_calls
from .export import call_latency_ms, sha256, write_card
from .predict import predict, score

MATCH = ("kind", "grid_size", "conditioning")


def _self_cond(card: dict) -> bool:
    return bool(card.get("config", {}).get("model", {}).get("self_cond", False))


def attach(store: Path, name: str, guide_src: Path, weight: float, data_dir: Path,
           eval_mazes: int | None = None, source: str = "", interval=FULL, min_steps: int = 1) -> dict:
    """Copy the guide in, write the planner card's ``guidance`` entry; returns it."""
    planner = Path(store) / f"{name}.pt"
    card_path = planner.with_suffix(".json")
    if not planner.exists() or not card_path.exists():
        raise ValueError(f"{planner} and its card {card_path} must both exist")
    guide_src = Path(guide_src)
    if not guide_src.exists() or not guide_src.with_suffix(".json").exists():
        raise ValueError(f"the guide {guide_src} and its card {guide_src.with_suffix('.json')} must both exist")
    if not weight >= 1.0:
        raise ValueError(f"--weight must be >= 1 (1 is the planner alone), got {weight}")
    lo, hi = check_interval(interval)
    try:
        check_min_steps(min_steps)
    except ValueError as e:
        raise ValueError(f"--min-steps: {e}") from None
    card = json.loads(card_path.read_text())
    if min_steps > int(card.get("max_steps", min_steps)):
        raise ValueError(f"--min-steps {min_steps} is above {name}'s max_steps {card['max_steps']}: it would never guide")
    guide_card = json.loads(guide_src.with_suffix(".json").read_text())
    for key in MATCH:
        if guide_card.get(key, "all") != card.get(key, "all"):
            raise ValueError(f"guide {key} {guide_card.get(key)!r} differs from {name}'s {card.get(key)!r}")
    if _self_cond(guide_card) and not _self_cond(card):
        raise ValueError(f"the guide is self-conditioned and {name} is not: the guide would lack its x̂_0 input")

    rel = Path("guides") / f"{name}.pt"
    dest = Path(store) / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    if guide_src.resolve() != dest.resolve():
        shutil.copyfile(guide_src, dest)
        shutil.copyfile(guide_src.with_suffix(".json"), dest.with_suffix(".json"))
    entry = {"guide": rel.as_posix(), "weight": float(weight), "interval": [lo, hi], "min_steps": min_steps, "guide_sha256": sha256(dest),
             "guide_parameters": guide_card.get("parameters"),
             "guide_steps": guide_card.get("training", {}).get("steps"),
             "guide_source": source or str(guide_src),
             # in a guided step (an ensemble planner's K member calls + the guide); steps outside the interval cost K
             "network_calls_per_step": member_calls(card) + 1}
    card["guidance"] = entry
    module, _ = load_planner(planner, card)

    ev = ensure_dataset(DataConfig.from_dict(card["config"]["data"]), data_dir)["eval"]
    steps = max(int(card["default_steps"]), min_steps)  # a run the guide applies to
    metrics = summarize(score(ev, predict(card["kind"], module, ev, n=eval_mazes, steps=steps)))
    size = int(card["grid_size"])
    entry["eval"] = dict(metrics, steps=steps, split="eval", seed=0)
    t = (lo + hi) / 2  # a guided step: both network calls
    entry["latency_ms_per_call"] = {"batch_1": round(call_latency_ms(module, size, 1, t=t), 2),
                                    "batch_64": round(call_latency_ms(module, size, 64, t=t), 2),
                                    "threads": torch.get_num_threads(),
                                    "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    write_card(card_path, card)
    return entry


def remove(store: Path, name: str) -> bool:
    """Drop the planner's guidance entry and its copied guide; False if it had none."""
    card_path = Path(store) / f"{name}.json"
    card = json.loads(card_path.read_text())
    entry = card.pop("guidance", None)
    if not entry:
        return False
    write_card(card_path, card)
    guide = Path(store) / entry["guide"]
    for p in (guide, guide.with_suffix(".json")):
        p.unlink(missing_ok=True)
    return True
