"""The maze distributions of the generalisation report, one definition for the
eval CLI and the scripts: random mazes at densities other than Table 1's 0.3,
and depth-first-search corridor mazes (``training.corridors``)."""
from __future__ import annotations

import numpy as np

from .corridors import corridor_split
from .data import DataConfig, generate_split

DENSITIES = (0.1, 0.2, 0.4)
SPLITS = tuple(f"density-{d}" for d in DENSITIES) + ("corridors",)
SEED = 1000  # the report's seed; no model was chosen on these mazes
MIN_LENGTH = 20


def generalisation_split(name: str, size: int, n: int, seed: int = SEED) -> dict[str, np.ndarray]:
    """n mazes of the named distribution (arrays as ``training.data.generate_split``)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if name not in SPLITS:
        raise ValueError(f"unknown generalisation split {name!r}; choose one of {', '.join(SPLITS)}")
    if name == "corridors":
        return corridor_split(size, n, seed=seed, min_length=MIN_LENGTH)
    dens = DENSITIES[SPLITS.index(name)]
    cfg = DataConfig(size=size, n_train=0, n_eval=n, min_length=MIN_LENGTH, density=(dens, dens), seed=seed)
    return generate_split(cfg, "eval", workers=1)


def label(name: str) -> str:
    """The row label of the report."""
    return "DFS corridor mazes" if name == "corridors" else f"random, density {name.removeprefix('density-')}"
