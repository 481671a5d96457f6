"""Weighted A* (genplanner.astar, ``cost``) and belief_costs: the tie-break
among shortest routes that training.onpolicy's targets rest on."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genplanner.astar import astar, belief_costs, route_mask
from maze_oracles import bfs_length
from test_astar import grids


def brute_cheapest(blocked, start, goal, cost):
    """Least total entry cost over all simple routes (tiny grids only), by Dijkstra."""
    import heapq
    h, w = blocked.shape
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > best[(r, c)]:
            continue
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and not blocked[nr, nc]:
                nd = d + cost[nr, nc]
                if nd < best.get((nr, nc), np.inf):
                    best[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return None


@st.composite
def weighted_grids(draw, max_side=6):
    blocked, start, goal = draw(grids(max_side))
    h, w = blocked.shape
    costs = draw(st.lists(st.floats(1.0, 5.0), min_size=h * w, max_size=h * w))
    return blocked, start, goal, np.array(costs).reshape(h, w)


@settings(max_examples=300, deadline=None)
@given(weighted_grids())
def test_weighted_astar_finds_the_cheapest_route(case):
    blocked, start, goal, cost = case
    if blocked[start] or blocked[goal]:
        assert astar(blocked, start, goal, cost) is None
        return
    route = astar(blocked, start, goal, cost)
    expected = brute_cheapest(blocked, start, goal, cost)
    if expected is None:
        assert route is None
        return
    assert route is not None and route[0] == start and route[-1] == goal
    for (r0, c0), (r1, c1) in zip(route, route[1:]):
        assert abs(r0 - r1) + abs(c0 - c1) == 1 and not blocked[r1, c1]
    assert sum(cost[r, c] for r, c in route[1:]) == pytest.approx(expected)


def test_unit_costs_give_the_unweighted_route():
    rng = np.random.default_rng(3)
    for _ in range(50):
        blocked = rng.random((9, 9)) < 0.3
        blocked[0, 0] = blocked[8, 8] = False
        assert astar(blocked, (0, 0), (8, 8), np.ones((9, 9))) == astar(blocked, (0, 0), (8, 8))


@settings(max_examples=200, deadline=None)
@given(weighted_grids(), st.data())
def test_belief_costs_keep_routes_shortest(case, data):
    blocked, start, goal, _ = case
    h, w = blocked.shape
    belief = np.array(data.draw(st.lists(st.floats(-3, 3), min_size=h * w, max_size=h * w))).reshape(h, w)
    route = astar(blocked, start, goal, belief_costs(belief))
    moves = bfs_length(blocked, start, goal)
    assert (route is None) == (moves is None)
    if route is not None:
        assert len(route) - 1 == moves


def test_belief_picks_the_favoured_one_of_two_shortest_routes():
    # an open 3x3 room: many shortest routes from corner to corner
    blocked = np.zeros((3, 3), bool)
    default = astar(blocked, (0, 0), (2, 2))
    for wanted in ([(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)], [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)],
                   [(0, 0), (1, 0), (1, 1), (1, 2), (2, 2)]):
        belief = np.where(route_mask(wanted, (3, 3)), 1.0, -1.0)
        assert astar(blocked, (0, 0), (2, 2), belief_costs(belief)) == wanted
    # a belief that favours nothing leaves A*'s own tie-break
    assert astar(blocked, (0, 0), (2, 2), belief_costs(-np.ones((3, 3)))) == default


def test_belief_never_buys_a_longer_route():
    # the shortest route is straight along row 0; a belief on a long detour must not win
    blocked = np.zeros((3, 5), bool)
    detour = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4), (1, 4), (0, 4)]
    belief = np.where(route_mask(detour, (3, 5)), 1.0, -1.0)
    route = astar(blocked, (0, 0), (0, 4), belief_costs(belief))
    assert len(route) - 1 == 4


@pytest.mark.parametrize("bad", [np.zeros((2, 2)), np.full((2, 2), np.nan), np.full((2, 2), np.inf), np.ones((3, 2))])
def test_bad_costs_are_refused(bad):
    with pytest.raises(ValueError):
        astar(np.zeros((2, 2), bool), (0, 0), (1, 1), bad)


def test_belief_costs_shape_and_range():
    with pytest.raises(ValueError):
        belief_costs(np.zeros(4))
    b = np.random.default_rng(0).uniform(-1, 1, (5, 7))
    assert np.array_equal(belief_costs(b), 1.0 + (1.0 - (b + 1) / 2) / (b.size + 1))
    c = belief_costs(np.array([[1.0, -1.0], [np.nan, 0.0]]))
    assert c[0, 0] == 1.0 and c[0, 1] == pytest.approx(1 + 1 / 5) and c[1, 0] == c[0, 1]
    assert (c >= 1).all() and (c - 1).sum() < 1
