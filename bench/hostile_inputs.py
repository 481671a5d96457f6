"""Hostile inputs, overload and shutdown: what each one gets from POST /plan.

The cases (:data:`CASES`) are shared: ``tests/robustness/test_hostile_inputs.py``
sends each to the ASGI app (tiny models) and asserts the expected status; this
script sends them to a real ``python -m service`` (raw sockets, so a 413 sent
before the body is read is still seen) and prints the "input -> status" table
that ``docs/benchmarks.md`` carries; with ``--update-doc`` it rewrites that
table's section of the file in place.

    python -m bench.hostile_inputs [--store model_store] [--update-doc]

Every case uses mazes of at most 3x4 cells, so it means the same on any store
that has a ``flow`` model.
"""
from __future__ import annotations

import argparse
import io
import json
import shutil
import socket
import struct
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

if __package__ in (None, ""):  # `python bench/hostile_inputs.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import ROOT, Server, emit_section, scrape, store_cards, subset_store  # noqa: E402
from genplanner import codec  # noqa: E402

GRID = ["S..#", ".#..", "..#G"]
MB = 1_000_000
RSS_GROWTH_LIMIT_MB = 100  # "memory bounded": a burst may not grow the server by more than this
# uvicorn shuts down gracefully on SIGTERM, then re-raises the signal, so a clean
# stop exits with -SIGTERM (or 0 on versions that do not re-raise)
CLEAN_EXIT = (0, -15)


# --- building blocks ---------------------------------------------------------------

def chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_header(width: int, height: int, bit_depth: int = 8, colour: int = 2, idat: bytes | None = b"",
               extra: tuple = ()) -> bytes:
    """A PNG made of chunks written here: the IHDR says width x height whatever the
    pixel data (so a 10,000 x 10,000 header costs a few bytes)."""
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    parts = [codec.PNG_SIGNATURE, chunk(b"IHDR", ihdr), *(chunk(k, b) for k, b in extra)]
    if idat is not None:
        parts.append(chunk(b"IDAT", idat))
    return b"".join(parts) + chunk(b"IEND", b"")


def rgb_of(rows=GRID, k: int = 2) -> np.ndarray:
    """The maze in the codec's colours, k x k px per cell."""
    m = codec.parse_grid(rows)
    rgb = np.full((*m.shape, 3), 255, np.uint8)
    rgb[m.walls] = codec.COLOURS["wall"]
    rgb[m.start] = codec.COLOURS["start"]
    rgb[m.goal] = codec.COLOURS["goal"]
    return rgb.repeat(k, 0).repeat(k, 1)


def pil_png(array: np.ndarray, convert: str | None = None, **info) -> bytes:
    from PIL import Image

    img = Image.fromarray(array)
    if convert == "P":
        img = img.convert("P", palette=Image.Palette.ADAPTIVE, colors=8)
    elif convert:
        img = img.convert(convert)
    img.info.update(info)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def good_png(k: int = 2) -> bytes:
    return codec.encode_png(codec.parse_grid(GRID), cell_px=k)


def flip_bytes(data: bytes, start: int, stop: int) -> bytes:
    return data[:start] + bytes(b ^ 0x5A for b in data[start:stop]) + data[stop:]


def rgba_png() -> bytes:
    rgb = rgb_of()
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    rgba[0:2, 2:4] = (0, 0, 0, 0)  # a transparent free cell: composited over white
    return pil_png(rgba)


def rgb16_png() -> bytes:
    rgb = rgb_of(k=1).astype(np.uint16) * 257
    raw = b"".join(b"\x00" + row.astype(">u2").tobytes() for row in rgb)
    return png_header(4, 3, bit_depth=16, colour=2, idat=zlib.compress(raw))


def plan(maze: dict | None = None, **options) -> bytes:
    return json.dumps({"maze": maze if maze is not None else {"grid": GRID}, **options}).encode()


