"""The maze-families report: each family x each shape, on held-out splits.

``python -m training.family_eval --models flow-48 flow-48-mix --n 200`` scores
exported planners on :func:`training.family_data.family_eval_split` mazes
(fixed seed :data:`EVAL_SEED`, never trained on: training draws from other
seeds), the way the service runs them: the maze padded with walls to a square
canvas (the model's grid, or with ``--canvas fit`` the maze's longer side
rounded up to the net's multiple), candidate i on symmetry i mod 8, the output
cropped back to the maze and scored there by the shared metrics
(:mod:`genplanner.metrics`, :func:`genplanner.verifier.best_of`).
Writes a markdown table and its JSON.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from genplanner.canvas import canvas_side, multiple_of
from genplanner.families import FAMILIES, min_side
from genplanner.guidance import load_planner
from genplanner.maze import Maze
from genplanner.metrics import summarize
from genplanner.samplers import initial_noise, sample
from genplanner.symmetry import from_candidates, to_candidates
from genplanner.verifier import best_of

from .data import TABLE1 as TABLE1_SIZES
from .family_data import family_eval_split

EVAL_SEED = 6500
SQUARE = (8, 16, 32, 48)
NON_SQUARE = ((5, 44), (48, 17), (24, 48), (31, 40))
LARGE = (96, 128)  # report only: the nets are fully convolutional
TABLE1 = "table1"  # pseudo-family: Table 1's own eval split (square sizes 8-48 only)


def pad(arrays: dict, side: int) -> dict:
    """The split's mazes in the top-left corner of a side x side canvas of walls."""
    n, h, w = arrays["walls"].shape
    out = {}
    for k in ("walls", "start", "goal", "path"):
        a = np.full((n, side, side), 1 if k == "walls" else 0, np.uint8)
        a[:, :h, :w] = arrays[k]
        out[k] = a
    return out


@torch.inference_mode()
def plan_outputs(module, kind: str, arrays: dict, steps: int, samples: int, side: int,
                 seed: int = 0, batch_rows: int = 64) -> np.ndarray:
    """The planner's outputs (n, samples, H, W) on a split, as the service makes
    them: each maze padded to the side x side canvas, candidate i on symmetry i,
    mapped back and cropped to the maze."""
    n, h, w = arrays["walls"].shape
    canvas = pad(arrays, side)
    cond_all = torch.from_numpy(np.stack([canvas["walls"], canvas["start"], canvas["goal"]], 1)).float()
    g = torch.Generator().manual_seed(seed)
    per_call = max(1, batch_rows // samples)
    outs = []
    for i0 in range(0, n, per_call):
        idx = range(i0, min(n, i0 + per_call))
        cond = torch.cat([to_candidates(cond_all[i], samples) for i in idx])
        x1 = initial_noise(len(cond), side, side, g)
        x, _ = sample(kind, module, cond, steps, g, x=x1)
        x = torch.stack([from_candidates(xm) for xm in x.reshape(-1, samples, *x.shape[1:])])
        outs.append(x[:, :, 0, :h, :w].numpy())
    return np.concatenate(outs)


def score_split(module, kind: str, arrays: dict, steps: int, samples: int, side: int,
                seed: int = 0, batch_rows: int = 64) -> dict:
    """Metrics of best-of-``samples`` plans (1: a single sample) on one split."""
    t0 = time.time()
    x = plan_outputs(module, kind, arrays, steps, samples, side, seed, batch_rows)
    res = []
    for i in range(len(x)):
        maze = Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])
        res.append(best_of(maze, x[i], int(arrays["length"][i]))[1])
    row = summarize(res)
    row.update(n=len(x), steps=steps, samples=samples, canvas=side, seconds=round(time.time() - t0, 1))
    return row


def split(family: str, height: int, width: int, n: int, data_dir: Path) -> dict | None:
    """The held-out mazes of one row: the family's split at the fixed seed, or for
    ``table1`` the first n of Table 1's eval split (square sizes only); None where
    the family has no maze of that shape."""
    if family == TABLE1:
        if height != width or height not in TABLE1_SIZES:
            return None
        from .data import ensure_dataset, table1_config
        ev = ensure_dataset(table1_config(height), data_dir)["eval"]
        return {k: v[:n] for k, v in ev.items()}
    if min(height, width) < min_side(family):
        return None
    return family_eval_split(family, height, width, n, EVAL_SEED)


def shapes_for(names: list[str]) -> list[tuple[int, int]]:
    out = []
    for s in names:
        if s == "square":
            out += [(n, n) for n in SQUARE]
        elif s == "nonsquare":
            out += list(NON_SQUARE)
        elif s == "large":
            out += [(n, n) for n in LARGE]
        else:
            h, _, w = s.partition("x")
            out.append((int(h), int(w or h)))
    return out


