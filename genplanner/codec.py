"""The one codec for mazes: grid strings, walls-matrix JSON and PNG.

Grid strings: one string per row, ``#`` wall, ``.`` free, ``S`` start, ``G``
goal; ``*`` (a path cell, as :func:`format_grid` writes it) reads as free.

Walls JSON: ``{"walls": [[0/1, ...], ...], "start": [r, c], "goal": [r, c]}``.

PNG: black/dark = wall, white/light = free, green = start, red = goal.  A cell
is one pixel or a square of k×k pixels; k is read off the start marker (the
green pixels must form one solid k×k square, the red ones one of the same size),
so it is never guessed.  Anything else colourful (the blue path that
:func:`encode_png` draws) reads as free, so an encoded answer decodes to the
maze it was drawn on.  Decoding checks the header's dimensions before any pixel
is decompressed; every failure is a :class:`~genplanner.maze.MazeError`.
"""
from __future__ import annotations

import io
import math
import numbers
import struct
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
from PIL import Image

from .maze import Maze, MazeError

MAX_CELL_PX = 64  # largest cell size encode_png draws

GRID_CHARS = "#.SG*"
FREE, WALL, START, GOAL = 0, 1, 2, 3
COLOURS = {"free": (255, 255, 255), "wall": (0, 0, 0), "start": (0, 200, 0),
           "goal": (220, 0, 0), "path": (40, 110, 255)}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MAX_CELLS = 256 * 256
MAX_PIXELS = 2048 * 2048
# Compressed metadata (text, ICC profile) is decompressed by Pillow at open;
# we need none of it, so refuse files that carry much of it.
MAX_METADATA_BYTES = 256 * 1024


# --- grid strings ---------------------------------------------------------

def parse_grid(rows: str | Sequence[str]) -> Maze:
    """Maze from grid rows (a list of strings, or one string with newlines)."""
    if isinstance(rows, str):
        rows = [r.rstrip("\r") for r in rows.strip("\n").split("\n")]
    rows = list(rows)
    if not rows or not all(isinstance(r, str) for r in rows):
        raise MazeError("grid must be a non-empty list of strings", "grid")
    width = len(rows[0])
    if width == 0:
        raise MazeError("grid row 0 is empty", "grid")
    for i, row in enumerate(rows):
        if len(row) != width:
            raise MazeError(f"grid row {i} has {len(row)} cells, row 0 has {width}", "grid")
        for j, ch in enumerate(row):
            if ch not in GRID_CHARS:
                raise MazeError(f"grid cell [{i}, {j}] is {ch!r}; allowed characters are {GRID_CHARS!r}", "grid")
    chars = np.array([list(r) for r in rows])
    return Maze.from_masks(chars == "#", chars == "S", chars == "G")


def format_grid(maze: Maze, path: np.ndarray | None = None) -> list[str]:
    """Grid rows of a maze; cells of ``path`` (values > 0) that are free and
    not S/G are written ``*``.  Wall cells always stay ``#``."""
    chars = np.where(maze.walls, "#", ".")
    if path is not None:
        chars[(np.asarray(path).reshape(maze.shape) > 0) & ~maze.walls] = "*"
    chars[maze.start] = "S"
    chars[maze.goal] = "G"
    return ["".join(row) for row in chars]


# --- walls-matrix JSON ----------------------------------------------------

def parse_walls(obj: Mapping) -> Maze:
    """Maze from ``{"walls": [[0/1]], "start": [r, c], "goal": [r, c]}``."""
    walls = obj.get("walls")
    if isinstance(walls, np.ndarray):
        walls = walls.tolist()
    if not isinstance(walls, Sequence) or not walls or not all(isinstance(r, Sequence) for r in walls):
        raise MazeError("walls must be a non-empty list of rows of 0/1", "walls")
    width = len(walls[0])
    for i, row in enumerate(walls):
        if len(row) != width:
            raise MazeError(f"walls row {i} has {len(row)} cells, row 0 has {width}", "walls")
        for j, v in enumerate(row):
            if isinstance(v, bool) or v not in (0, 1):
                raise MazeError(f"walls[{i}][{j}] is {v!r}; cells must be 0 or 1", "walls")
    for name in ("start", "goal"):
        cell = obj.get(name)
        cell = cell.tolist() if isinstance(cell, np.ndarray) else cell
        if (not isinstance(cell, Sequence) or isinstance(cell, str) or len(cell) != 2
                or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in cell)):
            raise MazeError(f"{name} must be [row, col] integers, got {cell!r}", name)
    start, goal = (tuple(int(v) for v in obj[name]) for name in ("start", "goal"))
    return Maze(np.array(walls, dtype=bool), start, goal)


