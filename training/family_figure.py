"""A figure of plans per maze family: what the planner draws, and where it fails.

``python -m training.family_figure --models flow-48 flow-48-mix --size 48 --n 2
--out docs/results/families_plans.png``: one row per family (its held-out split,
the first ``n`` mazes), columns the A* route and then each model's single-sample
plan, made as the service makes it (``training.family_eval.plan_outputs``).  Under
each plan a bar says how it scored: green valid and single-path, amber valid with
branches, red invalid.  OUT.json beside the PNG holds the command and the verdicts.
"""
from __future__ import annotations

import argparse
import io
import json
import shlex
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw

from genplanner.canvas import canvas_side, multiple_of
from genplanner.codec import encode_png
from genplanner.families import FAMILIES
from genplanner.guidance import load_planner
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan

from .family_data import family_eval_split
from .family_eval import EVAL_SEED, plan_outputs

CELL_PX = 5
BAR_PX = 5
PAD = 4
LABEL_PX = 84
VERDICT = {"single": (46, 160, 67), "branched": (230, 160, 20), "invalid": (200, 40, 40), "route": (255, 255, 255)}


def verdict(maze: Maze, output: np.ndarray) -> str:
    m = evaluate_plan(maze, output)
    return "invalid" if not m.validity else "single" if m.single_path else "branched"


def tile(maze: Maze, mask: np.ndarray, mark: str) -> Image.Image:
    """The maze with ``mask`` drawn on it, and a bar of ``mark``'s colour beneath."""
    im = Image.open(io.BytesIO(encode_png(maze, mask, cell_px=CELL_PX))).convert("RGB")
    out = Image.new("RGB", (im.width, im.height + BAR_PX), VERDICT[mark])
    out.paste(im, (0, 0))
    return out


def render(rows: list[tuple[str, list[Image.Image]]], header: list[str]) -> Image.Image:
    """Rows of tiles, a family label at each row's left and the column names on top."""
    w = max(t.width for _, ts in rows for t in ts)
    h = max(t.height for _, ts in rows for t in ts)
    cols = max(len(ts) for _, ts in rows)
    top = 16
    fig = Image.new("RGB", (LABEL_PX + cols * (w + PAD) + PAD, top + len(rows) * (h + PAD) + PAD), "white")
    draw = ImageDraw.Draw(fig)
    for j, name in enumerate(header):
        draw.text((LABEL_PX + PAD + j * (w + PAD), 3), name, fill="black")
    for i, (label, tiles) in enumerate(rows):
        y = top + PAD + i * (h + PAD)
        draw.text((4, y + h // 2 - 6), label, fill="black")
        for j, t in enumerate(tiles):
            fig.paste(t, (LABEL_PX + PAD + j * (w + PAD), y))
    return fig


def family_figure(store: Path, models: list[str], families: list[str], size: int, n: int,
                  seed: int = 0) -> tuple[Image.Image, dict]:
    """The figure, and per model and family the verdicts drawn (for the caption)."""
    loaded = [(name, *load_planner(store / f"{name}.pt")) for name in models]
    rows, verdicts = [], {name: {} for name in models}
    for fam in families:
        arrays = family_eval_split(fam, size, size, n, EVAL_SEED)
        mazes = [Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i]) for i in range(n)]
        per_model = []
        for name, module, card in loaded:
            side = canvas_side(int(card["grid_size"]), multiple_of(card), size, size, "model")
            x = plan_outputs(module, card["kind"], arrays, int(card["default_steps"]), 1, side, seed)[:, 0]
            marks = [verdict(m, x[i]) for i, m in enumerate(mazes)]
            verdicts[name][fam] = marks
            per_model.append([tile(m, x[i], marks[i]) for i, m in enumerate(mazes)])
        for i, m in enumerate(mazes):
            rows.append((fam if i == 0 else "", [tile(m, arrays["path"][i], "route")] + [p[i] for p in per_model]))
    return render(rows, ["A* route", *models]), verdicts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.family_figure", description=__doc__.split("\n\n")[0])
    ap.add_argument("--store", type=Path, default=Path("model_store"))
    ap.add_argument("--models", nargs="+", default=["flow-48", "flow-48-mix"])
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES)
    ap.add_argument("--size", type=int, default=48, help="square mazes of this side (default 48)")
    ap.add_argument("--n", type=int, default=2, help="mazes per family (default 2)")
    ap.add_argument("--seed", type=int, default=0, help="sampling noise (default 0)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path("docs/results/families_plans.png"))
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error(f"--n must be >= 1, got {args.n}")
    if args.threads:
        torch.set_num_threads(args.threads)
    fig, verdicts = family_figure(args.store, args.models, args.families, args.size, args.n, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.save(args.out)
    command = "python -m training.family_figure " + shlex.join(sys.argv[1:] if argv is None else argv)
    args.out.with_suffix(".json").write_text(json.dumps({"command": command, "size": args.size,
                                                         "models": args.models, "verdicts": verdicts}, indent=1))
    print(command)
    for name, fams in verdicts.items():
        print(name, " ".join(f"{f}:{''.join(v[0] for v in marks)}" for f, marks in fams.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
