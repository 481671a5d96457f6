"""Fuzzing POST /plan (and the GET routes) from the app's own OpenAPI schema.

1. Schemathesis against the ASGI app (lifespan run, tiny models): requests
   generated from /openapi.json, valid and invalid ones, every content type
   of /plan.  Checks: no 5xx, status codes and content types that the schema
   documents, JSON answers that match the response schema, invalid data
   rejected.  Not checked: "schema-valid data accepted" -- the schema cannot
   say that a grid needs exactly one 'S' (or that ``grid`` and ``walls`` exclude
   each other), so most schema-valid mazes are rightly refused with 422.
   Bounded for CI: ``GENPLANNER_FUZZ_EXAMPLES`` (default 100) examples per
   operation, a few hundred requests to /plan; set it to 2000 for a long run.

2. Mostly-valid requests (hypothesis): random mazes in every input form (grid
   rows, grid string, walls matrix, PNG, multipart), with option values drawn
   around the bounds the OpenAPI schema publishes, sent to oracle models whose
   answer is known (P = every free cell).  The expected status is worked out
   independently; every 200 must match the response schema, keep the input's
   shape and form, and be valid exactly when BFS finds a path, with
   ``path`` = the A* route and ``shortest_length`` = the BFS length.
"""
from __future__ import annotations

import os
from contextlib import asynccontextmanager
from functools import partial

import httpx
import numpy as np
import pytest
from anyio.from_thread import start_blocking_portal
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from maze_oracles import bfs_length
from svc_helpers import metric
from svc_helpers import settings as svc_settings

from genplanner import codec
from genplanner.astar import astar
from genplanner.maze import Maze
from service import create_app

schemathesis = pytest.importorskip("schemathesis")
from schemathesis import checks as st_checks  # noqa: E402

EXAMPLES = int(os.environ.get("GENPLANNER_FUZZ_EXAMPLES", "100"))
SUPPRESS = list(HealthCheck)


# --- 1. Schemathesis ------------------------------------------------------------------

@pytest.fixture
def api_schema(tiny_store):
    app = create_app(svc_settings(tiny_store))
    return schemathesis.openapi.from_asgi("/openapi.json", app)


schema = schemathesis.pytest.from_fixture("api_schema")
CHECKS = [st_checks.not_a_server_error, st_checks.status_code_conformance, st_checks.content_type_conformance,
          st_checks.response_schema_conformance, st_checks.response_headers_conformance,
          st_checks.negative_data_rejection]


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=SUPPRESS, derandomize=True)
def test_schemathesis_no_5xx_and_answers_match_the_schema(case):
    response = case.call()
    assert response.status_code < 500, case.as_curl_command()
    case.validate_response(response, checks=CHECKS)


# --- 2. mostly-valid requests with a known answer ---------------------------------------

@asynccontextmanager
async def _client(app):
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)  # a bug shows as a 500
        async with httpx.AsyncClient(transport=transport, base_url="http://planner", timeout=30) as client:
            yield client


def _resolve(node, components):
    """The response schema with its $refs substituted in."""
    if isinstance(node, dict):
        if "$ref" in node:
            return _resolve(components[node["$ref"].rsplit("/", 1)[-1]], components)
        return {k: _resolve(v, components) for k, v in node.items()}
    if isinstance(node, list):
        return [_resolve(v, components) for v in node]
    return node


def _validator(spec):
    try:
        import jsonschema_rs  # installed with schemathesis
    except ImportError:  # pragma: no cover
        return None
    components = spec["components"]["schemas"]
    ok = spec["paths"]["/plan"]["post"]["responses"]["200"]["content"]["application/json"]["schema"]
    return jsonschema_rs.validator_for(_resolve(ok, components))