def nested(depth: int, inner: str = '"x"', open_: str = "[", close: str = "]") -> str:
    return open_ * depth + inner + close * depth


BOUNDARY = "genplannerbench"


def multipart(files: list[tuple[str, bytes]] = (), fields: dict[str, str] | None = None) -> bytes:
    parts = []
    for name, value in (fields or {}).items():
        parts.append(f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode())
    for name, data in files:
        parts.append(f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="{name}"; filename="{name}.png"\r\n'
                     f"Content-Type: image/png\r\n\r\n".encode() + data + b"\r\n")
    return b"".join(parts) + f"--{BOUNDARY}--\r\n".encode()


# --- the cases ----------------------------------------------------------------------

def _unsolvable(status: int, body: dict | None) -> str | None:
    got = {k: (body or {}).get(k, "missing") for k in ("validity", "shortest_length", "path")}
    if got != {"validity": False, "shortest_length": None, "path": None}:
        return f"want validity false, shortest_length null, path null; got {got}"
    return None


def _planned(status: int, body: dict | None) -> str | None:
    if body is None or body.get("path_mask", [""])[0][:1] != "S" or body.get("shortest_length") != 5:
        return "want a plan of the 3x4 maze (shortest_length 5)"
    return None


@dataclass(frozen=True)
class Case:
    name: str
    expect: int
    body: Callable[[], bytes]  # built when sent (some are 10 MB)
    content_type: str | None = "application/json"
    query: str = "seed=1"
    headers: dict = field(default_factory=dict)
    chunked: bool = False  # sent without Content-Length
    check: Callable[[int, dict | None], str | None] | None = None  # more than the status
    known_bug: str | None = None  # a bug in service/ or genplanner/ this case exposes

    @property
    def target(self) -> str:
        return "/plan" + (f"?{self.query}" if self.query else "")


