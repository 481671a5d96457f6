"""genplanner.codec: grid strings, walls JSON, PNG (round trips, k detection, hostile files)."""
from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from genplanner import codec
from genplanner.maze import Maze, MazeError

GRID = ["S..#", ".#..", "..#G"]


def maze_of(rows=GRID) -> Maze:
    return codec.parse_grid(rows)


def png_bytes(img: Image.Image, **kw) -> bytes:
    buf = io.BytesIO()
    img.save(buf, format="PNG", **kw)
    return buf.getvalue()


def same(a: Maze, b: Maze) -> bool:
    return np.array_equal(a.walls, b.walls) and a.start == b.start and a.goal == b.goal


@st.composite
def mazes(draw):
    h, w = draw(st.integers(1, 9)), draw(st.integers(2, 9))
    walls = np.array(draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))).reshape(h, w)
    cells = draw(st.lists(st.tuples(st.integers(0, h - 1), st.integers(0, w - 1)), min_size=2, max_size=2,
                          unique=True))
    for c in cells:
        walls[c] = False
    return Maze(walls, cells[0], cells[1])


# --- grid strings and walls JSON ---------------------------------------------

def test_parse_grid_reads_walls_start_goal():
    m = maze_of()
    assert m.shape == (3, 4) and m.start == (0, 0) and m.goal == (2, 3)
    assert m.walls[0, 3] and m.walls[1, 1] and m.walls[2, 2] and m.walls.sum() == 3


def test_grid_with_path_cells_reads_as_free_and_formats_back():
    path = np.zeros((3, 4))
    path[0, 1] = path[1, 1] = path[0, 0] = 1  # (1, 1) is a wall: stays '#'
    rows = codec.format_grid(maze_of(), path)
    assert rows == ["S*.#", ".#..", "..#G"]
    assert same(codec.parse_grid(rows), maze_of())
    assert same(codec.parse_grid("\n".join(rows) + "\n"), maze_of())


@pytest.mark.parametrize("rows, field, words", [
    (["S.", "..G"], "grid", "row 1 has 3 cells"),
    (["S.x", "..G"], "grid", "'x'"),
    (["...", "..G"], "start", "exactly one start"),
    (["S.S", "..G"], "start", "found 2"),
    (["S..", "..."], "goal", "exactly one goal"),
    ([], "grid", "non-empty"),
    ([""], "grid", "empty"),
])
def test_bad_grids_name_the_field(rows, field, words):
    with pytest.raises(MazeError) as exc:
        codec.parse_grid(rows)
    assert exc.value.field == field and words in str(exc.value)


def test_walls_json_round_trip_and_errors():
    m = maze_of()
    assert same(codec.parse_walls(codec.format_walls(m)), m)
    for obj, field in (({"walls": [[0, 2]], "start": [0, 0], "goal": [0, 1]}, "walls"),
                       ({"walls": [[0, 0], [0]], "start": [0, 0], "goal": [0, 1]}, "walls"),
                       ({"walls": [[0, 0]], "start": [0], "goal": [0, 1]}, "start"),
                       ({"walls": [[0, 1]], "start": [0, 0], "goal": [0, 1]}, "goal"),
                       ({"walls": [[0, 0]], "start": [0, 0], "goal": [0, 5]}, "goal")):
        with pytest.raises(MazeError) as exc:
            codec.parse_walls(obj)
        assert exc.value.field == field


def test_mask_matrix_marks_free_path_cells_and_endpoints():
    path = np.zeros((3, 4))
    path[0, 1] = path[1, 1] = 1
    assert codec.mask_matrix(maze_of(), path) == [[1, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]]


@settings(max_examples=40, deadline=None)
@given(mazes())
def test_grid_round_trip(m):
    assert same(codec.parse_grid(codec.format_grid(m)), m)


# --- PNG ---------------------------------------------------------------------

@settings(max_examples=25, deadline=None)
@given(mazes(), st.integers(1, 5), st.booleans())
def test_png_round_trip_with_path_drawn(m, k, with_path):
    path = np.ones(m.shape) if with_path else None
    decoded, found_k = codec.decode_png_cells(codec.encode_png(m, path, cell_px=k))
    assert found_k == k and same(decoded, m)


def test_png_colours_and_size():
    img = Image.open(io.BytesIO(codec.encode_png(maze_of(), np.ones((3, 4)), cell_px=3)))
    assert img.size == (12, 9)
    px = np.asarray(img.convert("RGB"))
    assert tuple(px[0, 0]) == codec.COLOURS["start"] and tuple(px[8, 11]) == codec.COLOURS["goal"]
    assert tuple(px[0, 3]) == codec.COLOURS["path"] and tuple(px[0, 9]) == codec.COLOURS["wall"]


def rgb_maze(k: int = 1) -> np.ndarray:
    """The GRID maze as an RGB array, k px per cell."""
    rgb = np.full((3, 4, 3), 255, np.uint8)
    rgb[[0, 1, 2], [3, 1, 2]] = 0
    rgb[0, 0] = (0, 255, 0)
    rgb[2, 3] = (255, 0, 0)
    return rgb.repeat(k, 0).repeat(k, 1)


