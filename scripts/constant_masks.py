"""What masks with no model behind them score under the shared metrics.

    python scripts/constant_masks.py [--sizes 48] [--out docs/results/constant_masks_size48.md]

Two reference outputs, scored on each size's Table-1 eval split by
``genplanner.metrics`` (the same code as every table):

- ``all cells``: every cell of the grid is in the mask (raw output +1 everywhere);
- ``free cells``: every cell that is not a wall.

Both connect start and goal in every solvable maze, so their validity is 100 %
with 0 % single-path and a length ratio of 1.00.  This is the profile of the
paper's 1-step DiffPlanner row (98.9 % validity, 0.0 % single-path, LR 1.00,
71 % branch rate): a near-full mask, which validity alone rewards.
"""
from __future__ import annotations

import argparse
import json
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runs from a checkout without `pip install -e .`
    sys.path.insert(0, str(ROOT))

from genplanner.maze import Maze  # noqa: E402
from genplanner.metrics import evaluate_plan, summarize  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402


def constant_outputs(walls: np.ndarray) -> dict[str, np.ndarray]:
    """Raw outputs (> 0 is in the mask) of the two reference masks for one maze."""
    return {
        "all cells": np.ones(walls.shape, np.float32),
        "free cells": np.where(walls > 0, -1.0, 1.0).astype(np.float32),
    }


def score_split(split: dict[str, np.ndarray], limit: int | None = None) -> dict[str, dict]:
    n = len(split["walls"]) if limit is None else min(limit, len(split["walls"]))
    results: dict[str, list] = {}
    for i in range(n):
        maze = Maze.from_masks(split["walls"][i], split["start"][i], split["goal"][i])
        for name, out in constant_outputs(split["walls"][i]).items():
            results.setdefault(name, []).append(evaluate_plan(maze, out))
    return {name: summarize(rows) for name, rows in results.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[48])
    ap.add_argument("--limit", type=int, default=None, help="first N eval mazes (default: all)")
    ap.add_argument("--out", type=Path, default=None, help="write Markdown here and JSON beside it")
    args = ap.parse_args(argv)

    rows = {}
    for size in args.sizes:
        split = generate_split(table1_config(size), "eval", workers=1)
        rows[size] = score_split(split, args.limit)

    command = "python scripts/constant_masks.py " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = ["# Constant masks under the shared metrics", "",
             f"Command: `{command.strip()}`  ",
             f"Date: {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC  ",
             "Eval mazes per row: " + ("all (Table 1 eval split)" if args.limit is None else f"first {args.limit}"), "",
             "No model: the mask is fixed. Validity alone rewards a full mask; single-path does not.", "",
             "| Size | Mask | Mazes | Validity % | Single-Path % | Length Ratio | Branch-Rate % |",
             "|---|---|---|---|---|---|---|"]
    for size, by_mask in rows.items():
        for name, s in by_mask.items():
            lines.append(f"| {size} | {name} | {s['n']} | {s['validity']:.2f} | {s['single_path']:.2f} | "
                         f"{s['length_ratio']:.2f} | {s['branch_rate']:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        args.out.with_suffix(".json").write_text(
            json.dumps({"command": command.strip(), "rows": {str(k): v for k, v in rows.items()}}, indent=2) + "\n")


if __name__ == "__main__":
    main()
