"""Random-maze datasets (paper §5.1, Table 1).

Each cell is a wall with probability ``density`` (a number, or a range
``lo:hi`` sampled uniformly per maze); start and goal are drawn uniformly from
the free cells; the shared A* gives the shortest path; mazes with no path, or a
path shorter than the size's minimum (in moves), are discarded.

Reproducible: a split is generated in fixed chunks of CHUNK mazes, chunk k
seeded by ``SeedSequence([seed, split_id, k])``, so the bytes do not depend on
the number of worker processes.  Train mazes that also occur in the eval split
are dropped, so the splits never share a maze.  Files are written with a fixed
zip timestamp, so the same seed gives byte-identical ``.npz`` files.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from genplanner.astar import astar, route_mask

CHUNK = 250
SPLIT_IDS = {"train": 0, "eval": 1}


@dataclass(frozen=True)
class DataConfig:
    size: int
    n_train: int
    n_eval: int
    min_length: int
    density: tuple[float, float] = (0.3, 0.3)  # (lo, hi); lo == hi is a fixed density
    seed: int = 0
    family: str = ""  # "": Table 1's random fields; else training.family_data's mixture or one family

    @staticmethod
    def from_dict(d: dict) -> "DataConfig":
        d = dict(d)
        d["density"] = tuple(d["density"])
        return DataConfig(**d)


# Table 1 of the paper, exactly.
TABLE1 = {
    48: dict(n_train=20_000, n_eval=1_000, min_length=20),
    32: dict(n_train=20_000, n_eval=1_000, min_length=10),
    16: dict(n_train=10_000, n_eval=500, min_length=5),
    8: dict(n_train=5_000, n_eval=250, min_length=1),
}


def table1_config(size: int, seed: int = 0, density: tuple[float, float] = (0.3, 0.3),
                  n_train: int | None = None) -> DataConfig:
    """Table 1's dataset for a size; ``n_train`` asks for more (or fewer) train
    mazes than Table 1 has.  The eval split never changes, and because every
    chunk of 250 mazes has its own seed, a larger train split starts with the
    Table-1 one."""
    if size not in TABLE1:
        raise ValueError(f"no Table-1 dataset for size {size}; choose one of {sorted(TABLE1)}")
    kw = dict(TABLE1[size])
    if n_train is not None:
        if n_train < 1:
            raise ValueError(f"n_train must be >= 1, got {n_train}")
        kw["n_train"] = n_train
    return DataConfig(size=size, seed=seed, density=density, **kw)


def beyond_table1(cfg: DataConfig) -> bool:
    """True when a dataset's train split is not Table 1's (a results table says so)."""
    return cfg.size not in TABLE1 or cfg.n_train != TABLE1[cfg.size]["n_train"] or bool(cfg.family)


def parse_density(text: str) -> tuple[float, float]:
    """'0.3' -> (0.3, 0.3); '0.2:0.4' -> (0.2, 0.4)."""
    parts = [float(p) for p in text.split(":")]
    lo, hi = (parts[0], parts[0]) if len(parts) == 1 else (parts[0], parts[1])
    if len(parts) > 2 or not (0.0 <= lo <= hi < 1.0):
        raise ValueError(f"density must be p or lo:hi with 0 <= lo <= hi < 1, got {text!r}")
    return lo, hi


def _chunk(args) -> dict[str, np.ndarray]:
    size, n, min_length, density, seed, split_id, k, family = args
    if family:  # the families' mazes (their own densities and route floors)
        from .family_data import family_chunk
        return family_chunk(size, n, family, np.random.default_rng(np.random.SeedSequence([seed, split_id, k, 65])))
    rng = np.random.default_rng(np.random.SeedSequence([seed, split_id, k]))
    out = {name: np.zeros((n, size, size), np.uint8) for name in ("walls", "start", "goal", "path")}
    lengths = np.zeros(n, np.int32)
    got = 0
    while got < n:
        p = rng.uniform(*density) if density[1] > density[0] else density[0]
        walls = rng.random((size, size)) < p
        free = np.flatnonzero(~walls)
        if len(free) < 2:
            continue
        s, g = rng.choice(free, size=2, replace=False)
        start, goal = divmod(int(s), size), divmod(int(g), size)
        route = astar(walls, start, goal)
        if route is None or len(route) - 1 < min_length:
            continue
        out["walls"][got] = walls
        out["start"][got][start] = 1
        out["goal"][got][goal] = 1
        out["path"][got] = route_mask(route, walls.shape)
        lengths[got] = len(route) - 1
        got += 1
    out["length"] = lengths
    return out


def generate_split(cfg: DataConfig, split: str, workers: int | None = None) -> dict[str, np.ndarray]:
    """Generate one split as uint8 arrays walls/start/goal/path (N, H, W) + length (N,)."""
    n = cfg.n_train if split == "train" else cfg.n_eval
    jobs = [(cfg.size, min(CHUNK, n - i), cfg.min_length, cfg.density, cfg.seed, SPLIT_IDS[split], k, cfg.family)
            for k, i in enumerate(range(0, n, CHUNK))]
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            parts = list(pool.map(_chunk, jobs))
    else:
        parts = [_chunk(j) for j in jobs]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def maze_keys(data: dict[str, np.ndarray]) -> list[bytes]:
    """One hash per maze (walls + start + goal) for split-overlap checks."""
    return [hashlib.sha1(data["walls"][i].tobytes() + data["start"][i].tobytes()
                         + data["goal"][i].tobytes()).digest() for i in range(len(data["walls"]))]


def generate(cfg: DataConfig, workers: int | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Both splits; train mazes that occur in eval are removed."""
    ev = generate_split(cfg, "eval", workers)
    tr = generate_split(cfg, "train", workers)
    eval_keys = set(maze_keys(ev))
    keep = np.array([k not in eval_keys for k in maze_keys(tr)])
    tr = {k: v[keep] for k, v in tr.items()}
    return {"train": tr, "eval": ev}


