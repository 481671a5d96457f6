"""``python -m training shift``: set the Euler time shift an exported FlowPlanner is sampled with.

    python -m training shift flow-48 --time-shift 1.5 [--eval-mazes 200]
    python -m training shift flow-48 --remove        # back to the uniform schedule

The shift s warps the Euler times to t' = s t / (1 + (s - 1) t)
(``genplanner.samplers.shift_times``): both ends stay, and s > 1 puts more
of the steps near the noise end, where the route is chosen.  It costs
nothing: the step count and the network calls are the same.  The card gets
``time_shift`` and ``time_shift_eval`` (the planner as served, with its guide
if the card names one, scored on the first N eval mazes at its default
steps; a guide attached later drops it, as its own eval is then the one
that samples the planner as served); every sampling reader (``genplanner.guidance.load_planner``: eval,
service, benchmarks) then samples it with that schedule.  The weights, sha256
and the export-time ``eval`` (uniform schedule) are left as they are.
"""
from __future__ import annotations

import json
from pathlib import Path

from genplanner.guidance import guide_entry, guide_min_steps, load_planner
from genplanner.metrics import summarize
from genplanner.samplers import check_time_shift

from .data import DataConfig, ensure_dataset
from .export import write_card
from .predict import predict, score


def _card_path(store: Path, name: str) -> Path:
    planner = Path(store) / f"{name}.pt"
    card_path = planner.with_suffix(".json")
    if not planner.exists() or not card_path.exists():
        raise ValueError(f"{planner} and its card {card_path} must both exist")
    return card_path


def set_shift(store: Path, name: str, shift: float, data_dir: Path, eval_mazes: int | None = None,
              source: str = "") -> dict:
    """Write ``time_shift`` into the planner's card and score it; returns the eval."""
    card_path = _card_path(store, name)
    try:
        shift = check_time_shift(shift)
    except ValueError as e:
        raise ValueError(f"--time-shift: {e}") from None
    card = json.loads(card_path.read_text())
    if card.get("kind") != "flow":
        raise ValueError(f"{name} is a {card.get('kind')!r} model: a time shift applies to flow models only")
    card["time_shift"] = shift
    module, _ = load_planner(card_path.with_suffix(".pt"), card)
    steps = int(card["default_steps"])
    entry = guide_entry(card)
    ev = ensure_dataset(DataConfig.from_dict(card["config"]["data"]), data_dir)["eval"]
    metrics = summarize(score(ev, predict("flow", module, ev, n=eval_mazes, steps=steps)))
    card["time_shift_eval"] = dict(metrics, steps=steps, split="eval", seed=0,
                                   guided=bool(entry) and steps >= guide_min_steps(entry),
                                   source=source or None)
    write_card(card_path, card)
    return card["time_shift_eval"]


def remove(store: Path, name: str) -> bool:
    """Back to the uniform schedule; False if the card had no shift."""
    card_path = _card_path(store, name)
    card = json.loads(card_path.read_text())
    had = "time_shift" in card
    card.pop("time_shift", None)
    card.pop("time_shift_eval", None)
    if had:
        write_card(card_path, card)
    return had
