"""Verified best-of-K at few steps against one long sample: quality, compute and latency.

A preset ``KxS`` is K candidates in one batch, S sampler steps each, then the
shared verifier (:func:`training.evaluate.evaluate` with ``samples=K``:
candidate i on symmetry i mod 8 of the maze).  ``KxS-stop`` draws the same K
candidates in waves and stops at the first valid single-path one
(:mod:`genplanner.early_stop`, the service's ``early_stop=true``); it is run
maze by maze, exactly as the service runs one request, with noise seeded by
the maze's index.  1xS is the plain single sample.

For each preset: Validity / Single-Path / Length Ratio on the first N mazes
of a split, the candidates drawn and network calls per maze (mean), the
compute per plan (calls x FLOPs of one call, counted with ``FlopCounterMode``)
and the in-process latency of one request (sampling + verification of one
maze at batch K, or at the waves' sizes; no HTTP): the median over the
first R mazes, each run once after a warm-up.

    python -m bench.verified_presets [--model model_store/flow-48.pt] [--mazes 1000]
        [--presets 1x10 8x2 16x2-stop] [--runtime onnxruntime] [--threads 2] [--out FILE]

The split is the Table-1 eval split (``--seed 0``) by default, so the quality
column is comparable with Table 4.
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # `python bench/verified_presets.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from genplanner import runtimes, selfcond  # noqa: E402
from genplanner.early_stop import plan_in_waves  # noqa: E402
from genplanner.guidance import load_planner  # noqa: E402
from genplanner.maze import Maze  # noqa: E402
from genplanner.metrics import summarize  # noqa: E402
from genplanner.samplers import initial_noise, sample  # noqa: E402
from genplanner.symmetry import candidate_symmetry, from_candidates, to_candidates, undo  # noqa: E402
from genplanner.verifier import best_of  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402
from training.ensemble import member_calls  # noqa: E402
from training.evaluate import evaluate  # noqa: E402
from training.predict import conditions  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Preset:
    samples: int
    steps: int
    early_stop: bool = False
    model: str | None = None  # a store model's name; None: --model

    def __str__(self) -> str:
        return (f"{self.model}: " if self.model else "") + f"{self.samples}x{self.steps}" + (
            "-stop" if self.early_stop else "")


def parse_preset(text: str) -> Preset:
    """'4x2' -> 4 candidates of 2 steps; '16x2-stop' -> the same in waves with early stop;
    'flow-48-1step:16x1-stop' -> that, of another model of --model's store."""
    model, _, text = text.rpartition(":")
    body, stop = (text[:-5], True) if text.lower().endswith("-stop") else (text, False)
    try:
        k, s = (int(v) for v in body.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a preset is [MODEL:]KxSTEPS[-stop], e.g. 4x2; got {text!r}") from None
    if k < 1 or s < 1:
        raise argparse.ArgumentTypeError(f"K and STEPS must be >= 1, got {text!r}")
    return Preset(k, s, stop, model or None)


def flops_per_call(module, size: int) -> int:
    """FLOPs of one network call of the TorchScript planner at batch 1."""
    from torch.utils.flop_counter import FlopCounterMode

    cond = selfcond.input_for(module, torch.zeros(1, 3, size, size))
    with torch.inference_mode(), FlopCounterMode(display=False) as fc:
        module(torch.randn(1, 1, size, size), torch.ones(1), cond)
    return int(fc.get_total_flops())


def maze_at(arrays, i: int) -> Maze:
    return Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])


def one_request(kind: str, model, arrays, i: int, p: Preset, seed: int):
    """Plan maze i as the service plans one request of preset p: (metrics, candidates drawn)."""
    cond = conditions(arrays, slice(i, i + 1))[0]
    maze = maze_at(arrays, i)
    n = cond.shape[-1]
    cands = to_candidates(cond, p.samples)
    x = initial_noise(p.samples, n, n, torch.Generator().manual_seed(seed))
    if not p.early_stop:
        out, _ = sample(kind, model, cands, p.steps, x=x)
        _, metrics, _ = best_of(maze, from_candidates(out)[:, 0].numpy(), int(arrays["length"][i]))
        return metrics, p.samples

    def draw(i0, i1):
        out, _ = sample(kind, model, cands[i0:i1], p.steps, x=x[i0:i1])
        return np.stack([undo(o[0], candidate_symmetry(i0 + j)).numpy() for j, o in enumerate(out)])

    r = plan_in_waves(maze, p.samples, draw, int(arrays["length"][i]))
    return r.metrics, r.drawn


