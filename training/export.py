"""Export a training checkpoint's EMA weights as TorchScript + a JSON model card.

The weights are stored as float16 (``genplanner.exported``; loaded back as
float32). The exported module has the fixed signature
    forward(x_t: (B,1,H,W) float32, t: (B,) float32, cond: (B,3,H,W) float32) -> (B,1,H,W)
for every kind (the CNN ignores x_t and t), so the service needs no per-kind
code beyond the sampler named in the card.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path

import torch

from genplanner import diffusion, exported, selfcond
from genplanner.guidance import load_planner
from genplanner.metrics import summarize
from genplanner.nn.unet import UNet, count_params
from genplanner.samplers import SAMPLERS

from .data import ensure_dataset
from .predict import predict, score
from .train import RunConfig, model_name, prior_cpu_seconds, trains_only_t1

TIME_CONVENTION = ("data at t=0, noise at t=1; flow: x_t=(1-t)x0+t*x1, Euler from t=1 to 0; "
                   f"diff: DDPM step i in 0..{diffusion.T - 1} shown as t=(i+1)/T, cosine schedule; "
                   "path cells are output > 0; input cond channels = walls, start, goal in {0,1}")


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def training_threads(sd: dict) -> int:
    """The torch threads the run trained with, as its checkpoint says.  Checkpoints
    written before commit 2788125 (2026-12-18) do not say; they get this process's count, as their
    cards did (``training.curves`` multiplies the wall seconds of the oldest
    history rows by it)."""
    return int(sd.get("threads") or torch.get_num_threads())


def call_latency_ms(module, size: int, batch: int, repeats: int = 5, t: float | None = None) -> float:
    """Median wall time of one network call, ms (this machine, current threads);
    at time t for every sample if given (a guided step), else random times."""
    x = torch.randn(batch, 1, size, size)
    t = torch.rand(batch) if t is None else torch.full((batch,), float(t))
    c = selfcond.input_for(module, torch.zeros(batch, 3, size, size))
    times = []
    with torch.inference_mode():
        module(x, t, c)
        for _ in range(repeats):
            t0 = time.perf_counter()
            module(x, t, c)
            times.append(1000 * (time.perf_counter() - t0))
    return sorted(times)[len(times) // 2]


def write_card(path: Path, card: dict) -> None:
    """Replace a model card in one rename, so a reader never sees half a card."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(card, indent=2) + "\n")
    tmp.replace(path)


def export(ckpt_path: Path, store: Path, data_dir: Path, name: str | None = None,
           eval_mazes: int | None = None, storage: str = exported.DEFAULT_STORAGE) -> Path:
    sd = torch.load(ckpt_path, map_location="cpu", weights_only=True)
    run = RunConfig.from_dict(sd["config"])
    kind, size = run.train.kind, run.data.size
    name = name or model_name(kind, size, run.model.conditioning, run.model.self_cond)
    model = UNet(run.model)
    model.load_state_dict(sd["ema"])
    model.eval()
    scripted = torch.jit.script(model)
    store.mkdir(parents=True, exist_ok=True)
    tmp_model = store / f".{name}.pt.tmp"
    exported.save(scripted, tmp_model, storage)
    sampler = SAMPLERS[kind]
    # a net trained at t = 1 only plans in one step, and its card allows no more
    one_step = trains_only_t1(run.train)
    default_steps, max_steps = (1, 1) if one_step else (sampler.default_steps, sampler.max_steps)
    ev = ensure_dataset(run.data, data_dir)["eval"]
    loaded = exported.load(tmp_model)  # the card scores the file as every reader will load it
    outputs = predict(kind, loaded, ev, n=eval_mazes, steps=default_steps)
    metrics = summarize(score(ev, outputs))
    card = {
        "name": name,
        "kind": kind,
        "grid_size": size,
        "sampler": sampler.name,
        "default_steps": default_steps,
        "max_steps": max_steps,
        "time_convention": TIME_CONVENTION,
        "conditioning": run.model.conditioning,
        "parameters": count_params(model),
        "weights_storage": storage,
        "config": sd["config"],
        "training": {"steps": sd["step"], "seconds": round(sd["train_seconds"], 1),
                     "cpu_hours": round(prior_cpu_seconds(sd) / 3600, 3),
                     "threads": training_threads(sd), "history": sd["history"],
                     **({"soup": sd["soup"]} if "soup" in sd else {})},
        "data_seed": run.data.seed,
        "eval": dict(metrics, steps=default_steps, split="eval", seed=0),
        **({"one_step": True} if one_step else {}),
        **file_fields(loaded, size, tmp_model),
    }
    return publish(store, name, tmp_model, card)


def file_fields(module, size: int, model_file: Path) -> dict:
    """The card fields that describe the exported file itself: its per-call
    latency here, sha256, torch version and export time."""
    return {"latency_ms_per_call": {"batch_1": round(call_latency_ms(module, size, 1), 2),
                                    "batch_64": round(call_latency_ms(module, size, 64), 2),
                                    "threads": torch.get_num_threads()},
            "sha256": sha256(model_file),
            "torch_version": torch.__version__,
            "exported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def publish(store: Path, name: str, tmp_model: Path, card: dict) -> Path:
    """Move a model written under a temporary name to ``store/name.pt`` with its
    card: both are written first and then renamed, so a service never sees a new
    model beside an old card (sha256 mismatch)."""
    out = Path(store) / f"{name}.pt"
    tmp_card = Path(store) / f".{name}.json.tmp"
    tmp_card.write_text(json.dumps(card, indent=2) + "\n")
    tmp_model.replace(out)
    tmp_card.replace(out.with_suffix(".json"))
    return out


def refresh_latency(store: Path, names: list[str] | None = None) -> list[str]:
    """Re-measure latency_ms_per_call in every card of the store, or only in
    those of ``names`` (same model file, so sha256 and metrics stay), and the
    guided planner's where a card names a guide; run it on an otherwise idle
    machine."""
    cards = sorted(Path(store).glob("*.json"))
    if names:
        missing = sorted(set(names) - {p.stem for p in cards})
        if missing:
            raise FileNotFoundError(f"no card in {store} for {', '.join(missing)}")
        cards = [p for p in cards if p.stem in names]
    lines = []
    for card_path in cards:
        card = json.loads(card_path.read_text())
        module = exported.load(card_path.with_suffix(".pt"))
        size = card["grid_size"]
        card["latency_ms_per_call"] = {"batch_1": round(call_latency_ms(module, size, 1, repeats=9), 2),
                                       "batch_64": round(call_latency_ms(module, size, 64), 2),
                                       "threads": torch.get_num_threads(),
                                       "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        if card.get("guidance"):  # the guided planner: both network calls of one step
            guided, _ = load_planner(card_path.with_suffix(".pt"), card)
            mid = (guided.lo + guided.hi) / 2  # a step inside the guided interval
            card["guidance"]["latency_ms_per_call"] = {
                "batch_1": round(call_latency_ms(guided, size, 1, repeats=9, t=mid), 2),
                "batch_64": round(call_latency_ms(guided, size, 64, t=mid), 2),
                "threads": torch.get_num_threads(),
                "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        write_card(card_path, card)
        guided_ms = card.get("guidance", {}).get("latency_ms_per_call")
        lines.append(f"{card['name']}: {card['latency_ms_per_call']}" + (f", guided {guided_ms}" if guided_ms else ""))
    return lines
