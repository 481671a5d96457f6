"""The page (service/static) in headless Chromium against a real service.

A maze is drawn with clicks and keys, planned with a fixed seed, and what the
page draws (read back from its canvases, pixel by pixel) and shows (metrics,
candidates, x̂₀ steps) must be the API's own answer for the same maze, options
and seed, asked for here with httpx.  Refusals must show the API's message
next to the field it names.
"""
from __future__ import annotations

import io
import re

import httpx
import numpy as np
from PIL import Image
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import Select, WebDriverWait

from genplanner import codec

SIZE = 480  # CSS px of the maze and x̂₀ canvases (service/static/app.js)
COLOURS = {"free": codec.COLOURS["free"], "wall": codec.COLOURS["wall"], "start": codec.COLOURS["start"],
           "goal": codec.COLOURS["goal"], "route": codec.COLOURS["path"], "cells": (170, 200, 255)}
FRAME_WALL = (60, 60, 60)  # walls in an x̂₀ step
ROWS = ["...#..G",  # drawn below: walls by clicks, one by keys; start and goal moved by clicks
        ".#.#.#.",
        "S#...#.",
        ".####..",
        "......#",
        "#......"]
PIXELS = """
const [id, size, points] = arguments;
const canvas = document.getElementById(id), ratio = canvas.width / size;
const ctx = canvas.getContext("2d");
return points.map(([x, y]) =>
  Array.from(ctx.getImageData(Math.floor(x * ratio), Math.floor(y * ratio), 1, 1).data.slice(0, 3)));
"""


def centre(h: int, w: int, r: int, c: int, size: int = SIZE) -> tuple[int, int]:
    """CSS px of cell (r, c) in a canvas (render.js layout: cells of floor(size / longest side), centred)."""
    cell = size // max(h, w)
    return (size - cell * w) // 2 + c * cell + cell // 2, (size - cell * h) // 2 + r * cell + cell // 2


def pixels(driver, canvas_id: str, h: int, w: int, size: int = SIZE) -> list[list[tuple[int, ...]]]:
    """The colour at the centre of every cell, as rows."""
    points = [centre(h, w, r, c, size) for r in range(h) for c in range(w)]
    flat = [tuple(p) for p in driver.execute_script(PIXELS, canvas_id, size, points)]
    return [flat[r * w:(r + 1) * w] for r in range(h)]


def maze_colours(rows: list[str], route=()) -> list[list[tuple[int, ...]]]:
    """What the maze canvas should show for grid rows (an answer's path_mask) and a route."""
    on_route = {tuple(cell) for cell in route or ()}
    kind = {"S": "start", "G": "goal", "#": "wall", "*": "cells", ".": "free"}
    return [[COLOURS["route"] if (r, c) in on_route and ch == "*" else COLOURS[kind[ch]]
             for c, ch in enumerate(row)] for r, row in enumerate(rows)]


def frame_colours(rows: list[str], frame) -> list[list[tuple[int, ...]]]:
    """What the x̂₀ canvas should show for one step: white (-1) to the route's blue (+1)."""
    def colour(ch, v):
        if ch in "SG#":
            return {"S": COLOURS["start"], "G": COLOURS["goal"], "#": FRAME_WALL}[ch]
        a = (max(-1.0, min(1.0, v)) + 1) / 2
        return tuple(int(f + a * (t - f) + 0.5) for f, t in zip(COLOURS["free"], COLOURS["route"]))
    return [[colour(ch, v) for ch, v in zip(row, vals)] for row, vals in zip(rows, frame)]


