"""Verified early stop (genplanner.early_stop): the wave sizes, and the waves on
hand-drawn candidates whose verdicts are known."""
from __future__ import annotations

import numpy as np
import pytest

from genplanner.codec import parse_grid
from genplanner.early_stop import plan_in_waves, verified, wave_sizes
from genplanner.metrics import evaluate_plan
from genplanner.verifier import best_of

MAZE = parse_grid(["S...", ".##.", "...G"])
# candidates as raw outputs (> 0: path cell); verdicts known by eye
TOP = np.array([[1, 1, 1, 1], [-1, -1, -1, 1], [-1, -1, -1, 1]], float)  # S along the top, down to G: verified
BOTTOM = np.array([[1, -1, -1, -1], [1, -1, -1, -1], [1, 1, 1, 1]], float)  # the other route: verified
BOTH = np.maximum(TOP, BOTTOM)  # valid, but a loop: not single-path
NONE = -np.ones((3, 4))  # not valid


@pytest.mark.parametrize("k, sizes", [(1, [1]), (2, [1, 1]), (3, [1, 1, 1]), (5, [1, 1, 2, 1]),
                                      (8, [1, 1, 2, 4]), (16, [1, 1, 2, 4, 8])])
def test_each_wave_doubles_what_was_drawn(k, sizes):
    assert wave_sizes(k) == sizes and sum(sizes) == k


@pytest.mark.parametrize("k", [0, -1, 2.0, True])
def test_wave_sizes_refuse_a_bad_count(k):
    with pytest.raises(ValueError, match="samples"):
        wave_sizes(k)


def test_the_verdicts_of_the_drawn_candidates():
    assert [verified(evaluate_plan(MAZE, c)) for c in (TOP, BOTTOM, BOTH, NONE)] == [True, True, False, False]


def drawer(candidates):
    calls = []

    def draw(i0, i1):
        calls.append((i0, i1))
        return np.stack(candidates[i0:i1])

    return draw, calls


def test_a_verified_first_candidate_stops_at_once():
    draw, calls = drawer([TOP, NONE, NONE, NONE])
    r = plan_in_waves(MAZE, 4, draw)
    assert calls == [(0, 1)] and (r.best, r.drawn, r.waves, r.valid) == (0, 1, 1, 1) and r.metrics.single_path


def test_waves_go_on_until_one_verifies_and_keep_the_best_drawn():
    draw, calls = drawer([BOTH, NONE, NONE, BOTTOM, TOP, TOP, TOP, TOP])
    r = plan_in_waves(MAZE, 8, draw)
    assert calls == [(0, 1), (1, 2), (2, 4)]  # the third wave (candidates 2, 3) holds a verified one
    assert (r.best, r.drawn, r.waves, r.valid) == (3, 4, 3, 2)


def test_without_a_verified_candidate_it_is_best_of_k():
    cands = [NONE, BOTH, NONE, NONE, BOTH]
    draw, calls = drawer(cands)
    r = plan_in_waves(MAZE, 5, draw)
    best, metrics, n_valid = best_of(MAZE, np.stack(cands))
    assert calls == [(0, 1), (1, 2), (2, 4), (4, 5)]
    assert (r.best, r.metrics, r.valid, r.drawn) == (best, metrics, n_valid, 5)
