"""The served planners on mazes of another implementation: the `maze-dataset`
package's lattice generators (github.com/understanding-search/maze-dataset).

Our own generators (genplanner/families.py) drew every training maze; this
asks whether the planners learned mazes or five generators.  The package is
not a dependency of the project: install it beside it (it needs
``muutils==0.8.12`` here), e.g.

    python -m venv --system-site-packages /tmp/md && /tmp/md/bin/pip install muutils==0.8.12 maze-dataset
    /tmp/md/bin/python scripts/maze_dataset_eval.py --models flow-8-soup:3 flow-16-all:7 flow-32:15 \\
        flow-48-soup:23 --n 50 --out docs/results/maze_dataset_served

MODEL:R plans mazes of R x R lattice cells, drawn by ``LatticeMaze.as_pixels``
as (2R+1) x (2R+1) grids with one-cell walls, each maze run the way the service
runs it (training.family_eval: padded to the model's grid, cropped back, scored
by the shared metrics).  Start and goal: two lattice cells drawn at random whose
A* route has at least the families' route floor (training.family_data).  Each
maze is seeded by (EVAL seed, generator, R, index) through numpy's and Python's
global generators, which the package draws from.
"""
from __future__ import annotations

import argparse
import random
import sys
import zlib
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from genplanner.astar import astar, route_mask  # noqa: E402
from genplanner.canvas import canvas_side, multiple_of  # noqa: E402
from genplanner.guidance import load_planner  # noqa: E402
from training.family_data import route_floor  # noqa: E402
from training.family_eval import EVAL_SEED, score_split, write  # noqa: E402

# name -> (generator, keyword arguments): the package's generators, a few with
# their options set to kinds our families lack (a corridor without forks, DFS
# with loops punched in, percolation of another p)
GENERATORS = {
    "dfs": ("gen_dfs", {}),
    "dfs-noforks": ("gen_dfs", {"do_forks": False}),
    "dfs-percolation": ("gen_dfs_percolation", {"p": 0.2}),
    "kruskal": ("gen_kruskal", {}),
    "prim": ("gen_prim", {}),
    "wilson": ("gen_wilson", {}),
    "recursive-division": ("gen_recursive_division", {}),
    "percolation": ("gen_percolation", {"p": 0.5}),
}


def draw(name: str, r: int, n: int, seed: int = EVAL_SEED) -> dict[str, np.ndarray]:
    """n mazes of one generator on an r x r lattice, as the arrays of a held-out split."""
    gen, kw = GENERATORS[name]
    side = 2 * r + 1
    floor = route_floor(side, side)
    out = {k: np.zeros((n, side, side), np.uint8) for k in ("walls", "start", "goal", "path")}
    length = np.zeros(n, np.int32)
    for i in range(n):
        for attempt in range(100):  # a maze with no such pair (a forkless DFS that ended early) is drawn again
            walls, pair = _maze_and_pair(gen, kw, r, floor, f"{seed}:{name}:{r}:{i}" + (f":{attempt}" if attempt else ""))
            if pair is not None:
                break
        else:
            raise RuntimeError(f"{name} r={r}: no maze with a start/goal pair of a {floor}+ move route")
        (start, goal), route = pair
        out["walls"][i], length[i] = walls, len(route) - 1
        out["start"][i][start] = out["goal"][i][goal] = 1
        out["path"][i] = route_mask(route, (side, side))
    return {**out, "length": length}


def _maze_and_pair(gen: str, kw: dict, r: int, floor: int, key: str):
    """One maze seeded by ``key`` and a (start, goal) pair of lattice cells with a
    route of ``floor`` or more moves, with the route; the pair is None where 1,000
    draws found none."""
    from maze_dataset import LatticeMazeGenerators
    s = zlib.crc32(key.encode())
    np.random.seed(s)
    random.seed(s)
    rng = np.random.default_rng(s)
    walls = getattr(LatticeMazeGenerators, gen)(np.array([r, r]), **kw).as_pixels()[..., 0] == 0
    cells = [(2 * a + 1, 2 * b + 1) for a in range(r) for b in range(r) if not walls[2 * a + 1, 2 * b + 1]]
    for _ in range(1000 if len(cells) >= 2 else 0):
        a, b = rng.choice(len(cells), size=2, replace=False)
        route = astar(walls, cells[a], cells[b])
        if route is not None and len(route) - 1 >= floor:
            return walls, ((cells[a], cells[b]), route)
    return walls, None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--store", type=Path, default=ROOT / "model_store")
    ap.add_argument("--models", nargs="+", required=True, metavar="MODEL:R[,R...]",
                    help="a model and the lattice sizes it plans, e.g. flow-48-soup:23")
    ap.add_argument("--generators", nargs="+", default=list(GENERATORS), choices=list(GENERATORS))
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--samples", type=int, nargs="+", default=[1])
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write OUT.md and OUT.json")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    command = "python scripts/maze_dataset_eval.py " + " ".join(argv if argv is not None else sys.argv[1:])
    rows = []
    for spec in args.models:
        name, _, sizes = spec.partition(":")
        module, card = load_planner(args.store / f"{name}.pt")
        for r in map(int, sizes.split(",")):
            side = 2 * r + 1
            canvas = canvas_side(int(card["grid_size"]), multiple_of(card), side, side, "model")
            for gen in args.generators:
                arrays = draw(gen, r, args.n)
                for k in args.samples:
                    row = score_split(module, card["kind"], arrays, int(card["default_steps"]), k, canvas)
                    row.update(model=name, family=f"md-{gen}", height=side, width=side, command=command)
                    rows.append(row)
                    print(f"{name} md-{gen:20s} {side}x{side} K={k}: validity {row['validity']:.1f} "
                          f"single-path {row['single_path']:.1f} LR {row['length_ratio'] or 0:.3f}", flush=True)
                    if args.out is not None:
                        write(rows, args.out, "model", command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