def fmt(v, digits: int | None = None) -> str:
    """app.js fmt."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return str(v) if digits is None else f"{v:.{digits}f}"


def text(driver, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def wait(driver, predicate, timeout: float = 30):
    return WebDriverWait(driver, timeout, poll_frequency=0.05).until(lambda d: predicate(d))


def open_page(driver, base_url: str) -> None:
    driver.get(base_url + "/")
    wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, "#families button"))


def set_value(driver, element_id: str, value) -> None:
    field = driver.find_element(By.ID, element_id)
    field.clear()
    field.send_keys(str(value))


def new_grid(driver, h: int, w: int) -> None:
    set_value(driver, "height", h)
    set_value(driver, "width", w)
    driver.find_element(By.ID, "new-grid").click()


def mode(driver, name: str) -> None:
    driver.find_element(By.CSS_SELECTOR, f"input[name=mode][value={name}]").click()


def click_cell(driver, h: int, w: int, r: int, c: int) -> None:
    x, y = centre(h, w, r, c)
    canvas = driver.find_element(By.ID, "maze")
    ActionChains(driver).move_to_element_with_offset(canvas, x - SIZE // 2, y - SIZE // 2).click().perform()


def set_options(driver, model: str, samples: int, seed: int, steps: str = "") -> None:
    Select(driver.find_element(By.ID, "model")).select_by_value(model)
    set_value(driver, "samples", samples)
    set_value(driver, "seed", seed)
    driver.find_element(By.ID, "steps").clear()
    if steps:
        set_value(driver, "steps", steps)


def plan_on_page(driver, model: str, samples: int, seed: int, steps: str = "") -> None:
    """Set the options and press Plan (the page shows "Planning…" until the answer is in)."""
    set_options(driver, model, samples, seed, steps)
    driver.find_element(By.ID, "plan").click()


def query(model: str, samples: int, seed: int) -> dict:
    return dict(model=model, samples=samples, seed=seed, return_trajectory="true", return_candidates="true")


def assert_shows(driver, body: dict, seed: int) -> None:
    """The metrics table shows the answer."""
    assert text(driver, "m-model") == f"{body['model']} · {body['sampler']}"
    assert text(driver, "m-steps") == str(body["steps"]) and text(driver, "m-seed") == str(seed)
    assert text(driver, "m-valid_samples") == f"{body['valid_samples']} of {body['samples']}"
    assert text(driver, "m-reachable") == ("yes" if body["reachable"] else "no")
    assert text(driver, "m-canvas") == f"{body['canvas']}×{body['canvas']}"
    for name, digits in (("validity", None), ("single_path", None), ("branch_rate", 3), ("length_ratio", 3),
                         ("path_length", None), ("shortest_length", None)):
        assert text(driver, f"m-{name}") == fmt(body[name], digits), name
    for name in ("queue", "compute", "total"):  # timings differ from call to call
        assert re.fullmatch(r"\d+\.\d ms", text(driver, f"m-{name}")), name


def test_a_drawn_maze_is_planned_and_shown_as_the_api_answers(driver, base_url):
    open_page(driver, base_url)
    h, w = len(ROWS), len(ROWS[0])
    new_grid(driver, h, w)  # start top-left, goal bottom-right
    walls = [(r, c) for r, row in enumerate(ROWS) for c, ch in enumerate(row) if ch == "#"]
    for r, c in walls[:-1]:
        click_cell(driver, h, w, r, c)
    mode(driver, "start")
    click_cell(driver, h, w, 2, 0)
    mode(driver, "goal")
    click_cell(driver, h, w, 0, 6)
    # the last wall by keyboard: the cursor is on the goal, (0, 6); walk it to (5, 0)
    canvas = driver.find_element(By.ID, "maze")
    canvas.send_keys(*[Keys.ARROW_DOWN] * 5, *[Keys.ARROW_LEFT] * 6, "w")
    assert walls[-1] == (5, 0)
    assert pixels(driver, "maze", h, w) == maze_colours(ROWS)

    with httpx.Client(base_url=base_url, timeout=60) as api:
        # the oracle (P = every free cell, so the route is A*'s), then a tiny net best of 3
        for model, samples, seed in (("flow-16", 1, 5), ("flow-8", 3, 7)):
            plan_on_page(driver, model, samples, seed)
            wait(driver, lambda d: text(d, "status").startswith("Planned"))
            r = api.post("/plan", params=query(model, samples, seed), json={"maze": {"grid": ROWS}})
            assert r.status_code == 200, r.text
            body = r.json()
            assert pixels(driver, "maze", h, w) == maze_colours(body["path_mask"], body["path"])
            assert_shows(driver, body, seed)

            steps = body["steps"]
            wait(driver, lambda d: text(d, "frame-label") == f"step {steps} of {steps}")  # played to the end
            assert pixels(driver, "trajectory", h, w) == frame_colours(ROWS, body["trajectory"][-1])
            driver.find_element(By.ID, "frame").send_keys(Keys.HOME)  # scrub back to the first step
            assert text(driver, "frame-label") == f"step 1 of {steps}"
            assert pixels(driver, "trajectory", h, w) == frame_colours(ROWS, body["trajectory"][0])

            figures = driver.find_elements(By.CSS_SELECTOR, "#candidates figure")
            assert len(figures) == (samples if samples > 1 else 0)
            for i, (figure, cand) in enumerate(zip(figures, body["candidates"])):
                assert ("chosen" in figure.get_attribute("class").split()) == (i == body["chosen"])
                verdict = "single path" if cand["single_path"] else "valid" if cand["validity"] else "invalid"
                moves = "" if cand["path_length"] is None else f", {cand['path_length']} moves"
                chosen = " chosen" if i == body["chosen"] else ""
                assert figure.text.replace("\n", " ") == f"#{i + 1}{chosen}: {verdict}{moves}"
    assert body["path_mask"] == body["candidates"][body["chosen"]]["path_mask"]


def test_refusals_show_the_api_message_next_to_the_field(driver, base_url):
    open_page(driver, base_url)
    new_grid(driver, 4, 5)
    mode(driver, "erase")
    click_cell(driver, 4, 5, 3, 4)  # the goal
    rows = ["S....", ".....", ".....", "....."]
    with httpx.Client(base_url=base_url, timeout=60) as api:
        for steps, field, slot, control in (
                ("", "maze.goal", "err-goal", "input[name=mode][value=goal]"),
                ("99", "steps", "err-steps", "#steps")):
            if field == "steps":  # the goal back, and too many steps
                mode(driver, "goal")
                click_cell(driver, 4, 5, 3, 4)
                rows[3] = "....G"
            plan_on_page(driver, "flow", 1, 3, steps)
            wait(driver, lambda d: text(d, slot))
            params = query("flow", 1, 3) | ({"steps": steps} if steps else {})
            r = api.post("/plan", params=params, json={"maze": {"grid": rows}})
            error = r.json()["error"]
            assert r.status_code == 422 and error["field"] == field
            assert text(driver, slot) == error["message"]
            assert driver.find_element(By.CSS_SELECTOR, control).get_attribute("aria-invalid") == "true"
            assert text(driver, "err-general") == "" and text(driver, "m-model") == "—"


def test_a_random_maze_is_the_api_maze_for_its_seed(driver, base_url):
    open_page(driver, base_url)
    set_value(driver, "height", 9)
    set_value(driver, "width", 11)
    driver.find_element(By.CSS_SELECTOR, "#families button[aria-label='Random dfs maze']").click()
    wait(driver, lambda d: "seed" in text(d, "maze-source"))
    seed = int(re.fullmatch(r"A dfs maze, seed (\d+)\.", text(driver, "maze-source")).group(1))
    r = httpx.get(base_url + "/mazes/random", params=dict(family="dfs", height=9, width=11, seed=seed))
    maze = codec.parse_walls(r.json()["maze"])
    assert pixels(driver, "maze", 9, 11) == maze_colours(codec.format_grid(maze))

    max_side = httpx.get(base_url + "/models").json()["max_side"]  # GENPLANNER_MAX_GRID, here 16
    assert driver.find_element(By.ID, "height").get_attribute("max") == str(max_side) == "16"
    assert text(driver, "max-side") == "Sides 1 to 16: the largest model plans 16×16."
    set_value(driver, "height", 17)  # past the largest side served
    driver.find_element(By.CSS_SELECTOR, "#families button[aria-label='Random dfs maze']").click()
    wait(driver, lambda d: text(d, "err-height"))
    r = httpx.get(base_url + "/mazes/random", params=dict(family="dfs", height=17, width=11, seed=1))
    assert text(driver, "err-height") == r.json()["error"]["message"]


def test_an_uploaded_png_is_planned_and_its_answer_downloads(driver, base_url, tmp_path):
    maze = codec.parse_grid(ROWS)
    png = tmp_path / "maze.png"
    png.write_bytes(codec.encode_png(maze, cell_px=3))
    open_page(driver, base_url)
    set_options(driver, "flow-16", 2, 11)
    driver.find_element(By.ID, "upload").send_keys(str(png))
    wait(driver, lambda d: text(d, "status").startswith("Planned") and "maze.png" in text(d, "maze-source"))
    params = query("flow-16", 2, 11)
    with httpx.Client(base_url=base_url, timeout=60) as api:
        body = api.post("/plan", params=params, content=png.read_bytes(),
                        headers={"content-type": "image/png"}).json()
        answer = api.post("/plan", params=params, content=png.read_bytes(),
                          headers={"content-type": "image/png", "accept": "image/png"}).content
    h, w = maze.shape
    assert pixels(driver, "maze", h, w) == maze_colours(body["path_mask"], body["path"])
    assert_shows(driver, body, 11)

    driver.find_element(By.ID, "download").click()
    saved = driver.downloads / "plan-flow-16-seed11.png"
    wait(driver, lambda d: saved.exists() and saved.read_bytes() == answer)  # at the PNG's own 3 px cells

    broken = tmp_path / "no-goal.png"
    broken.write_bytes(_without_goal(png.read_bytes()))
    driver.find_element(By.ID, "upload").send_keys(str(broken))
    wait(driver, lambda d: text(d, "err-upload"))
    error = httpx.post(base_url + "/plan", params=params, content=broken.read_bytes(),
                       headers={"content-type": "image/png"}).json()["error"]
    assert error["field"] == "maze.goal"
    assert text(driver, "err-upload") == error["message"]
    assert text(driver, "err-goal") == ""  # by the upload, not by the editor's goal


def _without_goal(png: bytes) -> bytes:
    """The PNG with its red goal cell painted white."""
    rgb = np.array(Image.open(io.BytesIO(png)).convert("RGB"))
    rgb[(rgb == codec.COLOURS["goal"]).all(axis=2)] = codec.COLOURS["free"]
    out = io.BytesIO()
    Image.fromarray(rgb).save(out, format="PNG")
    return out.getvalue()