@st.composite
def plan_requests(draw, bounds: dict):
    """(request kwargs, maze or None, expected status, expected error field, options)."""
    side = st.integers(9, 18) if draw(st.sampled_from([False] * 3 + [True])) else st.integers(2, 8)
    h, w = draw(st.integers(1, 8) | side), draw(side)  # beyond 8 only cnn is too small; beyond 16 all are
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    walls = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.25, 0.45]))
    flaw = draw(st.sampled_from([None] * 20 + ["no_goal", "two_starts", "same_cell", "ragged", "bad_char",
                                             "start_on_wall", "outside"]))
    start = (int(rng.integers(h)), int(rng.integers(w)))
    others = [(r, c) for r in range(h) for c in range(w) if (r, c) != start]
    goal = start if flaw == "same_cell" else others[int(rng.integers(len(others)))]
    cells = [start, goal]
    for c in cells:
        walls[c] = False
    form = draw(st.sampled_from(["grid", "grid_str", "walls", "png", "multipart"]))
    if flaw in ("start_on_wall", "outside", "same_cell"):
        form = "walls"  # only the walls form can say these
    if flaw in ("ragged", "bad_char", "no_goal", "two_starts"):
        form = draw(st.sampled_from(["grid", "grid_str"]))

    opts = {}
    kind = draw(st.sampled_from(["flow"] * 4 + ["cnn", "flow-8", "flow-16", "cnn-8", "diff", "nope"]))
    if draw(st.booleans()) or kind != "flow":
        opts["model"] = kind
    lo_s, hi_s = bounds["steps"]
    n_max, seed_max, t_max = bounds["samples"][1], bounds["seed"][1], bounds["timeout_ms"][1]
    valid = {"steps": [None, None, 1, 2, 5, hi_s], "samples": [None, 1, 3, n_max], "seed": [None, 0, 7, seed_max],
             "return_trajectory": [None, True, False], "timeout_ms": [None, t_max]}
    invalid = {"steps": [lo_s - 1, hi_s + 1], "samples": [0, n_max + 1], "seed": [-1, seed_max + 1],
               "timeout_ms": [0]}
    broken = draw(st.sampled_from([None] * 12 + sorted(invalid)))  # at most one option out of bounds
    if kind.startswith("cnn") and draw(st.booleans()):
        valid["steps"] = [None, 1]
    for key, values in valid.items():
        value = draw(st.sampled_from(invalid[key] if key == broken else values))
        if value is not None:
            opts[key] = value
    accept = draw(st.sampled_from(["application/json", "application/json", "image/png"]))

    # the expected answer, in the order the service checks (options, maze, model, steps)
    expect, field = 200, None
    for key in ("steps", "samples", "seed", "timeout_ms"):
        if key in opts and not bounds[key][0] <= opts[key] <= bounds[key][1]:
            expect, field = 422, key
            break
    maze = Maze(walls, start, goal) if flaw is None else None
    if flaw == "start_on_wall":
        walls[start] = True
    if flaw == "outside":
        cells[1] = (h + 2, w)
    if expect == 200 and maze is None:
        expect, field = 422, "maze"
    sizes = {"flow": 16, "cnn": 8, "flow-8": 8, "flow-16": 16, "cnn-8": 8}
    if expect == 200 and kind not in sizes:
        expect, field = 422, "model"
    elif expect == 200 and max(h, w) > sizes[kind]:
        expect, field = 422, "maze"
    elif expect == 200 and kind.startswith("cnn") and opts.get("steps", 1) != 1:
        expect, field = 422, "steps"

    # the request
    headers = {"accept": accept}
    if form in ("grid", "grid_str", "walls"):
        if form == "walls":
            m = {"walls": walls.astype(int).tolist(), "start": list(cells[0]), "goal": list(cells[1])}
        else:
            chars = np.where(walls, "#", ".")
            if flaw != "no_goal":
                chars[cells[1]] = "G"
            chars[cells[0]] = "S"
            rows = ["".join(r) for r in chars]
            if flaw == "two_starts":
                rows = rows + ["S" * w]
            if flaw == "ragged":
                rows = rows + ["." * (w + 1)]
            if flaw == "bad_char":
                rows[-1] = rows[-1][:-1] + "x"
            m = {"grid": "\n".join(rows) if form == "grid_str" else rows}
        kwargs = {"json": {"maze": m, **opts}, "headers": headers}
    else:
        png = codec.encode_png(maze if maze is not None else Maze(np.zeros((1, 2), bool), (0, 0), (0, 1)),
                               cell_px=draw(st.integers(1, 3)))
        query = {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in opts.items()}
        if form == "png":
            kwargs = {"content": png, "params": query, "headers": {**headers, "content-type": "image/png"}}
        else:
            kwargs = {"files": {"maze": ("maze.png", png, "image/png")}, "data": query, "headers": headers}
    return kwargs, maze, expect, field, dict(opts, model=kind)


