"""GET /mazes/families and /mazes/random through HTTP: seeded mazes of every
family in the walls form POST /plan reads, and typed 422s naming the parameter."""
from __future__ import annotations

import numpy as np
import pytest
from svc_helpers import running

from genplanner import codec, families
from genplanner.astar import astar

pytestmark = pytest.mark.anyio


async def test_families_are_the_generators_names(store):
    async with running(store) as (app, client):
        r = await client.get("/mazes/families")
    assert r.status_code == 200 and r.json() == {"families": list(families.FAMILIES)}


async def test_a_random_maze_of_each_family_is_its_seeds_maze_and_plans(store):
    async with running(store) as (app, client):
        for family in families.FAMILIES:
            params = dict(family=family, height=9, width=13, seed=4)
            r = await client.get("/mazes/random", params=params)
            assert r.status_code == 200, r.text
            body = r.json()
            assert body["family"] == family and body["seed"] == 4
            maze = codec.parse_walls(body["maze"])
            want = families.sample_maze(family, 9, 13, np.random.default_rng(4))
            assert np.array_equal(maze.walls, want.walls) and (maze.start, maze.goal) == (want.start, want.goal)
            assert astar(maze.walls, maze.start, maze.goal) is not None
            assert (await client.get("/mazes/random", params=params)).json() == body  # same seed, same maze
            plan = await client.post("/plan", json={"maze": body["maze"], "seed": 1})
            assert plan.status_code == 200 and plan.json()["model"] == "flow-16"
        drawn = [(await client.get("/mazes/random", params=dict(family="dfs", height=9, width=9))).json()
                 for _ in range(2)]
    assert drawn[0]["seed"] != drawn[1]["seed"]  # drawn and reported when not given


@pytest.mark.parametrize("params, field, words", [
    (dict(family="spiral", height=9, width=9), "family", "dfs"),
    (dict(family="dfs", height=129, width=9), "height", "at most 128"),
    (dict(family="dfs", height=9, width=999), "width", "got 999"),
    (dict(family="dfs", height=9, width=2), "width", "at least 3"),
    (dict(family="dfs", height=0, width=9), "height", "greater than or equal to 1"),
    (dict(family="dfs", height=9, width=9, seed=-1), "seed", "greater than or equal to 0"),
    (dict(family="dfs", width=9), "height", "required"),
])
async def test_bad_parameters_are_422_naming_the_parameter(store, params, field, words):
    async with running(store) as (app, client):
        r = await client.get("/mazes/random", params=params)
    error = r.json()["error"]
    assert r.status_code == 422 and error["field"] == field and words in error["message"], error