def write_npz(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Compressed .npz of arrays plus a JSON ``config`` member, with a fixed
    timestamp (byte-identical for equal data), written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(arrays, config=np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8))
    tmp = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())
    tmp.replace(path)


def read_npz(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, the JSON ``config`` member) of a file from :func:`write_npz`."""
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"{path}: not an .npz file")
        with z:
            if "config" not in z.files:
                raise ValueError(f"{path}: no config member (not written by training.data.write_npz)")
            arrays = {k: z[k] for k in z.files if k != "config"}
            meta = json.loads(z["config"].tobytes().decode())
    except (zipfile.BadZipFile, EOFError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: unreadable ({e})") from e
    return arrays, meta


def save_npz(path: Path, arrays: dict[str, np.ndarray], cfg: DataConfig) -> None:
    write_npz(path, arrays, asdict(cfg))


def load_npz(path: Path) -> tuple[dict[str, np.ndarray], DataConfig]:
    arrays, meta = read_npz(path)
    return arrays, DataConfig.from_dict(meta)


def dataset_paths(data_dir: Path, cfg: DataConfig) -> dict[str, Path]:
    tag = f"maze{cfg.size}_seed{cfg.seed}_d{cfg.density[0]:g}-{cfg.density[1]:g}"
    if cfg.family:
        tag = f"maze{cfg.size}_seed{cfg.seed}_{cfg.family}"
    # a train split of another size than Table 1's gets its own file; the eval split is shared
    train_tag = tag + ("" if not beyond_table1(cfg) else f"_n{cfg.n_train}")
    return {"train": Path(data_dir) / f"{train_tag}_train.npz", "eval": Path(data_dir) / f"{tag}_eval.npz"}


def ensure_dataset(cfg: DataConfig, data_dir: Path, workers: int | None = None):
    """Load the splits from data_dir, generating and saving them first if absent
    (or if the stored config differs)."""
    paths = dataset_paths(data_dir, cfg)
    stored = {s: _stored_config(cfg, s) for s in paths}
    if all(p.exists() for p in paths.values()):
        loaded = {s: load_npz(p) for s, p in paths.items()}
        if all(c == stored[s] for s, (_, c) in loaded.items()):
            return {s: a for s, (a, _) in loaded.items()}
    data = generate(cfg, workers)
    for split, p in paths.items():
        save_npz(p, data[split], stored[split])
    return data


def _stored_config(cfg: DataConfig, split: str) -> DataConfig:
    """The config saved with a split: the eval split does not depend on n_train,
    so it is saved (and its file is byte-identical) whatever train size asked for it."""
    if split == "eval" and cfg.size in TABLE1 and not cfg.family:
        t1 = table1_config(cfg.size, cfg.seed, cfg.density)
        if replace(cfg, n_train=t1.n_train) == t1:
            return t1
    return cfg
