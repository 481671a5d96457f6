"""Plan metrics (genplanner.metrics) on hand-drawn masks, one per clause, and
properties of A* paths on random mazes."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from genplanner.astar import astar, route_mask
from genplanner.maze import Maze
from genplanner.metrics import (count_components, evaluate_plan, neighbour_counts, path_cells,
                                summarize)
from maze_oracles import parse


def score(picture, **kw):
    maze, out = parse(picture)
    return evaluate_plan(maze, out, **kw)


def test_clean_path():
    m = score("""
        S**
        ##*
        G**
    """)
    assert m.validity and m.single_path
    assert m.branch_rate == 0.0
    assert m.path_length == 6 and m.shortest_length == 6 and m.length_ratio == 1.0
    assert m.route == [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0)]


def test_start_and_goal_adjacent_with_empty_prediction():
    # nothing predicted: P is just {start, goal}, which are always counted
    m = score("""
        ...
        SG.
    """)
    assert m.validity and m.single_path
    assert m.branch_rate == 0.0
    assert m.route == [(1, 0), (1, 1)]
    assert m.path_length == 1 and m.shortest_length == 1 and m.length_ratio == 1.0


def test_branched_path():
    m = score("""
        S***G
        ..*..
        ..*..
    """)
    # (0,2) has three neighbours in P; P has 7 cells
    assert m.branch_rate == pytest.approx(1 / 7)
    assert m.validity and not m.single_path
    assert m.length_ratio == 1.0 and m.path_length == 4


def test_only_connection_through_a_wall_is_invalid():
    m = score("""
        S*X*G
        .###.
        .....
    """)
    assert not m.validity and not m.single_path
    assert m.route is None and m.path_length is None and m.length_ratio is None
    assert m.shortest_length == 8  # around through the bottom row
    assert m.branch_rate == 0.0


def test_wall_cell_in_p_beside_a_valid_route():
    # the route S -> G avoids the wall, but P also claims a wall cell
    m = score("""
        S***G
        ##X##
    """)
    assert m.validity and m.length_ratio == 1.0
    assert not m.single_path


def test_wall_cell_as_dead_end_breaks_single_path():
    # no branch (X hangs off the goal's far side), but the wall cell is in P
    # and the endpoints are no longer {start, goal}
    m = score("""
        S**GX
    """)
    assert m.validity and m.branch_rate == 0.0
    assert not m.single_path


def test_stray_cell_is_valid_but_not_single_path():
    m = score("""
        S**G
        ....
        ..*.
    """)
    assert m.validity and m.length_ratio == 1.0
    assert m.branch_rate == 0.0
    assert not m.single_path


def test_disconnected_blob():
    m = score("""
        S**G..
        ......
        ...**.
        ...**.
    """)
    assert m.validity and not m.single_path
    assert m.branch_rate == 0.0 and m.length_ratio == 1.0


def test_start_and_goal_in_different_components():
    m = score("""
        S*..*G
    """)
    assert not m.validity and not m.single_path
    assert m.route is None and m.length_ratio is None
    assert m.shortest_length == 5


def test_detour_length_ratio():
    m = score("""
        S***
        ...*
        G***
    """)
    assert m.validity and m.single_path
    assert m.path_length == 8 and m.shortest_length == 2 and m.length_ratio == 4.0


def test_shortest_route_inside_p_is_used():
    # a ring: two routes inside P; the executable route is the short one.
    # Every cell has two neighbours: no endpoints, so not single-path.
    m = score("""
        S**
        *.*
        G**
    """)
    assert m.validity and not m.single_path and m.branch_rate == 0.0
    assert m.route == [(0, 0), (1, 0), (2, 0)] and m.length_ratio == 1.0


def test_two_by_two_block():
    m = score("""
        S*
        *G
    """)
    assert m.validity and m.branch_rate == 0.0
    assert not m.single_path  # no endpoints at all
    assert m.length_ratio == 1.0


def test_two_by_two_block_on_a_path_branches():
    m = score("""
        S**..
        .***G
    """)
    # (0,2) and (1,2) each have three neighbours in P (7 cells)
    assert m.branch_rate == pytest.approx(2 / 7)
    assert m.validity and not m.single_path
    assert m.path_length == 5 and m.length_ratio == 1.0


def test_unsolvable_maze():
    m = score("""
        S#G
    """)
    assert m.shortest_length is None
    assert not m.validity and not m.single_path and m.length_ratio is None
    m = score("""
        SXG
    """)  # predicting straight through the wall does not make it valid
    assert m.shortest_length is None and not m.validity and m.length_ratio is None
    maze, out = parse("S#G")
    assert evaluate_plan(maze, out, shortest_length=None).shortest_length is None


def test_known_shortest_length_is_used():
    maze, out = parse("""
        S***
        ...*
        G***
    """)
    assert evaluate_plan(maze, out, shortest_length=4).length_ratio == 2.0
    assert evaluate_plan(maze, out) == evaluate_plan(maze, out, shortest_length=2)


def test_threshold_is_strictly_positive():
    maze = Maze(np.zeros((1, 4), bool), (0, 0), (0, 3))
    assert evaluate_plan(maze, np.array([[-1, 0.0, 0.0, -1]])).validity is False
    assert evaluate_plan(maze, np.array([[-1, 1e-6, 0.3, -1]])).validity is True
    p = path_cells(maze, np.array([[-5, 0.0, 2.0, -5]]))
    assert p.tolist() == [[True, False, True, True]]


def test_helpers():
    p = np.array([[1, 1, 0],
                  [0, 1, 0],
                  [1, 0, 1]], bool)
    assert neighbour_counts(p).tolist() == [[1, 2, 1], [3, 1, 2], [0, 3, 0]]
    assert count_components(p) == 3
    assert count_components(np.zeros((2, 2), bool)) == 0


def test_summarize_and_rank_key():
    clean = score("S**G")
    branched = score("""
        S**G
        .*..
    """)
    invalid = score("S*.G")
    row = summarize([clean, branched, invalid, clean])
    assert row["n"] == 4
    assert row["validity"] == 75.0 and row["single_path"] == 50.0
    assert row["length_ratio"] == 1.0
    assert row["branch_rate"] == pytest.approx(100 * (1 / 5) / 4)
    assert summarize([])["validity"] is None
    ranked = sorted([invalid, branched, clean], key=lambda m: m.rank_key())
    assert ranked == [clean, branched, invalid]


@st.composite
def solvable_mazes(draw):
    h = draw(st.integers(2, 9))
    w = draw(st.integers(2, 9))
    bits = draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))
    walls = np.array(bits, bool).reshape(h, w)
    cell = st.tuples(st.integers(0, h - 1), st.integers(0, w - 1))
    start, goal = draw(cell), draw(cell)
    walls[start] = walls[goal] = False
    assume(start != goal)
    route = astar(walls, start, goal)
    assume(route is not None)
    return Maze(walls, start, goal), route


@settings(max_examples=200, deadline=None)
@given(solvable_mazes())
def test_astar_path_is_a_perfect_plan(case):
    maze, route = case
    out = np.where(route_mask(route, maze.shape), 1.0, -1.0)
    m = evaluate_plan(maze, out)
    assert m.validity and m.single_path
    assert m.branch_rate == 0.0 and m.length_ratio == 1.0
    assert m.route == route


@settings(max_examples=200, deadline=None)
@given(solvable_mazes(), st.data())
def test_stray_cell_breaks_only_single_path(case, data):
    maze, route = case
    mask = route_mask(route, maze.shape)
    far = ~mask & (neighbour_counts(mask) == 0)  # off the path and not touching it
    candidates = [tuple(int(v) for v in c) for c in np.argwhere(far)]
    assume(candidates)
    stray = data.draw(st.sampled_from(candidates))
    mask[stray] = True
    m = evaluate_plan(maze, np.where(mask, 1.0, -1.0))
    assert m.validity and m.length_ratio == 1.0 and m.branch_rate == 0.0
    assert not m.single_path
