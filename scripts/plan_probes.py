"""Probes of a planner's raw output on validation mazes: an output shift, a
symmetry-averaged velocity, and why valid plans are not single-path.

    python scripts/plan_probes.py MODEL [--seed 301] [--limit 500] [--steps 1]
        [--shifts -0.4 0 0.4] [--symmetries 1 8] [--causes]

MODEL is an exported file or ``REV:PATH`` (``scripts/failure_buckets.py``).
Every probe runs on the same mazes and the same noise, scored by
``genplanner.metrics``.

- ``--shifts D ...``: the metrics of ``output - D`` (the same as a bias of -D
  in the net's last layer; the protocol's threshold is 0, so this only asks
  how far the plans are from it).
- ``--symmetries K ...``: one trajectory per maze whose every call is the mean
  of the net over a group of K dihedral transforms of (x_t, maze), mapped back
  (``GROUPS``; K network calls per call; K = 1 is the net itself).
- ``--causes``: for each valid plan that is not single-path, which rule it
  breaks (a branch cell, a spur: an end other than start and goal, an island:
  a second component, a wall cell) and how many cells it has beyond its route.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
for where in (ROOT, ROOT / "scripts"):
    if str(where) not in sys.path:
        sys.path.insert(0, str(where))

from failure_buckets import load  # noqa: E402
from genplanner.maze import Maze  # noqa: E402
from genplanner.metrics import count_components, neighbour_counts, path_cells, summarize  # noqa: E402
from genplanner.symmetry import ORDER, dihedral, undo  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402
from training.predict import predict, score  # noqa: E402


# groups of the dihedral symmetries (``genplanner.symmetry`` indices) by size:
# the identity, one mirror, the four turns, all eight
GROUPS = {1: (0,), 2: (0, 4), 4: (0, 1, 2, 3), 8: tuple(range(ORDER))}


class SymmetryAverage(torch.nn.Module):
    """The mean of ``net`` over the k transforms of ``GROUPS[k]`` applied to its
    input, each output mapped back: exactly equivariant to that group."""

    def __init__(self, net, k: int):
        super().__init__()
        if isinstance(k, bool) or k not in GROUPS:
            raise ValueError(f"k must be one of {sorted(GROUPS)}, got {k!r}")
        self.net, self.k, self.group = net, k, GROUPS[k]
        if hasattr(net, "self_cond"):  # how the net is sampled
            self.self_cond = net.self_cond

    def for_steps(self, steps: int):
        inner = self.net.for_steps(steps) if hasattr(self.net, "for_steps") else self.net
        return SymmetryAverage(inner, self.k)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        ks = self.group
        v = self.net(torch.cat([dihedral(x, s) for s in ks]), t.repeat(self.k),
                     torch.cat([dihedral(cond, s) for s in ks])).float()
        return torch.stack([undo(v[i * b:(i + 1) * b], s) for i, s in enumerate(ks)]).mean(0)


def maze_of(arrays, i: int) -> Maze:
    return Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])


def shifted(arrays, outputs: np.ndarray, shift: float) -> dict:
    """The table row of ``outputs - shift``."""
    return summarize(score(arrays, outputs - shift))


def causes(maze: Maze, output: np.ndarray) -> list[str]:
    """Which single-path rules a plan breaks (``genplanner.metrics.evaluate_plan``)."""
    p = path_cells(maze, output)
    nb = neighbour_counts(p) * p
    tags = []
    if (p & maze.walls).any():
        tags.append("wall")
    if (nb >= 3).any():
        tags.append("branch")
    ends = {tuple(int(v) for v in e) for e in np.argwhere(nb == 1)}
    if ends - {maze.start, maze.goal}:
        tags.append("spur")
    if count_components(p) > 1:
        tags.append("island")
    return tags


def not_single_path(arrays, outputs: np.ndarray, results) -> tuple[Counter, list[int]]:
    """For the valid plans that are not single-path: how often each combination
    of broken rules occurs, and each plan's cells beyond its route."""
    combos, extra = Counter(), []
    for i, r in enumerate(results):
        if not r.validity or r.single_path:
            continue
        maze = maze_of(arrays, i)
        combos["+".join(causes(maze, outputs[i])) or "other"] += 1
        extra.append(int(path_cells(maze, outputs[i]).sum()) - (r.path_length + 1))
    return combos, extra


def _line(label: str, row: dict) -> str:
    return (f"{label}: validity {row['validity']:.1f} single-path {row['single_path']:.1f} "
            f"BR {row['branch_rate']:.2f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", help="an exported .pt file or REV:PATH")
    ap.add_argument("--seed", type=int, default=301, help="validation maze seed (0 is the eval split)")
    ap.add_argument("--limit", type=int, default=500)
    ap.add_argument("--steps", type=int, default=1)
    ap.add_argument("--shifts", type=float, nargs="*", default=[])
    ap.add_argument("--symmetries", type=int, nargs="*", default=[])
    ap.add_argument("--causes", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        module, card = load(args.model, Path(tmp))
    if card["kind"] != "flow" and args.symmetries:
        raise SystemExit("--symmetries averages a flow's velocity; this model is " + card["kind"])
    if set(args.symmetries) - set(GROUPS):
        raise SystemExit(f"--symmetries: each K must be one of {sorted(GROUPS)}")
    arrays = generate_split(table1_config(int(card["grid_size"]), seed=args.seed), "eval", workers=1)
    n = min(args.limit, len(arrays["walls"]))
    print(f"{args.model}: {n} mazes, seed {args.seed}, {args.steps} steps")
    out = predict(card["kind"], module, arrays, n=n, steps=args.steps, seed=0)
    for d in args.shifts:
        print(_line(f"shift {d:+.2f}", shifted(arrays, out, d)))
    for k in args.symmetries:
        net = module if k == 1 else SymmetryAverage(module, k)
        sym = out if k == 1 else predict("flow", net, arrays, n=n, steps=args.steps, seed=0, batch_size=50)
        print(_line(f"symmetries {k}", summarize(score(arrays, sym))))
    if args.causes:
        res = score(arrays, out)
        combos, extra = not_single_path(arrays, out, res)
        print(f"valid {sum(r.validity for r in res)}, single-path {sum(r.single_path for r in res)}; "
              f"valid but not single-path: " + (", ".join(f"{c} {m}" for c, m in combos.most_common()) or "none"))
        if extra:
            print(f"  cells beyond the route: median {np.median(extra):g}, one extra cell in "
                  f"{sum(e == 1 for e in extra)} of {len(extra)}")


if __name__ == "__main__":
    main()