def test_mostly_valid_requests_get_the_known_answer(exact_store):
    app = create_app(svc_settings(exact_store))
    with start_blocking_portal() as portal, portal.wrap_async_context_manager(_client(app)) as client:
        spec = portal.call(client.get, "/openapi.json").json()
        params = {p["name"]: p["schema"] for p in spec["paths"]["/plan"]["post"]["parameters"]}

        def bound(name):
            s = params[name]
            s = next((a for a in s.get("anyOf", [s]) if a.get("type") == "integer"), s)
            return s.get("minimum", 0), s["maximum"]

        bounds = {k: bound(k) for k in ("steps", "samples", "seed", "timeout_ms")}
        validate = _validator(spec)
        seen = {}

        @settings(max_examples=2 * EXAMPLES + 100, deadline=None, suppress_health_check=SUPPRESS,
                  derandomize=True)
        @given(plan_requests(bounds))
        def check(req):
            kwargs, maze, expect, field, opts = req
            r = portal.call(partial(client.post, "/plan", **kwargs))
            seen[r.status_code] = seen.get(r.status_code, 0) + 1
            assert r.status_code == expect, (kwargs.get("json") or kwargs.get("params"), r.text[:300])
            if expect != 200:
                err = r.json()["error"]
                assert err["status"] == expect and err["message"]
                assert (err["field"] or "").split(".")[0] == field, (field, err)
                return
            shortest = bfs_length(maze.walls, maze.start, maze.goal)
            route = astar(maze.walls, maze.start, maze.goal)
            if r.headers["content-type"] == "image/png":
                assert kwargs["headers"]["accept"] == "image/png"
                back = codec.decode_png(r.content)
                assert np.array_equal(back.walls, maze.walls) and (back.start, back.goal) == (maze.start, maze.goal)
                assert r.headers["x-validity"] == ("true" if route else "false")
                assert r.headers["x-shortest-length"] == ("null" if shortest is None else str(shortest))
                return
            body = r.json()
            if validate is not None:
                validate.validate(body)
            form = "walls" if "json" in kwargs and "walls" in kwargs["json"]["maze"] else "grid"
            mask = body["path_mask"]
            assert len(mask) == maze.shape[0] and all(len(row) == maze.shape[1] for row in mask)
            assert all(isinstance(row, list) for row in mask) == (form == "walls")
            assert body["shortest_length"] == shortest
            assert body["validity"] == (shortest is not None)  # the oracle: P = every free cell
            assert body["path"] == (None if route is None else [list(c) for c in route])
            assert body["valid_samples"] == (body["samples"] if route else 0)
            assert body["samples"] == opts.get("samples", 1) and body["model"].startswith(opts["model"].split("-")[0])
            assert body["steps"] == opts.get("steps", 1 if body["model"].startswith("cnn") else 4)
            if "seed" in opts:
                assert body["seed"] == opts["seed"]
            if opts.get("return_trajectory"):
                assert np.array(body["trajectory"]).shape == (body["steps"], *maze.shape)
            else:
                assert body["trajectory"] is None

        check()
        text = portal.call(client.get, "/metrics").text
    n = sum(seen.values())
    assert seen.get(200, 0) >= n // 6 and seen.get(422, 0) >= n // 6, seen  # both sides were exercised
    # hostile clients cannot grow the metrics: labels are loaded model names and real statuses only
    labels = [line.split("{", 1)[1].split("}", 1)[0] for line in text.splitlines()
              if line.startswith("genplanner_requests_total{")]
    models = {dict(kv.split("=") for kv in lab.split(","))['model'].strip('"') for lab in labels}
    assert models <= {"flow-8", "flow-16", "cnn-8", "-"}, models
    assert metric(text, "genplanner_queue_rows") == 0