def format_walls(maze: Maze) -> dict:
    """The walls-matrix JSON form of a maze."""
    return {"walls": maze.walls.astype(int).tolist(), "start": list(maze.start), "goal": list(maze.goal)}


def mask_matrix(maze: Maze, path: np.ndarray) -> list[list[int]]:
    """0/1 matrix of the path cells (values > 0) that are not walls, S and G included."""
    p = (np.asarray(path).reshape(maze.shape) > 0) & ~maze.walls
    p[maze.start] = p[maze.goal] = True
    return p.astype(int).tolist()


# --- PNG ------------------------------------------------------------------

def encode_png(maze: Maze, path: np.ndarray | None = None, cell_px: int = 8) -> bytes:
    """PNG of a maze with ``path`` cells (values > 0, free cells only) in blue;
    each cell is a ``cell_px``×``cell_px`` square."""
    if not 1 <= cell_px <= MAX_CELL_PX:
        raise MazeError(f"cell_px must be in 1..{MAX_CELL_PX}, got {cell_px}", "cell_px")
    rgb = np.empty((*maze.shape, 3), dtype=np.uint8)
    rgb[:] = COLOURS["free"]
    rgb[maze.walls] = COLOURS["wall"]
    if path is not None:
        rgb[(np.asarray(path).reshape(maze.shape) > 0) & ~maze.walls] = COLOURS["path"]
    rgb[maze.start] = COLOURS["start"]
    rgb[maze.goal] = COLOURS["goal"]
    rgb = rgb.repeat(cell_px, axis=0).repeat(cell_px, axis=1)
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buf, format="PNG")
    return buf.getvalue()


def decode_png(data: bytes, max_cells: int = MAX_CELLS, max_pixels: int = MAX_PIXELS) -> Maze:
    """Maze from PNG bytes (see the module docstring for the colours)."""
    return decode_png_cells(data, max_cells, max_pixels)[0]


def decode_png_cells(data: bytes, max_cells: int = MAX_CELLS,
                     max_pixels: int = MAX_PIXELS) -> tuple[Maze, int]:
    """(maze, k): the maze and the cell size in pixels that was detected."""
    width, height = _check_chunks(data)
    if width * height > max_pixels:
        raise MazeError(f"image is {width}x{height} pixels; at most {max_pixels} pixels are accepted", "maze")
    rgb = _read_rgb(data, width, height)
    labels = _classify(rgb)
    k = _cell_size(labels)
    h, w = height // k, width // k
    if h * w > max_cells:
        raise MazeError(f"maze is {h}x{w} cells; at most {max_cells} cells are accepted", "maze")
    blocks = labels.reshape(h, k, w, k)
    cells = blocks[:, 0, :, 0]
    bad = (blocks != cells[:, None, :, None]).any(axis=(1, 3))
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise MazeError(f"cells are {k}x{k} px (from the start marker), but the {k}x{k} block at "
                        f"pixel ({r * k}, {c * k}) is not one colour", "maze")
    return Maze.from_masks(cells == WALL, cells == START, cells == GOAL), k


def _check_chunks(data: bytes) -> tuple[int, int]:
    """Walk the PNG chunk list (no decompression): signature, IHDR first, and
    not too much compressed metadata.  Returns (width, height) from IHDR."""
    if not isinstance(data, (bytes, bytearray, memoryview)) or bytes(data[:8]) != PNG_SIGNATURE:
        raise MazeError("not a PNG file (bad signature)", "maze")
    data = bytes(data)
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise MazeError("PNG is truncated or has no IHDR header", "maze")
    width, height = struct.unpack(">II", data[16:24])
    if width == 0 or height == 0:
        raise MazeError(f"PNG header says {width}x{height} pixels", "maze")
    pos, metadata = 8, 0
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if kind in (b"zTXt", b"iTXt", b"iCCP", b"tEXt"):
            metadata += length
        if kind == b"IEND":
            break
        pos += 12 + length
    if metadata > MAX_METADATA_BYTES:
        raise MazeError(f"PNG carries {metadata} bytes of metadata; at most {MAX_METADATA_BYTES}", "maze")
    return width, height


