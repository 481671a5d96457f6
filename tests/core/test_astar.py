"""A* (genplanner.astar) against brute-force BFS on small grids."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genplanner.astar import astar, route_mask
from maze_oracles import bfs_length


def assert_valid_route(route, blocked, start, goal):
    assert route[0] == tuple(start) and route[-1] == tuple(goal)
    h, w = blocked.shape
    for r, c in route:
        assert 0 <= r < h and 0 <= c < w
        assert not blocked[r, c], f"route enters blocked cell {(r, c)}"
    for (r0, c0), (r1, c1) in zip(route, route[1:]):
        assert abs(r0 - r1) + abs(c0 - c1) == 1, f"non-4-neighbour step {(r0, c0)} -> {(r1, c1)}"
    assert len(set(route)) == len(route), "route revisits a cell"


@st.composite
def grids(draw, max_side=7):
    h = draw(st.integers(1, max_side))
    w = draw(st.integers(1, max_side))
    bits = draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))
    blocked = np.array(bits, dtype=bool).reshape(h, w)
    cell = st.tuples(st.integers(0, h - 1), st.integers(0, w - 1))
    return blocked, draw(cell), draw(cell)


@settings(max_examples=400, deadline=None)
@given(grids())
def test_astar_matches_bfs(case):
    blocked, start, goal = case
    route = astar(blocked, start, goal)
    expected = bfs_length(blocked, start, goal)
    if expected is None:
        assert route is None
    else:
        assert route is not None
        assert len(route) - 1 == expected
        assert_valid_route(route, blocked, start, goal)


@settings(max_examples=100, deadline=None)
@given(grids())
def test_astar_is_deterministic(case):
    blocked, start, goal = case
    assert astar(blocked, start, goal) == astar(blocked.copy(), start, goal)


def test_many_random_grids_with_density():
    # wall densities near the percolation threshold give the hard cases
    rng = np.random.default_rng(123)
    for _ in range(300):
        h, w = rng.integers(2, 11, size=2)
        blocked = rng.random((h, w)) < rng.uniform(0.0, 0.6)
        start = tuple(int(v) for v in rng.integers(0, (h, w)))
        goal = tuple(int(v) for v in rng.integers(0, (h, w)))
        route = astar(blocked, start, goal)
        expected = bfs_length(blocked, start, goal)
        assert (route is None) == (expected is None)
        if route is not None:
            assert len(route) - 1 == expected
            assert_valid_route(route, blocked, start, goal)


def test_open_corridor():
    blocked = np.zeros((1, 6), bool)
    assert astar(blocked, (0, 0), (0, 5)) == [(0, c) for c in range(6)]
    assert astar(blocked, (0, 5), (0, 0)) == [(0, c) for c in range(5, -1, -1)]


def test_documented_tie_break_down_before_right():
    # from (0,0) to (1,1) both routes are shortest; down is pushed before right,
    # and the goal (h = 0) is popped before the equal-f right neighbour
    assert astar(np.zeros((2, 2), bool), (0, 0), (1, 1)) == [(0, 0), (1, 0), (1, 1)]


def test_detour_around_wall():
    blocked = np.array([[0, 1, 0],
                        [0, 1, 0],
                        [0, 0, 0]], bool)
    assert astar(blocked, (0, 0), (0, 2)) == [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2)]


def test_unreachable_is_none():
    blocked = np.array([[0, 1, 0],
                        [1, 1, 0],
                        [0, 0, 0]], bool)
    assert astar(blocked, (0, 0), (2, 2)) is None


@pytest.mark.parametrize("start,goal", [((0, 0), (0, 2)), ((0, 2), (0, 0))])
def test_blocked_endpoint_is_none(start, goal):
    blocked = np.array([[1, 0, 0]], bool)
    assert astar(blocked, start, goal) is None


def test_start_equals_goal_is_zero_moves():
    assert astar(np.zeros((3, 3), bool), (1, 1), (1, 1)) == [(1, 1)]


def test_route_mask():
    mask = route_mask([(0, 0), (0, 1), (1, 1)], (2, 3))
    assert mask.dtype == bool
    assert mask.tolist() == [[True, True, False], [False, True, False]]
    assert not route_mask([], (2, 2)).any()
