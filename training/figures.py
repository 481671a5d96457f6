"""The paper's qualitative figures, rendered with the shared PNG codec:
Fig. 4/5 (ground truth vs CNN / DiffPlanner / FlowPlanner on 48×48 and
32×32 mazes) and Fig. 6 (the x̂_0 estimates along the sampling trajectory)."""
from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
from PIL import Image

from genplanner.codec import encode_png
from genplanner.maze import Maze

from .predict import predict

CELL_PX = 6
Loader = Callable[[Path, str], "tuple | None"]


def _tile(maze: Maze, mask: np.ndarray | None) -> Image.Image:
    return Image.open(io.BytesIO(encode_png(maze, mask, cell_px=CELL_PX))).convert("RGB")


def _grid(rows: list[list[Image.Image]], pad: int = 4) -> Image.Image:
    w = max(im.width for r in rows for im in r)
    h = max(im.height for r in rows for im in r)
    canvas = Image.new("RGB", (len(rows[0]) * (w + pad) + pad, len(rows) * (h + pad) + pad), "white")
    for i, r in enumerate(rows):
        for j, im in enumerate(r):
            canvas.paste(im, (pad + j * (w + pad), pad + i * (h + pad)))
    return canvas


def _maze(arrays, i) -> Maze:
    return Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])


def render_all(store: Path, data: dict, out: Path, load_model: Loader, n: int = 2) -> list[Path]:
    """Write fig4_48.png, fig5_32.png (columns: ground truth, CNN, Diff, Flow)
    and fig6_x0.png (rows Diff, Flow; x̂_0 at 5 points of a 50-step run).
    ``load_model(store, name)`` gives (model, card) or None: the evaluation's
    own loader, so the figures sample with the tables' guidance setting."""
    written = []
    for size, fname in ((48, "fig4_48.png"), (32, "fig5_32.png")):
        arrays = data[size]
        cols = [[_tile(_maze(arrays, i), arrays["path"][i]) for i in range(n)]]
        for kind in ("cnn", "diff", "flow"):
            loaded = load_model(store, f"{kind}-{size}")
            if loaded is None:
                continue
            outs = predict(kind, loaded[0], arrays, n=n, steps=loaded[1]["default_steps"])
            cols.append([_tile(_maze(arrays, i), outs[i] > 0) for i in range(n)])
        path = out / fname
        _grid([list(r) for r in zip(*cols)]).save(path)
        written.append(path)
    rows = []
    arrays = data[48]
    for kind in ("diff", "flow"):
        loaded = load_model(store, f"{kind}-48")
        if loaded is None:
            continue
        _, traj = predict(kind, loaded[0], arrays, n=1, steps=50, return_trajectory=True)
        picks = [0, 10, 20, 30, 49]  # x̂_0 after steps 1, 11, 21, 31, 50 (paper: t = 50, 40, 30, 20, 0)
        rows.append([_tile(_maze(arrays, 0), traj[0, k] > 0) for k in picks])
    if rows:
        path = out / "fig6_x0.png"
        _grid(rows).save(path)
        written.append(path)
    return written
