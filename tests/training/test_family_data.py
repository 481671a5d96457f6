"""Datasets of the maze families (training.family_data) and their use by
training.data (seeded chunks, the canvas layout of Table 1's arrays)."""
from __future__ import annotations

import numpy as np
import pytest

from genplanner.astar import astar, route_mask
from genplanner.families import FAMILIES
from training.data import DataConfig, generate, generate_split
from training.family_data import MIX, family_chunk, family_eval_split, mixture, route_floor


def test_chunk_rows_are_padded_mazes_with_their_a_star_path():
    d = family_chunk(24, 40, "mix", np.random.default_rng(0))
    assert d["walls"].shape == (40, 24, 24) and len(set(d["family"])) > 4
    for i in range(40):
        h, w = d["height"][i], d["width"][i]
        assert d["walls"][i][h:].all() and d["walls"][i][:, w:].all()  # the canvas outside is wall
        walls = d["walls"][i][:h, :w].astype(bool)
        s, g = tuple(np.argwhere(d["start"][i])[0]), tuple(np.argwhere(d["goal"][i])[0])
        route = astar(walls, s, g)
        assert np.array_equal(d["path"][i][:h, :w], route_mask(route, (h, w)))
        assert d["length"][i] == len(route) - 1 >= route_floor(h, w)


def test_one_family_alone_and_unknown_names():
    d = family_chunk(16, 10, "rooms", np.random.default_rng(1))
    assert set(d["family"]) == {FAMILIES.index("rooms")}
    with pytest.raises(ValueError, match="unknown data family"):
        family_chunk(16, 1, "spiral", np.random.default_rng(1))


def test_splits_repeat_by_seed_and_do_not_share_mazes():
    cfg = DataConfig(size=16, n_train=300, n_eval=50, min_length=5, seed=3, family="mix")
    a, b = generate_split(cfg, "train", workers=1), generate_split(cfg, "train", workers=2)
    assert all(np.array_equal(a[k], b[k]) for k in a)  # the bytes do not depend on the workers
    both = generate(cfg, workers=1)
    keys = {(w.tobytes(), s.tobytes(), g.tobytes()) for w, s, g in
            zip(both["eval"]["walls"], both["eval"]["start"], both["eval"]["goal"])}
    assert not any((w.tobytes(), s.tobytes(), g.tobytes()) in keys for w, s, g in
                   zip(both["train"]["walls"], both["train"]["start"], both["train"]["goal"]))
    table1 = generate_split(DataConfig(size=16, n_train=20, n_eval=5, min_length=5, seed=3), "train", workers=1)
    assert "family" not in table1  # Table 1's data is untouched by the families


def test_eval_split_is_fixed_and_unpadded_by_default():
    a = family_eval_split("dfs", 15, 21, 6, seed=6500)
    b = family_eval_split("dfs", 15, 21, 6, seed=6500)
    assert a["walls"].shape == (6, 15, 21) and all(np.array_equal(a[k], b[k]) for k in a)
    c = family_eval_split("dfs", 15, 21, 6, seed=6500, canvas=24)
    assert c["walls"].shape == (6, 24, 24) and np.array_equal(c["walls"][:, :15, :21], a["walls"])
    with pytest.raises(ValueError, match="does not fit"):
        family_eval_split("dfs", 15, 21, 1, seed=0, canvas=16)


def test_mixture_with_table1_keeps_a_third_of_table1_mazes():
    d = family_chunk(16, 300, "mix+table1", np.random.default_rng(4))
    t1 = d["family"] == -1  # Table 1's rows: full canvas, density 0.3, its route floor
    assert 0.22 < t1.mean() < 0.45
    assert (d["height"][t1] == 16).all() and (d["width"][t1] == 16).all()
    assert abs(d["walls"][t1].mean() - 0.3) < 0.02
    assert (d["length"][t1] >= route_floor(16, 16)).all()
    assert set(d["family"][~t1]) == set(range(len(FAMILIES)))  # and every family besides
    half = family_chunk(16, 300, "mix+2table1", np.random.default_rng(4))["family"] == -1
    assert 0.4 < half.mean() < 0.6  # mix+2table1: half of the rows Table 1's
    a, b = family_chunk(16, 30, "mix", np.random.default_rng(5)), family_chunk(16, 30, "mix", np.random.default_rng(5))
    assert all(np.array_equal(a[k], b[k]) for k in a) and (a["family"] >= 0).all()


def test_a_mixture_tag_adds_weight_per_term_and_refuses_what_it_cannot_read():
    share = lambda tag, name: mixture(tag)[name] / sum(mixture(tag).values())
    assert mixture("mix") == MIX and mixture("dfs") == {"dfs": 1.0}
    assert share("mix+table1", "table1") == pytest.approx(1 / 3) and share("mix+2table1", "table1") == pytest.approx(1 / 2)
    assert share("mix+2table1+dfs", "table1") == pytest.approx(0.4)
    assert share("mix+2table1+dfs", "dfs") == pytest.approx((2 + 9) / 45)  # MIX's own DFS weight plus the term's
    assert list(mixture("mix+2table1")) == [*MIX, "table1"]  # the order the cached datasets were drawn in
    for bad in ("mix+", "mix+2", "mix+0dfs", "mix+101dfs", "mix+mazes", "mixx", "mix+2table1+"):
        with pytest.raises(ValueError):
            mixture(bad)
    d = family_chunk(16, 200, "mix+2dfs", np.random.default_rng(3))["family"]
    assert 0.35 < (d == FAMILIES.index("dfs")).mean() < 0.6  # (2 + 18) / 38 of the rows


def test_only_random_fields_take_a_density():
    from genplanner.families import sample_maze_route
    maze, _ = sample_maze_route("random", 16, 16, np.random.default_rng(0), density=0.3)
    assert maze.walls.shape == (16, 16)
    with pytest.raises(ValueError, match="only random fields"):
        sample_maze_route("dfs", 15, 15, np.random.default_rng(0), density=0.3)