@pytest.mark.parametrize("mode", ["RGB", "RGBA", "P", "L16", "LA", "palette-alpha"])
def test_png_modes(mode):
    rgb = rgb_maze(2)
    if mode == "RGB":
        img = Image.fromarray(rgb)
    elif mode == "RGBA":  # transparent pixels read as white (free)
        rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
        rgba[0:2, 2:4] = (0, 0, 0, 0)
        img = Image.fromarray(rgba)
    elif mode == "P":
        img = Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=8)
    elif mode == "palette-alpha":
        img = Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=8)
        img.info["transparency"] = 255
    elif mode == "LA":  # no colours in greyscale: only the walls survive, so no start
        img = Image.fromarray(rgb).convert("LA")
    else:  # 16-bit greyscale (no start either)
        img = Image.fromarray((rgb[..., 0].astype(np.uint16) * 257))
    data = png_bytes(img)
    if mode in ("LA", "L16"):
        with pytest.raises(MazeError, match="no green"):
            codec.decode_png(data)
        return
    m, k = codec.decode_png_cells(data)
    assert k == 2 and same(m, maze_of())


def test_16bit_rgb_png(tmp_path):
    rgb = rgb_maze(1).astype(np.uint16) * 257
    raw = b"".join(b"\x00" + row.astype(">u2").tobytes() for row in rgb)
    data = png_chunks(4, 3, bit_depth=16, colour=2, idat=zlib.compress(raw))
    assert same(codec.decode_png(data), maze_of())


def png_chunks(width, height, bit_depth=8, colour=2, idat=b"", extra=()) -> bytes:
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    return (codec.PNG_SIGNATURE + chunk(b"IHDR", ihdr) + b"".join(chunk(k, b) for k, b in extra)
            + chunk(b"IDAT", idat) + chunk(b"IEND", b""))


@pytest.mark.parametrize("k", [1, 2, 5])
def test_cell_size_is_read_off_the_start_marker(k):
    assert codec.decode_png_cells(png_bytes(Image.fromarray(rgb_maze(k))))[1] == k


@pytest.mark.parametrize("edit, field, words", [
    (lambda a: a.__setitem__((0, 2), (0, 255, 0)), "start", "one solid square"),
    (lambda a: a.__setitem__((slice(4, 6), slice(7, 8)), (255, 255, 255)), "goal", "one solid square"),
    (lambda a: a.__setitem__((2, 6), 0), "maze", "not one colour"),
    (lambda a: a.__setitem__((slice(0, 2), slice(0, 2)), (255, 255, 255)), "start", "no green"),
])
def test_ambiguous_or_broken_images_are_refused(edit, field, words):
    rgb = rgb_maze(2)
    edit(rgb)
    with pytest.raises(MazeError) as exc:
        codec.decode_png(png_bytes(Image.fromarray(rgb)))
    assert exc.value.field == field and words in str(exc.value)


def test_marker_sizes_must_agree_and_divide_the_image():
    rgb = rgb_maze(2)
    rgb[4:6, 6:8] = 255
    rgb[5, 7] = (255, 0, 0)  # a 1-px goal next to a 2-px start
    with pytest.raises(MazeError, match="cells must all be the same size"):
        codec.decode_png(png_bytes(Image.fromarray(rgb)))
    with pytest.raises(MazeError, match="not a whole number of cells"):
        codec.decode_png(png_bytes(Image.fromarray(np.pad(rgb_maze(2), ((0, 1), (0, 0), (0, 0)),
                                                           constant_values=255))))


def test_hostile_pngs_raise_maze_error_fast():
    good = codec.encode_png(maze_of(), cell_px=2)
    bomb = png_chunks(100_000, 100_000, idat=zlib.compress(b"\x00" * 1000))  # header only: never decoded
    text = png_chunks(4, 3, extra=[(b"zTXt", b"k\x00\x00" + zlib.compress(b"a" * 10**6))] * 300)
    cases = {
        "empty": b"", "not png": b"GIF89a" + b"\x00" * 40, "signature only": codec.PNG_SIGNATURE,
        "truncated": good[: len(good) // 2], "corrupt idat": good[:40] + b"\xff" * (len(good) - 52) + good[-12:],
        "zero size": png_chunks(0, 3), "bomb": bomb, "metadata": text,
        "bad bit depth": png_chunks(4, 3, bit_depth=7, idat=zlib.compress(b"\x00" * 64)),
        "short idat": png_chunks(4, 3, idat=zlib.compress(b"\x00" * 5)),
    }
    for name, data in cases.items():
        with pytest.raises(MazeError) as exc:
            codec.decode_png(data, max_pixels=10_000)
        assert exc.value.field == "maze", name


def test_pixel_and_cell_limits():
    data = codec.encode_png(Maze(np.zeros((10, 10), bool), (0, 0), (9, 9)), cell_px=2)
    with pytest.raises(MazeError, match="at most 399 pixels"):
        codec.decode_png(data, max_pixels=399)
    with pytest.raises(MazeError, match="at most 99 cells"):
        codec.decode_png(data, max_cells=99)
    assert codec.decode_png(data, max_cells=100, max_pixels=400).shape == (10, 10)
