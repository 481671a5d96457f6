"""Export an output-space ensemble of exported nets as one model
(``genplanner/nn/ensemble.py``): one TorchScript file and its card.

    python -m training ensemble A.pt B.pt [...] --store model_store --name flow-32

The sources are exported models, each with its card beside it; each file must
match its card's sha256. They must agree on everything a sampler or a caller
sees: kind, grid size, conditioning, the x̂_0 input, the step counts the card
allows and the sampler. A guide named in a source's card is not
carried over (the members are bare nets); give the ensemble a guide with
``python -m training guide``. A source that is itself an ensemble is refused:
name its members instead.

The card keeps the first source's ``config`` (each member's sha256, config,
training, with its history, and eval are under ``ensemble.members``, so
``training.curves`` draws each member's curve; the ensemble's own history is
the rows they share, then one row naming them), the parameter
count of all members together, and ``ensemble.calls_per_step``: the member
calls one network call of the ensemble costs. Its ``training.cpu_hours``
counts each stretch of the members' training once (``training.lineage``).
"""
from __future__ import annotations

import json
from pathlib import Path

import torch

from genplanner import exported
from genplanner.guidance import check_sampling
from genplanner.metrics import summarize
from genplanner.nn.ensemble import Ensemble

from .data import DataConfig, ensure_dataset
from .export import TIME_CONVENTION, file_fields, publish, sha256
from .lineage import common_prefix, lineage_cost
from .predict import predict, score
from .train import prior_cpu_seconds

# what every member's card must agree on (None: a card that does not name it)
SAME = ("kind", "grid_size", "conditioning", "default_steps", "max_steps", "one_step", "sampler")


def member_calls(card: dict) -> int:
    """The member calls one network call of a card's model costs: K for an
    ensemble of K nets, else 1."""
    return int((card.get("ensemble") or {}).get("calls_per_step", 1))


def _source(path: Path) -> tuple[Path, dict]:
    path = Path(path)
    card_path = path.with_suffix(".json")
    if path.suffix != ".pt" or not path.exists() or not card_path.exists():
        raise ValueError(f"{path}: not an exported model (a .pt file with its .json card beside it)")
    card = json.loads(card_path.read_text())
    if "ensemble" in card:
        raise ValueError(f"{path} is an ensemble itself; name its members instead")
    if card.get("sha256") and sha256(path) != card["sha256"]:
        raise ValueError(f"{path} does not match the sha256 in its card")
    try:
        check_sampling(card)
    except RuntimeError as e:
        raise ValueError(f"{path}: {e}") from None
    return path, card


def check_members(cards: list[dict], sources: list[Path]) -> None:
    """ValueError unless every card agrees with the first on :data:`SAME` and
    on the x̂_0 input and data config."""
    first = cards[0]
    for src, card in zip(sources[1:], cards[1:]):
        for key in SAME:
            if card.get(key) != first.get(key):
                raise ValueError(f"{src}: its {key} ({card.get(key)!r}) differs from {sources[0]}'s "
                                 f"({first.get(key)!r})")
        for section, key in (("model", "self_cond"), ("model", "cond_channels"), ("data", "size")):
            a, b = first["config"][section].get(key), card["config"][section].get(key)
            if a != b:
                raise ValueError(f"{src}: config {section}.{key} ({b!r}) differs from {sources[0]}'s ({a!r})")


def build(sources: list[Path], store: Path, name: str, data_dir: Path, eval_mazes: int | None = None,
          storage: str = exported.DEFAULT_STORAGE, labels: list[str] | None = None) -> Path:
    """Write ``store/name.pt`` (the scripted ensemble) and its card; returns the .pt path.
    ``labels``: one per source, where each came from (e.g. a git revision), for
    the card; default the paths as given."""
    if labels is not None and len(labels) != len(sources):
        raise ValueError(f"{len(labels)} labels for {len(sources)} sources: give one per source, or none")
    if len(sources) < 2:
        raise ValueError("an ensemble needs at least two sources")
    if len({Path(s).resolve() for s in sources}) != len(sources):
        raise ValueError("the sources of an ensemble must be distinct files")
    loaded = [_source(s) for s in sources]
    paths, cards = [p for p, _ in loaded], [c for _, c in loaded]
    check_members(cards, paths)
    modules = [exported.load(p) for p in paths]
    scripted = torch.jit.script(Ensemble(modules))
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    tmp_model = store / f".{name}.pt.tmp"
    try:
        exported.save(scripted, tmp_model, storage)

        first = cards[0]
        kind, size, steps = first["kind"], int(first["grid_size"]), int(first["default_steps"])
        model = exported.load(tmp_model)  # scored as every reader will load it
        ev = ensure_dataset(DataConfig.from_dict(first["config"]["data"]), data_dir)["eval"]
        metrics = summarize(score(ev, predict(kind, model, ev, n=eval_mazes, steps=steps)))

        parts = [{"history": c["training"].get("history", []), "cpu_seconds": prior_cpu_seconds(c),
                  "seconds": float(c["training"]["seconds"])} for c in cards]
        totals = {key: lineage_cost(parts, key) for key in ("cpu_seconds", "seconds")}
        names = list(labels) if labels is not None else [str(p) for p in paths]
        members = [{"source": label, "sha256": c.get("sha256") or sha256(p), "parameters": c.get("parameters"),
                    "config": c["config"], "training": c["training"], "eval": c.get("eval")}
                   for label, p, c in zip(names, paths, cards)]
        history = common_prefix([p["history"] for p in parts]) + [{
            "ensemble_of": names,
            "members": [{"step": c["training"]["steps"], "cpu_seconds": round(prior_cpu_seconds(c), 1)} for c in cards],
            "seconds": round(totals["seconds"], 1), "cpu_seconds": round(totals["cpu_seconds"], 1)}]
        card = {
            "name": name,
            **{k: first[k] for k in ("kind", "grid_size", "sampler", "default_steps", "max_steps") if k in first},
            "time_convention": TIME_CONVENTION,
            "conditioning": first.get("conditioning"),
            "parameters": sum(int(c.get("parameters") or 0) for c in cards),
            "weights_storage": storage,
            "config": first["config"],
            "ensemble": {"calls_per_step": len(cards), "members": members},
            "training": {"steps": max(int(c["training"]["steps"]) for c in cards),
                         "seconds": round(totals["seconds"], 1),
                         "cpu_hours": round(totals["cpu_seconds"] / 3600, 3),
                         "threads": first["training"].get("threads"), "history": history},
            "data_seed": first.get("data_seed"),
            "eval": dict(metrics, steps=steps, split="eval", seed=0),
            **({"one_step": True} if first.get("one_step") else {}),
            **file_fields(model, size, tmp_model),
        }
        # a source in the store may be replaced: every source was read above
        return publish(store, name, tmp_model, card)
    finally:
        tmp_model.unlink(missing_ok=True)  # left only by a build that failed


__all__ = ["build", "check_members", "member_calls"]
