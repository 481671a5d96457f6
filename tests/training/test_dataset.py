"""Random-maze datasets (training.data)."""
from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from genplanner.astar import astar, route_mask
from training import data as data_mod
from training.data import (TABLE1, DataConfig, dataset_paths, ensure_dataset, generate, generate_split,
                           load_npz, maze_keys, parse_density, save_npz, table1_config)

TINY = DataConfig(size=8, n_train=64, n_eval=16, min_length=3, seed=5)


def test_same_seed_gives_byte_identical_files(tmp_path):
    ensure_dataset(TINY, tmp_path / "a", workers=1)
    ensure_dataset(TINY, tmp_path / "b", workers=1)
    pa, pb = dataset_paths(tmp_path / "a", TINY), dataset_paths(tmp_path / "b", TINY)
    for split in ("train", "eval"):
        assert pa[split].read_bytes() == pb[split].read_bytes()
    # and a different seed gives different data
    other = DataConfig(**dict(asdict(TINY), seed=6))
    ensure_dataset(other, tmp_path / "c", workers=1)
    assert dataset_paths(tmp_path / "c", other)["eval"].read_bytes() != pa["eval"].read_bytes()


def test_saved_file_roundtrip_and_config(tmp_path):
    data = ensure_dataset(TINY, tmp_path, workers=1)
    for split, path in dataset_paths(tmp_path, TINY).items():
        arrays, cfg = load_npz(path)
        assert cfg == TINY
        assert set(arrays) == {"walls", "start", "goal", "path", "length"}
        for k in ("walls", "start", "goal", "path"):
            assert arrays[k].dtype == np.uint8 and arrays[k].shape[1:] == (8, 8)
            assert np.array_equal(arrays[k], data[split][k])
        with np.load(path) as z:
            assert json.loads(z["config"].tobytes().decode()) == json.loads(json.dumps(asdict(TINY)))
    # a second call loads instead of regenerating: the file is untouched
    p = dataset_paths(tmp_path, TINY)["train"]
    mtime = p.stat().st_mtime_ns
    again = ensure_dataset(TINY, tmp_path, workers=1)
    assert p.stat().st_mtime_ns == mtime
    assert np.array_equal(again["train"]["path"], data["train"]["path"])


def test_worker_count_does_not_change_the_data(monkeypatch):
    monkeypatch.setattr(data_mod, "CHUNK", 16)  # several chunks even for a tiny split
    cfg = DataConfig(size=8, n_train=56, n_eval=8, min_length=2, seed=1)
    one = generate_split(cfg, "train", workers=1)
    two = generate_split(cfg, "train", workers=2)
    three = generate_split(cfg, "train", workers=3)
    assert len(one["walls"]) == 56
    for k in one:
        assert np.array_equal(one[k], two[k]) and np.array_equal(one[k], three[k])


def test_paths_are_astar_shortest_paths():
    cfg = DataConfig(size=8, n_train=40, n_eval=10, min_length=6, density=(0.1, 0.4), seed=2)
    data = generate(cfg, workers=1)
    for split in ("train", "eval"):
        d = data[split]
        for i in range(len(d["walls"])):
            walls = d["walls"][i].astype(bool)
            (start,), (goal,) = map(lambda m: [tuple(int(v) for v in c) for c in np.argwhere(m)],
                                    (d["start"][i], d["goal"][i]))
            assert start != goal and not walls[start] and not walls[goal]
            path = d["path"][i].astype(bool)
            route = astar(walls, start, goal)
            assert np.array_equal(path, route_mask(route, walls.shape))
            assert path[start] and path[goal]
            assert not (path & walls).any()
            assert d["length"][i] == len(route) - 1 == path.sum() - 1
            assert d["length"][i] >= cfg.min_length


def test_min_length_one_allows_adjacent_cells():
    d = generate_split(DataConfig(size=8, n_train=30, n_eval=5, min_length=1, seed=0), "eval")
    assert len(d["length"]) == 5 and (d["length"] >= 1).all()


def test_train_and_eval_share_no_maze():
    data = generate(TINY, workers=1)
    assert not set(maze_keys(data["train"])) & set(maze_keys(data["eval"]))
    assert len(data["eval"]["walls"]) == TINY.n_eval


def test_overlapping_train_mazes_are_dropped():
    # a 3x3 grid without walls has only 9*8 start/goal pairs, so most train
    # mazes also occur in eval and must be removed
    cfg = DataConfig(size=3, n_train=60, n_eval=30, min_length=1, density=(0.0, 0.0), seed=0)
    ev = generate_split(cfg, "eval", workers=1)
    tr = generate_split(cfg, "train", workers=1)
    eval_keys = set(maze_keys(ev))
    expected = sum(k not in eval_keys for k in maze_keys(tr))
    assert expected < 60  # the case really exercises the de-duplication
    data = generate(cfg, workers=1)
    assert len(data["train"]["walls"]) == expected
    assert not set(maze_keys(data["train"])) & eval_keys


def test_density_range_is_sampled_per_maze():
    fixed = generate_split(DataConfig(size=16, n_train=40, n_eval=40, min_length=1,
                                      density=(0.0, 0.0), seed=0), "eval")
    assert fixed["walls"].sum() == 0
    ranged = generate_split(DataConfig(size=16, n_train=40, n_eval=40, min_length=1,
                                       density=(0.0, 0.5), seed=0), "eval")
    frac = ranged["walls"].reshape(40, -1).mean(1)
    assert frac.max() - frac.min() > 0.15  # each maze drew its own density