CASES: list[Case] = [
    # PNG bodies (Content-Type: image/png)
    Case("PNG, valid 3x4 maze, 2 px cells (reference)", 200, good_png, "image/png", check=_planned),
    Case("PNG truncated to half its bytes", 422, lambda: good_png()[: len(good_png()) // 2], "image/png"),
    Case("PNG truncated inside IHDR (20 bytes)", 422, lambda: good_png()[:20], "image/png"),
    Case("PNG signature only", 422, lambda: codec.PNG_SIGNATURE, "image/png"),
    Case("PNG with corrupt IDAT bytes", 422, lambda: flip_bytes(good_png(), 41, len(good_png()) - 12), "image/png"),
    Case("PNG with a bad IHDR CRC", 422, lambda: flip_bytes(good_png(), 29, 30), "image/png"),
    Case("PNG 1x1 px (one white pixel: no start)", 422,
         lambda: png_header(1, 1, idat=zlib.compress(b"\x00\xff\xff\xff")), "image/png"),
    Case("PNG header 10,000 x 10,000 px (74 bytes, never decoded)", 422,
         lambda: png_header(10_000, 10_000, idat=zlib.compress(b"\x00" * 1000)), "image/png"),
    Case("PNG header 2^31-1 x 1 px", 422, lambda: png_header(2**31 - 1, 1), "image/png"),
    Case("PNG header 0 x 0 px", 422, lambda: png_header(0, 0), "image/png"),
    Case("PNG zlib bomb: 1000 x 1000 px IDAT inflating 50 MB from 49 KB", 422,
         lambda: png_header(1000, 1000, idat=zlib.compress(b"\x00" * 50 * MB, 9)), "image/png"),
    Case("PNG with 2.5 MB of zTXt metadata", 422,
         lambda: png_header(4, 3, extra=((b"zTXt", b"k\x00\x00" + zlib.compress(b"a" * MB)),) * 50), "image/png"),
    Case("PNG bit depth 7 (invalid)", 422, lambda: png_header(4, 3, bit_depth=7, idat=zlib.compress(b"\0" * 64)),
         "image/png"),
    Case("PNG palette (P) maze", 200, lambda: pil_png(rgb_of(), "P"), "image/png", check=_planned),
    Case("PNG palette maze with tRNS transparency", 200, lambda: pil_png(rgb_of(), "P", transparency=255),
         "image/png", check=_planned),
    Case("PNG RGBA with a transparent cell", 200, rgba_png, "image/png", check=_planned),
    Case("PNG 16-bit RGB maze", 200, rgb16_png, "image/png", check=_planned),
    Case("PNG 16-bit greyscale (no colours, so no start)", 422,
         lambda: pil_png(rgb_of()[..., 0].astype(np.uint16) * 257), "image/png"),
    Case("PNG grey + alpha (no colours, so no start)", 422, lambda: pil_png(rgb_of(), "LA"), "image/png"),
    Case("GIF bytes sent as image/png", 422, lambda: b"GIF89a" + b"\0" * 40, "image/png"),
    Case("PNG of 65 px cells (195 x 65 px), Accept: image/png", 200, lambda: pil_png(rgb_of(["S.G"], k=65)),
         "image/png", headers={"accept": "image/png"}),  # drawn back at 64 px per cell
    # multipart
    Case("multipart, PNG in field 'maze' (reference)", 200, lambda: multipart([("maze", good_png())]),
         f"multipart/form-data; boundary={BOUNDARY}", check=_planned),
    Case("multipart without a 'maze' file", 422, lambda: multipart(fields={"model": "flow"}),
         f"multipart/form-data; boundary={BOUNDARY}"),
    Case("multipart with two files", 422, lambda: multipart([("maze", good_png()), ("maze", good_png())]),
         f"multipart/form-data; boundary={BOUNDARY}"),
    Case("multipart without a boundary", 422, lambda: b"--x\r\n", "multipart/form-data"),
    # JSON bodies
    Case("JSON grid, valid 3x4 maze (reference)", 200, plan, check=_planned),
    Case("JSON start given as strings", 422,
         lambda: b'{"maze": {"walls": [[0, 0]], "start": ["0", "0"], "goal": [0, 1]}}'),
    Case("JSON start given as booleans", 422,
         lambda: b'{"maze": {"walls": [[0, 0]], "start": [false, false], "goal": [0, 1]}}'),
    Case("JSON seed NaN", 422, lambda: b'{"maze": {"grid": ["S.G"]}, "seed": NaN}'),
    Case("JSON steps Infinity", 422, lambda: b'{"maze": {"grid": ["S.G"]}, "steps": Infinity}'),
    Case("JSON NaN inside walls", 422, lambda: b'{"maze": {"walls": [[NaN, 0]], "start": [0, 0], "goal": [0, 1]}}'),
    Case("JSON seed with 5,000 digits", 422, lambda: b'{"maze": {"grid": ["S.G"]}, "seed": ' + b"9" * 5000 + b"}"),
    Case("JSON 100,000 unclosed '['", 422, lambda: b"[" * 100_000),
    Case("JSON grid nested 5,000 arrays deep", 422, lambda: ('{"maze": {"grid": ' + nested(5000) + "}}").encode()),
    Case("JSON maze nested 900 objects deep", 422,
         lambda: ('{"maze": ' + nested(900, "1", '{"a": ', "}") + "}").encode()),
    Case("JSON 10 MB string (default 2 MB limit)", 413, lambda: plan(pad="x" * (10 * MB))),
    Case("JSON 10 MB string, chunked (no Content-Length)", 413, lambda: plan(pad="x" * (10 * MB)), chunked=True),
    Case("JSON 1.5 MB grid row (under the limit; too large a maze)", 422,
         lambda: plan({"grid": ["S" + "." * 1_500_000 + "G"]})),
    Case("JSON maze of 300 x 300 cells (past GENPLANNER_MAX_GRID, 128)", 422,
         lambda: plan({"grid": ["S" + "." * 299] + ["." * 300] * 298 + ["." * 299 + "G"]})),
    Case("JSON lone UTF-16 surrogate as a key", 422, lambda: b'{"maze": {"grid": ["S.G"]}, "\\ud800": 1}'),
    Case("JSON body in UTF-16", 200, lambda: plan().decode().encode("utf-16"), check=_planned),
    Case("JSON array instead of an object", 422, lambda: b"[1, 2]"),
    Case("JSON empty body", 422, lambda: b""),
    Case("JSON unknown option", 422, lambda: plan(colour="red")),
    Case("grid rows of different lengths", 422, lambda: plan({"grid": ["S...", "..G"]})),
    Case("grid with two starts", 422, lambda: plan({"grid": ["S.S", "..G"]})),
    Case("grid without a goal", 422, lambda: plan({"grid": ["S..", "..."]})),
    Case("grid with a character outside '#.SG*'", 422, lambda: plan({"grid": ["S.x", "..G"]})),
    Case("walls: start on a wall", 422, lambda: plan({"walls": [[1, 0], [0, 0]], "start": [0, 0], "goal": [1, 1]})),
    Case("walls: goal outside the grid", 422, lambda: plan({"walls": [[0, 0]], "start": [0, 0], "goal": [0, 7]})),
    Case("walls: start == goal", 422, lambda: plan({"walls": [[0, 0]], "start": [0, 0], "goal": [0, 0]})),
    Case("walls: a cell value 2", 422, lambda: plan({"walls": [[0, 2]], "start": [0, 0], "goal": [0, 1]})),
    Case("unsolvable maze (grid)", 200, lambda: plan({"grid": ["S#.", "##G"]}), check=_unsolvable),
    Case("unsolvable maze (walls)", 200, lambda: plan({"walls": [[0, 1, 0], [0, 1, 0]], "start": [0, 0],
                                                        "goal": [1, 2]}), check=_unsolvable),
    Case("samples above the maximum", 422, lambda: plan(samples=10_000)),
    Case("steps 0", 422, lambda: plan(steps=0)),
    Case("unknown model kind", 422, lambda: plan(model="gan")),
    Case("Content-Type text/plain", 415, lambda: b"S.G", "text/plain"),
    Case("no Content-Type", 415, lambda: plan(), None),
]


# --- sending to a real server (raw sockets) -------------------------------------------

def send_raw(port: int, case: Case, timeout_s: float = 60.0) -> tuple[int, dict | None, float, str]:
    """(status, JSON body or None, ms, message) of one case over a fresh TCP
    connection.  The body is sent in slices while watching for an early answer,
    so a 413 sent before the body is read is still received."""
    body = case.body()
    lines = [f"POST {case.target} HTTP/1.1", f"Host: 127.0.0.1:{port}", "Connection: close"]
    if case.content_type is not None:
        lines.append(f"Content-Type: {case.content_type}")
    lines += [f"{k}: {v}" for k, v in case.headers.items()]
    lines.append("Transfer-Encoding: chunked" if case.chunked else f"Content-Length: {len(body)}")
    head = ("\r\n".join(lines) + "\r\n\r\n").encode()
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        s.sendall(head)
        step = 64 * 1024
        try:
            for i in range(0, len(body), step):
                piece = body[i:i + step]
                s.sendall((b"%x\r\n" % len(piece) + piece + b"\r\n") if case.chunked else piece)
                s.setblocking(False)  # an early answer waiting? stop sending
                try:
                    if s.recv(1, socket.MSG_PEEK):
                        break
                except BlockingIOError:
                    pass
                finally:
                    s.setblocking(True)
                    s.settimeout(timeout_s)
            else:
                if case.chunked:
                    s.sendall(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed; read what it said
        raw = b""
        try:
            while chunk_ := s.recv(65536):
                raw += chunk_
        except (ConnectionResetError, socket.timeout):
            pass
    ms = 1000 * (time.perf_counter() - t0)
    if not raw:
        return 0, None, ms, "no answer (connection closed)"
    head_, _, payload = raw.partition(b"\r\n\r\n")
    status = int(head_.split(b" ", 2)[1])
    headers = {k.strip().lower(): v.strip() for k, _, v in
               (line.partition(b":") for line in head_.split(b"\r\n")[1:])}
    if headers.get(b"transfer-encoding") == b"chunked":
        payload = _dechunk(payload)
    data = None
    if headers.get(b"content-type", b"").startswith(b"application/json"):
        try:
            data = json.loads(payload)
        except ValueError:
            pass
    return status, data, ms, message_of(status, data, headers.get(b"content-type", b"").decode())


def _dechunk(data: bytes) -> bytes:
    out = b""
    while data:
        size, _, rest = data.partition(b"\r\n")
        n = int(size.split(b";")[0] or b"0", 16)
        if n == 0:
            break
        out, data = out + rest[:n], rest[n + 2:]
    return out


def message_of(status: int, data: dict | None, content_type: str = "") -> str:
    """A short description of an answer for the table."""
    if isinstance(data, dict) and "error" in data:
        e = data["error"]
        return f"{e.get('type')}: {e.get('message')}"[:110]
    if isinstance(data, dict) and "validity" in data:
        return (f"plan by {data.get('model')}: validity {str(data['validity']).lower()}, "
                f"shortest_length {json.dumps(data.get('shortest_length'))}")
    return content_type or "-"


def verdict(case: Case, status: int, data: dict | None) -> str:
    if status != case.expect:
        return "**BUG**" if case.known_bug else "**unexpected**"
    problem = case.check(status, data) if case.check else None
    return f"**unexpected**: {problem}" if problem else "as expected"


def run_cases(port: int) -> list[dict]:
    rows = []
    for case in CASES:
        status, data, ms, msg = send_raw(port, case)
        rows.append({"input": case.name, "expected": case.expect, "status": status, "ms": round(ms, 1),
                     "answer": msg, "verdict": verdict(case, status, data), "known_bug": case.known_bug})
    return rows


# --- overload, deadline, shutdown against a real server -----------------------------------

def _post_many(port: int, bodies: list[bytes], timeout_s: float = 120.0) -> list[int]:
    """Statuses of len(bodies) requests sent at once, one connection each
    (0 for a transport error)."""
    import asyncio

    import httpx

    async def burst() -> list[int]:
        limits = httpx.Limits(max_connections=len(bodies), max_keepalive_connections=0)
        async with httpx.AsyncClient(limits=limits, timeout=timeout_s) as client:
            async def one(body: bytes) -> int:
                try:
                    r = await client.post(f"http://127.0.0.1:{port}/plan", content=body,
                                          headers={"content-type": "application/json"})
                    return r.status_code
                except httpx.HTTPError:
                    return 0
            return list(await asyncio.gather(*(one(b) for b in bodies)))

    return asyncio.run(burst())


def overload(store: Path, model: str, queue_rows: int = 16, burst_factor: int = 10, steps: int = 20) -> dict:
    """A burst of burst_factor x the queue capacity (in requests of one row) at once."""
    import httpx

    env = {"GENPLANNER_MAX_QUEUE_ROWS": str(queue_rows), "GENPLANNER_MAX_BATCH_ROWS": "4",
           "GENPLANNER_MAX_SAMPLES": "1", "GENPLANNER_MAX_STEPS": str(max(steps, 20))}
    with Server(store, env, name="overload") as srv:
        body = plan(model=model, steps=steps)
        normal = httpx.post(srv.url + "/plan", content=body, headers={"content-type": "application/json"},
                            timeout=60)
        before = srv.rss_mb()
        t0 = time.perf_counter()
        statuses = _post_many(srv.port, [body] * (burst_factor * queue_rows))
        burst_s = time.perf_counter() - t0
        after = srv.rss_mb()
        t1 = time.perf_counter()
        again = httpx.post(srv.url + "/plan", content=body, headers={"content-type": "application/json"},
                           timeout=60)
        m = scrape(srv.url)
    counts = {str(s): statuses.count(s) for s in sorted(set(statuses))}
    ok = (set(statuses) <= {200, 503} and counts.get("503", 0) > 0 and counts.get("200", 0) >= 1
          and max(after["rss"] - before["rss"], after["peak"] - before["peak"]) < RSS_GROWTH_LIMIT_MB)
    return {"queue_rows": queue_rows, "burst": len(statuses), "statuses": counts, "burst_s": round(burst_s, 2),
            "rss_mb_before": round(before["rss"], 1), "rss_mb_after": round(after["rss"], 1),
            "rss_mb_peak_before": round(before["peak"], 1), "rss_mb_peak": round(after["peak"], 1),
            "normal_before": normal.status_code,
            "normal_after": again.status_code, "normal_after_ms": round(1000 * (time.perf_counter() - t1), 1),
            "queue_rows_after": m.get(("genplanner_queue_rows", ()), None),
            "as_expected": ok and again.status_code == 200}


def deadline(store: Path, model: str) -> dict:
    """A request whose deadline passes while others hold the worker -> 504."""
    import httpx

    with Server(store, {"GENPLANNER_MAX_BATCH_ROWS": "1"}, name="deadline") as srv:
        slow = [plan(model=model, steps=50, seed=i) for i in range(4)]
        holder = threading.Thread(target=_post_many, args=(srv.port, slow))
        holder.start()
        time.sleep(0.2)
        r = httpx.post(srv.url + "/plan", content=plan(model=model, timeout_ms=50),
                       headers={"content-type": "application/json"}, timeout=60)
        holder.join()
        m = scrape(srv.url)
    dropped = sum(v for (name, labels), v in m.items()
                  if name == "genplanner_dropped_rows_total" and ("reason", "deadline") in labels)
    return {"status": r.status_code, "type": (r.json().get("error") or {}).get("type"),
            "rows_dropped_deadline": dropped, "as_expected": r.status_code == 504}


def shutdown_under_load(store: Path, model: str, n: int = 16) -> dict:
    """SIGTERM while n requests are in flight: each of them completes (200)."""
    with Server(store, {"GENPLANNER_MAX_BATCH_ROWS": "8"}, name="shutdown") as srv:
        results: list[int] = []
        bodies = [plan(model=model, steps=50, seed=i) for i in range(n)]
        sender = threading.Thread(target=lambda: results.extend(_post_many(srv.port, bodies)))
        sender.start()
        end = time.monotonic() + 30
        rows = 0
        while time.monotonic() < end:  # every request accepted (queued or active) before SIGTERM
            m = scrape(srv.url)
            rows = m.get(("genplanner_queue_rows", ()), 0) + m.get(("genplanner_active_rows", ()), 0)
            if rows >= n:
                break
            time.sleep(0.01)
        t0 = time.perf_counter()
        srv.terminate()
        sender.join()
        code = srv.proc.wait(timeout=120)
        exit_s = time.perf_counter() - t0
        try:  # after shutdown nothing listens any more
            late = send_raw(srv.port, CASES[0], timeout_s=5)[0]
        except OSError:
            late = "refused"
    counts = {str(s): results.count(s) for s in sorted(set(results))}
    return {"in_flight": n, "rows_seen_before_sigterm": int(rows), "statuses": counts, "exit_code": code,
            "exit_s": round(exit_s, 2), "after_exit": late,
            "as_expected": counts == {"200": n} and code in CLEAN_EXIT}


# --- the table ----------------------------------------------------------------------------

def served_runtime(port: int, model: str) -> str:
    """What runs ``model``'s nets in the server on ``port`` (its card in GET /models)."""
    import urllib.request
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/models", timeout=30) as r:
        cards = json.loads(r.read())["models"]
    return next((c.get("runtime", "?") for c in cards if c["name"] == model), "?")


def collect(store: Path, model_kind: str = "flow") -> dict:
    """Every case against one real server, then the overload, deadline and shutdown runs."""
    cards = store_cards(store)
    small = min((c["grid_size"], n) for n, c in cards.items()
                if c.get("kind") == model_kind and c.get("conditioning", "all") == "all")[1]
    sub = subset_store(store, [small])
    try:
        with Server(sub, name="hostile") as srv:
            rows = run_cases(srv.port)
            runtime = served_runtime(srv.port, small)
        return {"model": small, "runtime": runtime, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "cases": rows, "overload": overload(sub, small),
                "deadline": deadline(sub, small), "shutdown": shutdown_under_load(sub, small)}
    finally:
        shutil.rmtree(sub, ignore_errors=True)  # symlinks only


def markdown(res: dict) -> str:
    out = [f"Sent over raw loopback sockets to `python -m service` (default settings, model `{res['model']}` "
           f"on {res.get('runtime', '?')}, {res.get('date', '?')}); "
           "expected statuses are asserted in `tests/robustness/test_hostile_inputs.py` against the ASGI app.", "",
           "| input | expected | got | ms | answer | verdict |", "|---|---|---|---|---|---|"]
    for r in res["cases"]:
        answer = r["answer"].replace("|", "\\|")
        out.append(f"| {r['input']} | {r['expected']} | {r['status']} | {r['ms']} | {answer} | {r['verdict']} |")
    bugs = [r for r in res["cases"] if r["known_bug"] and r["status"] != r["expected"]]
    for r in bugs:
        out.append(f"\n**BUG** ({r['input']}): {r['known_bug']}.")
    o, d, s = res["overload"], res["deadline"], res["shutdown"]
    out += ["", "| scenario | result | verdict |", "|---|---|---|",
            f"| burst of {o['burst']} one-row requests at once, queue capacity {o['queue_rows']} rows "
            f"(10x) | statuses {o['statuses']} in {o['burst_s']} s; server RSS {o['rss_mb_before']} -> "
            f"{o['rss_mb_after']} MiB (peak {o['rss_mb_peak_before']} -> {o['rss_mb_peak']}; "
            f"limit +{RSS_GROWTH_LIMIT_MB}); "
            f"queue rows after: {o['queue_rows_after']:g}; "
            f"next normal request: {o['normal_after']} in {o['normal_after_ms']} ms | "
            f"{'as expected' if o['as_expected'] else '**unexpected**'} |",
            f"| a request with timeout_ms=50 behind 4 requests of 50 steps (batching off) | {d['status']} "
            f"({d['type']}); rows dropped for the deadline: {d['rows_dropped_deadline']:g} | "
            f"{'as expected' if d['as_expected'] else '**unexpected**'} |",
            f"| SIGTERM with {s['in_flight']} requests in flight (50 steps each) | statuses {s['statuses']}; "
            f"exit code {s['exit_code']} after {s['exit_s']} s (-15: uvicorn re-raises SIGTERM after its graceful "
            f"shutdown); a new connection afterwards: {s['after_exit']} | "
            f"{'as expected' if s['as_expected'] else '**unexpected**'} |"]
    return "\n".join(out)


BEGIN, END = "<!-- hostile-inputs:begin -->", "<!-- hostile-inputs:end -->"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--store", type=Path, default=ROOT / "model_store")
    p.add_argument("--update-doc", action="store_true", help="rewrite the table in docs/benchmarks.md")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    res = collect(args.store)
    if not emit_section(markdown(res), res, args.json, args.update_doc, BEGIN, END, "hostile-inputs"):
        return 1
    return 0 if all(r["verdict"] == "as expected" for r in res["cases"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
