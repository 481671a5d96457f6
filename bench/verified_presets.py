"""Verified best-of-K at few steps against one long sample: quality and latency.

For each preset K×S (K candidates in one batch, S sampler steps each, the
shared verifier: :func:`training.evaluate.evaluate` with ``samples=K``, so
candidate i is sampled on symmetry i of the maze) it reports Validity /
Single-Path on the first N mazes of a split, the network calls per maze, and
the in-process latency of one request (sampling + verification of one maze, no
HTTP) as the median of R runs.  1×S is the plain single sample.

    python -m bench.verified_presets [--model model_store/flow-48.pt] [--mazes 300]
        [--presets 1x10 8x1 4x2 8x2 2x3 4x3] [--threads 2] [--out docs/benchmarks_verified_presets.md]

The split is the Table-1 eval split (``--seed 0``) by default, so the quality
column is comparable with Table 4; nothing served is chosen by this script.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # `python bench/verified_presets.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from genplanner.guidance import load_planner  # noqa: E402
from genplanner.maze import Maze  # noqa: E402
from genplanner.samplers import sample  # noqa: E402
from genplanner.symmetry import from_candidates, to_candidates  # noqa: E402
from genplanner.verifier import best_of  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402
from training.ensemble import member_calls  # noqa: E402
from training.evaluate import evaluate  # noqa: E402
from training.predict import conditions  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def parse_preset(text: str) -> tuple[int, int]:
    """'4x2' -> (4 candidates, 2 steps)."""
    try:
        k, s = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a preset is KxSTEPS, e.g. 4x2; got {text!r}") from None
    if k < 1 or s < 1:
        raise argparse.ArgumentTypeError(f"K and STEPS must be >= 1, got {text!r}")
    return k, s


def request_latency(kind: str, model, arrays, k: int, steps: int, repeats: int) -> float:
    """Median seconds to sample K candidates of one maze and verify them."""
    cond = conditions(arrays, slice(0, 1))[0]
    maze = Maze.from_masks(arrays["walls"][0], arrays["start"][0], arrays["goal"][0])
    times = []
    with torch.inference_mode():
        for r in range(repeats + 1):  # the first run warms up
            t0 = time.perf_counter()
            x, _ = sample(kind, model, to_candidates(cond, k), steps)
            best_of(maze, from_candidates(x)[:, 0].numpy())
            if r:
                times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=ROOT / "model_store" / "flow-48.pt")
    ap.add_argument("--mazes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0, help="maze seed (0: the eval split)")
    ap.add_argument("--presets", type=parse_preset, nargs="+",
                    default=[parse_preset(p) for p in ("1x10", "8x1", "4x2", "8x2", "2x3", "4x3")])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks_verified_presets.md")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    model, card = load_planner(args.model)
    kind, size = card["kind"], int(card["grid_size"])
    arrays = generate_split(table1_config(size, seed=args.seed), "eval", workers=1)
    rows = []
    for k, steps in args.presets:
        q = evaluate(kind, model, arrays, steps, args.mazes, samples=k)
        lat = request_latency(kind, model, arrays, k, steps, args.repeats)
        rows.append({"samples": k, "steps": steps, "calls": k * steps, "validity": q["validity"],
                     "single_path": q["single_path"], "length_ratio": q["length_ratio"], "latency_ms": 1000 * lat})
        print(json.dumps(rows[-1]), flush=True)
    cmd = "python -m bench.verified_presets " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = [
        "# Verified best-of-K at few steps against one long sample\n",
        f"Command: `{cmd.strip()}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
        f"Machine: {platform.processor() or platform.machine()}, {args.threads} torch threads  ",
        f"Model: `{args.model.name}` ({card['name']}); mazes: the first {min(args.mazes, len(arrays['walls']))} of "
        f"the {'Table-1 eval split' if args.seed == 0 else f'seed-{args.seed} split'} at {size}×{size}  ",
        "Latency: one request (one maze: K rows in one batch, S steps, then the verifier), in process, no HTTP, "
        f"median of {args.repeats}\n",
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
        "| K × steps | network calls | Validity % | Single-Path % | Length Ratio | latency ms |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lr = "—" if r["length_ratio"] is None else f"{r['length_ratio']:.3f}"
        lines.append(f"| {r['samples']} × {r['steps']} | {r['calls']} | {r['validity']:.1f} | "
                     f"{r['single_path']:.1f} | {lr} | {r['latency_ms']:.0f} |")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
