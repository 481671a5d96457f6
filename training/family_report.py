"""docs/results/families.md from the maze-family evals' JSON files.

``python -m training.family_report docs/results/families_*.json --figure
docs/results/families_plans.png --out docs/results/families.md``: every row that
``training.family_eval`` measured, grouped by K (1: one sample; K > 1: verified
best-of-K) and by maze shape, one table each: families down, models across,
each cell validity / single-path % (n mazes), then the mean length ratio of the
valid plans and the branch rate %.  Each table lists the commands that measured
its rows; nothing here is typed by hand.  Where a model was measured twice on a
cell, the row with more mazes is kept.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from genplanner.families import FAMILIES

from .family_eval import EVAL_SEED, TABLE1

ORDER = (TABLE1, *FAMILIES)


def load_rows(paths: list[Path]) -> list[dict]:
    """Every row of the files; of two rows of one (model, family, shape, K, canvas), the one of more mazes."""
    best: dict[tuple, dict] = {}
    for p in paths:
        rows = json.loads(Path(p).read_text())
        if not isinstance(rows, list):
            raise ValueError(f"{p}: not a list of family_eval rows")
        for r in rows:
            key = (r["model"], r["family"], r["height"], r["width"], r["samples"], r.get("canvas"))
            r = dict(r, source=Path(p).name)
            if key not in best or r["n"] > best[key]["n"]:
                best[key] = r
    return list(best.values())


def _shape(r: dict) -> str:
    return f"{r['height']}x{r['width']}"


def _cell(r: dict | None) -> str:
    if r is None:
        return ""
    lr = "-" if r["length_ratio"] is None else f"{r['length_ratio']:.3f}"
    return f"{r['validity']:.1f} / {r['single_path']:.1f} ({r['n']}) · {lr} · {r['branch_rate']:.2f}"


def _area(shape: str) -> tuple:
    h, w = map(int, shape.split("x"))
    return (h != w, max(h, w), h * w)


def render(rows: list[dict], figure: dict | None = None, figure_path: str | None = None,
           notes: list[str] | None = None) -> str:
    lines = ["# Maze families: every kind of maze, every size", "",
             *[f"> **Note:** {n}\n" for n in notes or []],
             "Written by `python -m training.family_report` from the JSON files of `python -m training.family_eval` "
             "(do not edit by hand; rerun the commands). Held-out mazes of each family "
             f"(`genplanner/families.py`, `training/family_data.py`, seed {EVAL_SEED}); `{TABLE1}` is the first n "
             "mazes of the paper's Table 1 eval split. Each maze runs as the service runs it: padded to the model's "
             "grid (or at its own size rounded up where it is larger), candidate i on symmetry i, the plan cropped "
             "back to the maze as drawn.", "",
             "Cell: validity / single-path % (n mazes) · mean length ratio of the valid plans · branch rate %. "
             "K = 1 is one sample at the card's default steps; K > 1 is verified best-of-K "
             "(a candidate counts only if it verifies).", ""]
    for k in sorted({r["samples"] for r in rows}):
        for shape in sorted({_shape(r) for r in rows if r["samples"] == k}, key=_area):
            sel = [r for r in rows if r["samples"] == k and _shape(r) == shape]
            models = list(dict.fromkeys(r["model"] for r in sorted(sel, key=lambda r: r["model"])))
            cell = {(r["family"], r["model"]): r for r in sel}
            title = "one sample" if k == 1 else f"verified best-of-{k}"
            lines += [f"## {shape}, {title}", "", "| family | " + " | ".join(f"`{m}`" for m in models) + " |",
                      "|---|" + "---|" * len(models)]
            for fam in [f for f in ORDER if any((f, m) in cell for m in models)]:
                lines.append(f"| {fam} | " + " | ".join(_cell(cell.get((fam, m))) for m in models) + " |")
            commands = sorted({r.get("command") or f"(not recorded: see {r['source']})" for r in sel})
            lines += ["", "Measured by:", *[f"- `{c}`" for c in commands], ""]
    if figure is not None:
        lines += ["## Plans per family", "", f"![plans per family]({figure_path})", "",
                  "Columns: the A* route, then each model's single-sample plan; the bar under a plan is green "
                  "(valid, single path), amber (valid, with branches) or red (invalid).", "",
                  f"Command: `{figure['command']}`", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.family_report", description=__doc__.split("\n\n")[0])
    ap.add_argument("inputs", type=Path, nargs="+", help="JSON files written by training.family_eval --out")
    ap.add_argument("--figure", type=Path, default=None, help="a PNG of training.family_figure (its JSON beside it)")
    ap.add_argument("--out", type=Path, default=Path("docs/results/families.md"))
    ap.add_argument("--note", action="append", default=[], help="a line under the title (repeatable): what a "
                    "reader must know, e.g. which columns are of weights since replaced")
    args = ap.parse_args(argv)
    figure_json = None if args.figure is None else args.figure.with_suffix(".json")
    try:
        rows = load_rows([p for p in args.inputs if p != figure_json])
    except (ValueError, KeyError, json.JSONDecodeError) as e:
        ap.error(str(e))
    figure = None if figure_json is None else json.loads(figure_json.read_text())
    rel = None if args.figure is None else os.path.relpath(args.figure, args.out.parent)
    args.out.write_text(render(rows, figure, rel, args.note))
    print(f"{args.out}: {len(rows)} rows")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