def run(store: Path, models: list[str], families: list[str], shapes: list[tuple[int, int]], n: int,
        samples: list[int], canvas: str, steps: int | None, out: Path | None,
        data_dir: Path = Path("data"), command: str = "") -> list[dict]:
    rows = []
    for name in models:
        module, card = load_planner(store / f"{name}.pt")
        k_steps = steps or int(card["default_steps"])
        for h, w in shapes:
            for fam in families:
                try:
                    arrays = split(fam, h, w, n, data_dir)
                except RuntimeError as e:  # a family that cannot fill this shape (caves 5 cells wide)
                    print(f"{fam} {h}x{w}: skipped ({e})", flush=True)
                    continue
                if arrays is None:  # the shape is not one this family has
                    continue
                side = canvas_side(int(card["grid_size"]), multiple_of(card), h, w, canvas)
                for k in samples:
                    r = score_split(module, card["kind"], arrays, k_steps, k, side)
                    r.update(model=name, family=fam, height=h, width=w, command=command)
                    rows.append(r)
                    print(f"{name} {fam:12s} {h}x{w} K={k}: validity {r['validity']:.1f} single-path "
                          f"{r['single_path']:.1f} LR {r['length_ratio'] or 0:.3f} ({r['seconds']} s)", flush=True)
                    if out is not None:
                        write(rows, out, canvas, command)
    return rows


def write(rows: list[dict], out: Path, canvas: str, command: str = "") -> None:
    """OUT.json (every row) and OUT.md: the command that wrote them, then per model
    and K a table of families by shapes, each cell validity / single-path %, then
    the length ratios."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    lines = [f"# Maze families: validity / single-path %, held-out splits (seed {EVAL_SEED})", "",
             f"Canvas `{canvas}`; n mazes per cell (in brackets); K = candidates of verified best-of-K; "
             f"`{TABLE1}` is the first n of Table 1's eval split.", ""]
    if command:
        lines[2:2] = [f"Command: `{command}`", ""]
    for model, k in dict.fromkeys((r["model"], r["samples"]) for r in rows):
        sel = [r for r in rows if r["model"] == model and r["samples"] == k]
        shapes = list(dict.fromkeys(f"{r['height']}x{r['width']}" for r in sel))
        fams = list(dict.fromkeys(r["family"] for r in sel))
        cell = {(r["family"], f"{r['height']}x{r['width']}"): r for r in sel}
        lines += [f"## {model}, K = {k}", "", "| family | " + " | ".join(shapes) + " |",
                  "|---|" + "---|" * len(shapes)]
        for f in fams:
            vals = [cell.get((f, sh)) for sh in shapes]
            lines.append(f"| {f} | " + " | ".join(
                "" if r is None else f"{r['validity']:.1f} / {r['single_path']:.1f} ({r['n']})" for r in vals) + " |")
        lrs = [r["length_ratio"] for r in sel if r["length_ratio"] is not None]
        if lrs:
            lines += ["", f"Length ratio of valid plans: {min(lrs):.3f}–{max(lrs):.3f} over the cells; "
                          f"branch rate {min(r['branch_rate'] for r in sel):.2f}–{max(r['branch_rate'] for r in sel):.2f} %."]
        lines.append("")
    out.with_suffix(".md").write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.family_eval", description=__doc__.split("\n\n")[0])
    ap.add_argument("--store", type=Path, default=Path("model_store"))
    ap.add_argument("--models", nargs="+", default=["flow-48"])
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES + (TABLE1,),
                    help=f"maze families (default all), and {TABLE1} for Table 1's eval split")
    ap.add_argument("--data-dir", type=Path, default=Path("data"), help="Table 1 dataset cache (default data/)")
    ap.add_argument("--shapes", nargs="+", default=["square", "nonsquare"],
                    help="square (8 16 32 48), nonsquare (5x44 48x17 24x48 31x40), large (96 128), or HxW")
    ap.add_argument("--n", type=int, default=200, help="mazes per family and shape")
    ap.add_argument("--samples", type=int, nargs="+", default=[1], help="K of best-of-K (1: one sample)")
    ap.add_argument("--canvas", choices=["model", "fit"], default="model")
    ap.add_argument("--steps", type=int, default=None, help="sampler steps (default: the card's)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write OUT.md and OUT.json")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error(f"--n must be >= 1, got {args.n}")
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        shapes = shapes_for(args.shapes)
    except ValueError:
        ap.error(f"--shapes: expected square, nonsquare, large or HxW, got {args.shapes}")
    import shlex
    command = "python -m training.family_eval " + shlex.join(sys.argv[1:] if argv is None else argv)
    run(args.store, args.models, args.families, shapes, args.n, args.samples, args.canvas, args.steps, args.out,
        args.data_dir, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