def measure(kind: str, model, arrays, p: Preset, mazes: int, latency_mazes: int) -> dict:
    """Quality on ``mazes`` mazes, drawn candidates, and request latency over the first ``latency_mazes``."""
    n = min(mazes, len(arrays["walls"]))
    drawn: list[int] = []
    with torch.inference_mode():
        if p.early_stop:
            res = []
            for i in range(n):
                m, d = one_request(kind, model, arrays, i, p, seed=i)
                res.append(m)
                drawn.append(d)
            q = summarize(res)
        else:
            q = evaluate(kind, model, arrays, p.steps, n, samples=p.samples)
            drawn = [p.samples] * n
        one_request(kind, model, arrays, 0, p, seed=0)  # warm-up
        times = []
        for i in range(min(latency_mazes, n)):
            t0 = time.perf_counter()
            one_request(kind, model, arrays, i, p, seed=i)
            times.append(time.perf_counter() - t0)
    return {"preset": str(p), "samples": p.samples, "steps": p.steps, "early_stop": p.early_stop, "mazes": n,
            "drawn_mean": statistics.fmean(drawn), "drawn_max": max(drawn), "validity": q["validity"],
            "single_path": q["single_path"], "length_ratio": q["length_ratio"],
            "latency_ms_p50": 1000 * statistics.median(times), "latency_mazes": len(times)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=ROOT / "model_store" / "flow-48.pt")
    ap.add_argument("--mazes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0, help="maze seed (0: the eval split)")
    ap.add_argument("--presets", type=parse_preset, nargs="+",
                    default=[parse_preset(p) for p in ("1x10", "8x1", "4x2", "8x2", "2x3", "4x3", "16x2-stop")])
    ap.add_argument("--latency-mazes", type=int, default=50, help="requests timed per preset (the first mazes)")
    ap.add_argument("--runtime", default=runtimes.DEFAULT_RUNTIME, choices=runtimes.RUNTIMES)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks_verified_presets.md")
    ap.add_argument("--note", help="how the machine was when measured (printed with the machine)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    loaded = {}
    rows = []
    for p in args.presets:
        path = args.model if p.model is None else args.model.parent / f"{p.model}.pt"
        if path not in loaded:
            loaded[path] = load(path, args)
        card, module, runtime, flops, arrays = loaded[path]
        r = measure(card["kind"], module, arrays, p, args.mazes, args.latency_mazes)
        r.update(model=card["name"], runtime=runtime, calls_mean=r["drawn_mean"] * p.steps,
                 gflop_per_plan=r["drawn_mean"] * p.steps * flops / 1e9)
        rows.append(r)
        print(json.dumps(rows[-1]), flush=True)
    write(args, argv, loaded, rows)


def load(path: Path, args):
    """(card, module on --runtime, runtime served, FLOPs per call, eval split) of one model."""
    module, card = load_planner(path)
    size = int(card["grid_size"])
    guide = card.get("guidance")
    done = runtimes.convert(module, args.runtime, size, args.threads, path,
                            path.parent / guide["guide"] if guide else None, path.parent / runtimes.CACHE_DIR,
                            card)
    if done.fallback:
        print(f"note: {card['name']}: {done.fallback}", file=sys.stderr)
    arrays = generate_split(table1_config(size, seed=args.seed), "eval", workers=1)
    return card, done.module, done.runtime, flops_per_call(module, size), arrays


def write(args, argv, loaded: dict, rows) -> None:
    card, _, runtime, _, arrays = loaded[args.model] if args.model in loaded else next(iter(loaded.values()))
    size = int(card["grid_size"])
    models = ", ".join(f"`{c['name']}` ({f / 1e6:,.0f} MFLOP per network call)" for c, _, _, f, _ in loaded.values())
    cmd = "python -m bench.verified_presets " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = [
        "# Verified best-of-K at few steps against one long sample\n",
        f"Command: `{cmd.strip()}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
        f"Machine: {platform.processor() or platform.machine()}, torch / ONNX Runtime threads: {args.threads}, "
        f"runtime {runtime}{'; ' + args.note if args.note else ''}  ",
        f"Models: {models}; a preset of another model than `{args.model.stem}` names it; mazes: the "
        f"first {min(args.mazes, len(arrays['walls']))} of the "
        f"{'Table-1 eval split' if args.seed == 0 else f'seed-{args.seed} split'} at {size}×{size}  ",
        "Latency: one request (one maze: K rows in one batch, or the waves of `-stop`, S steps, then the "
        f"verifier), in process, no HTTP; the median over the first {args.latency_mazes} mazes\n",
    ]
    members = member_calls(card)
    if members > 1:
        lines.append(f"Ensemble: `{card['name']}` is the mean output of {members} nets (`training.ensemble`): "
                     f"one planner call is {members} member calls\n")
    entry = card.get("guidance")
    if entry:
        lines.append(f"Guidance: `{card['name']}` is autoguided (w = {entry['weight']:g}, runs of "
                     f"{entry.get('min_steps', 1)}+ steps): a guided step is one planner call and one guide call; "
                     "the calls column counts planner calls\n")
    lines += [
        "`-stop`: the K candidates drawn in waves of 1, 1, 2, 4, ... that stop after the first wave holding a "
        "valid single-path candidate (`early_stop=true`); `drawn` = candidates sampled per maze, mean (max).\n",
        "| preset | drawn | network calls | GFLOP per plan | Validity % | Single-Path % | Length Ratio | "
        "latency p50 ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lr = "—" if r["length_ratio"] is None else f"{r['length_ratio']:.3f}"
        lines.append(f"| {r['preset']} | {r['drawn_mean']:.2f} ({r['drawn_max']}) | {r['calls_mean']:.2f} | "
                     f"{r['gflop_per_plan']:.2f} | {r['validity']:.1f} | {r['single_path']:.1f} | {lr} | "
                     f"{r['latency_ms_p50']:.0f} |")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
