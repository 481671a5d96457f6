"""training/generalisation.py: the report's maze distributions, one definition."""
from __future__ import annotations

import numpy as np
import pytest

from genplanner.astar import astar
from training.generalisation import SPLITS, generalisation_split, label


@pytest.mark.parametrize("name", SPLITS)
def test_each_split_is_solvable_seeded_and_long_enough(name):
    a = generalisation_split(name, 16, 6)
    b = generalisation_split(name, 16, 6)
    assert all((a[k] == b[k]).all() for k in a)  # same seed, same mazes
    assert a["walls"].shape == (6, 16, 16) and (a["length"] >= 20).all()
    for i in range(6):
        s = tuple(np.argwhere(a["start"][i])[0])
        g = tuple(np.argwhere(a["goal"][i])[0])
        route = astar(a["walls"][i].astype(bool), s, g)
        assert route is not None and len(route) - 1 == a["length"][i]
    other = generalisation_split(name, 16, 6, seed=7)
    assert not (other["walls"] == a["walls"]).all()


def test_densities_differ_and_labels_name_them():
    free = {d: 1 - generalisation_split(f"density-{d}", 24, 8)["walls"].mean() for d in (0.1, 0.4)}
    assert free[0.1] > free[0.4]
    assert label("density-0.4") == "random, density 0.4" and label("corridors") == "DFS corridor mazes"


@pytest.mark.parametrize("name", ["density-0.3", "density-x", "mazes"])
def test_an_unknown_split_is_refused(name):
    with pytest.raises(ValueError, match="unknown generalisation split"):
        generalisation_split(name, 16, 2)


def test_no_mazes_is_refused():
    with pytest.raises(ValueError, match="n must be >= 1"):
        generalisation_split("corridors", 16, 0)


def test_a_corridor_size_too_small_for_the_route_length_is_refused_not_looped_on():
    # 8x8 holds a 3x3-cell maze: its longest route is 16 moves, under the report's 20
    with pytest.raises(ValueError, match="at most 16"):
        generalisation_split("corridors", 8, 1)