def _read_rgb(data: bytes, width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB, alpha composited over white, 16-bit scaled to 8."""
    # Pillow raises a zoo of types for hostile files (OSError, SyntaxError,
    # ValueError, zlib.error, struct.error, DecompressionBombError, ...):
    # every one of them means "this is not a usable PNG".
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            img = Image.open(io.BytesIO(data), formats=["PNG"])
            if img.size != (width, height):
                raise MazeError(f"PNG header size {img.size} disagrees with IHDR", "maze")
            img.load()
            if img.mode.startswith("I"):  # 16-bit greyscale: scale 0..65535 to 0..255
                grey = (np.asarray(img).astype(np.uint32) >> 8).astype(np.uint8)
                return np.repeat(grey[..., None], 3, axis=2)
            rgba = np.asarray(img.convert("RGBA"), dtype=np.float32)
    except MazeError:
        raise
    except Image.UnidentifiedImageError:
        raise MazeError("PNG could not be decoded: corrupt or unsupported chunks", "maze") from None
    except Exception as exc:  # noqa: BLE001 - see the comment above
        raise MazeError(f"PNG could not be decoded: {type(exc).__name__}: {exc}", "maze") from None
    alpha = rgba[..., 3:] / 255.0
    rgb = rgba[..., :3] * alpha + 255.0 * (1.0 - alpha)
    return np.rint(rgb).astype(np.uint8)


def _classify(rgb: np.ndarray) -> np.ndarray:
    """(H, W) labels FREE / WALL / START / GOAL.  Strongly green or red pixels
    are start / goal; other colourful pixels are free; greys split at mid-grey."""
    c = rgb.astype(np.int16)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    colourful = c.max(axis=2) - c.min(axis=2) >= 96
    labels = np.where(0.299 * r + 0.587 * g + 0.114 * b < 128, WALL, FREE).astype(np.uint8)
    labels[colourful] = FREE
    labels[colourful & (g - np.maximum(r, b) >= 64)] = START
    labels[colourful & (r - np.maximum(g, b) >= 64)] = GOAL
    return labels


def _cell_size(labels: np.ndarray) -> int:
    """k from the start and goal markers: each must be one solid, grid-aligned
    k×k square of pixels, the same k for both, and k must divide the image."""
    sizes = {}
    for name, label, colour in (("start", START, "green"), ("goal", GOAL, "red")):
        idx = np.argwhere(labels == label)
        if len(idx) == 0:
            raise MazeError(f"no {name} cell: the image has no {colour} pixels", name)
        (r0, c0), (r1, c1) = idx.min(axis=0), idx.max(axis=0)
        k = math.isqrt(len(idx))
        if k * k != len(idx) or r1 - r0 + 1 != k or c1 - c0 + 1 != k:
            raise MazeError(f"the {len(idx)} {colour} ({name}) pixels span a {r1 - r0 + 1}x{c1 - c0 + 1} box; "
                            f"they must form exactly one solid square cell", name)
        if r0 % k or c0 % k:
            raise MazeError(f"the {k}x{k} {name} cell at pixel ({r0}, {c0}) is not on the {k}-px grid", name)
        sizes[name] = k
    k = sizes["start"]
    if sizes["goal"] != k:
        raise MazeError(f"the start cell is {k}x{k} px but the goal cell is "
                        f"{sizes['goal']}x{sizes['goal']} px; cells must all be the same size", "goal")
    h, w = labels.shape
    if h % k or w % k:
        raise MazeError(f"cells are {k}x{k} px (from the start marker) but the image is {w}x{h} px, "
                        f"not a whole number of cells", "maze")
    return k