@pytest.mark.parametrize("text,expected", [("0.3", (0.3, 0.3)), ("0.2:0.4", (0.2, 0.4)),
                                           ("0", (0.0, 0.0)), ("0.1:0.1", (0.1, 0.1))])
def test_parse_density(text, expected):
    assert parse_density(text) == expected


@pytest.mark.parametrize("text", ["0.4:0.2", "1.0", "-0.1", "0.1:1", "0.1:0.2:0.3", "abc", "", "0.2:"])
def test_parse_density_errors(text):
    with pytest.raises(ValueError):
        parse_density(text)


def test_table1_and_config_roundtrip():
    assert {s: (c["n_train"], c["n_eval"], c["min_length"]) for s, c in TABLE1.items()} == {
        48: (20_000, 1_000, 20), 32: (20_000, 1_000, 10), 16: (10_000, 500, 5), 8: (5_000, 250, 1)}
    cfg = table1_config(16, seed=3, density=(0.2, 0.4))
    assert cfg == DataConfig(size=16, n_train=10_000, n_eval=500, min_length=5, density=(0.2, 0.4), seed=3)
    assert DataConfig.from_dict(json.loads(json.dumps(asdict(cfg)))) == cfg
    with pytest.raises(ValueError, match="12"):
        table1_config(12)


def test_save_npz_is_deterministic(tmp_path):
    arrays = {"walls": np.eye(4, dtype=np.uint8), "length": np.arange(3, dtype=np.int32)}
    save_npz(tmp_path / "a.npz", arrays, TINY)
    save_npz(tmp_path / "b.npz", arrays, TINY)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back, cfg = load_npz(tmp_path / "a.npz")
    assert cfg == TINY and np.array_equal(back["walls"], arrays["walls"])


def test_more_train_mazes_than_table1_extend_its_split_and_share_its_eval(tmp_path, monkeypatch):
    monkeypatch.setitem(TABLE1, 8, dict(n_train=40, n_eval=12, min_length=1))  # a tiny "Table 1"
    base, more = table1_config(8), table1_config(8, n_train=100)
    assert more == DataConfig(size=8, n_train=100, n_eval=12, min_length=1)
    assert not data_mod.beyond_table1(base) and data_mod.beyond_table1(more)
    pb, pm = dataset_paths(tmp_path, base), dataset_paths(tmp_path, more)
    assert pm["eval"] == pb["eval"] and pm["train"] != pb["train"]
    d_base = ensure_dataset(base, tmp_path, workers=1)
    eval_bytes = pb["eval"].read_bytes()
    d_more = ensure_dataset(more, tmp_path, workers=1)
    # the eval split is Table 1's, byte for byte, whichever train size asked for it
    assert pb["eval"].read_bytes() == eval_bytes and load_npz(pm["eval"])[1] == base
    assert load_npz(pm["train"])[1] == more
    for k in ("walls", "start", "goal", "path"):
        assert np.array_equal(d_more["eval"][k], d_base["eval"][k])
        # the larger train split starts with the Table-1 one (each chunk has its own seed)
        n = len(d_base["train"][k])
        assert np.array_equal(d_more["train"][k][:n], d_base["train"][k])
    assert len(d_more["train"]["walls"]) > len(d_base["train"]["walls"])
    # both stay cached: asking for the Table-1 data again regenerates nothing
    mtime = pb["train"].stat().st_mtime_ns
    ensure_dataset(base, tmp_path, workers=1)
    assert pb["train"].stat().st_mtime_ns == mtime
    with pytest.raises(ValueError, match="n_train"):
        table1_config(8, n_train=0)


def test_results_tables_flag_a_model_trained_beyond_table1():
    from training.evaluate import train_data_note
    card = lambda cfg: {"config": {"data": json.loads(json.dumps(asdict(cfg)))}}  # noqa: E731  (as a card stores it)
    assert train_data_note(card(table1_config(16))) == ""
    assert train_data_note(card(table1_config(16, n_train=40_000))) == " (40,000 train mazes, Table 1: 10,000)"
    augmented = lambda cfg: dict(card(cfg), config=dict(card(cfg)["config"], train={"augment": True}))  # noqa: E731
    assert train_data_note(augmented(table1_config(16))) == " (dihedral augmentation)"
    assert (train_data_note(augmented(table1_config(8, n_train=9_000)))
            == " (9,000 train mazes, Table 1: 5,000; dihedral augmentation)")
    relabelled = dict(card(table1_config(48)), config=dict(card(table1_config(48))["config"],
                                                            train={"augment": True, "relabel": True}))
    assert train_data_note(relabelled) == " (dihedral augmentation, relabelled by A*)"
    trained = lambda **train: dict(card(table1_config(16)), config=dict(card(table1_config(16))["config"],  # noqa: E731
                                                                     train=train))
    assert train_data_note(trained(t1_fraction=0.5)) == " (50% of rows at t=1)"
    assert train_data_note(trained(t1_fraction=0.25, length_power=1.0)) == " (25% of rows at t=1; mazes drawn ∝ path length^1)"
    assert train_data_note(trained(t1_fraction=0.0)) == ""
