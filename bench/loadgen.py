"""Closed-loop HTTP load generator, run in its own process (httpx, asyncio).

``python bench/loadgen.py SPEC.json`` prints one JSON result line.  SPEC:

    {"url": "http://127.0.0.1:PORT/plan", "bodies_b64": [...], "content_type": "application/json",
     "headers": {}, "clients": 32, "duration_s": 15, "warmup_s": 2, "max_warmup_s": 60,
     "max_requests": 100000, "timeout_s": 300}

``clients`` tasks each send one request, wait for the answer, send the next
(body i of the pool, round robin).  Bounded in time and count: issuing stops at
the end of the window or after ``max_requests``; requests still in flight then
are cancelled (the server drops their rows), so a run never outlives its bound
by more than one request.

Measurement window: it opens after ``warmup_s`` *and* once every client has
had an answer (so the first wave's ramp of latencies is not counted), but at
the latest after ``max_warmup_s``; it lasts ``duration_s``.  Throughput is
the answers that arrived in the window over its length; latencies are those of
the answers that arrived in the window.  Loopback only: the URL must be
127.0.0.1 / localhost.

With ``"metrics_model": NAME`` in SPEC, the server's ``/metrics`` (same host)
is read when the window opens and when it closes, and the result carries
``window_rows`` / ``window_calls``: the rows and model calls of that model's
batches inside the window (from ``genplanner_batch_rows``).  Rows advance one
sampler step each, so rows / (steps x K) / window is the plan rate at step
granularity: at 48x48 a batch of 60 plans finishes all at once every ~4 s, and
counting answers in a 10 s window then reads 2 or 3 bursts.
"""
from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import ssl
import sys
import time
from urllib.parse import urlsplit

import httpx

BATCH_ROWS = "genplanner_batch_rows"


async def batch_counters(client: httpx.AsyncClient, url: str, model: str) -> tuple[float, float] | None:
    """(rows, calls) so far of ``model``'s batches, from the server's /metrics."""
    from prometheus_client.parser import text_string_to_metric_families

    try:
        r = await client.get(url)
    except httpx.HTTPError:
        return None
    rows = calls = None
    for fam in text_string_to_metric_families(r.text):
        for smp in fam.samples:
            if smp.labels.get("model") == model:
                if smp.name == BATCH_ROWS + "_sum":
                    rows = smp.value
                elif smp.name == BATCH_ROWS + "_count":
                    calls = smp.value
    return None if rows is None or calls is None else (rows, calls)


async def run(spec: dict) -> dict:
    host = urlsplit(spec["url"]).hostname
    if host not in ("127.0.0.1", "localhost", "::1"):
        raise SystemExit(f"loadgen talks to loopback only, not {host!r}")
    bodies = [base64.b64decode(b) for b in spec["bodies_b64"]]
    clients = int(spec["clients"])
    duration, warmup = float(spec["duration_s"]), float(spec.get("warmup_s", 1.0))
    max_warmup, max_requests = float(spec.get("max_warmup_s", 60.0)), int(spec.get("max_requests", 10**9))
    headers = {"content-type": spec.get("content_type", "application/json"), **spec.get("headers", {})}
    records: list[tuple[float, float, int, dict | None]] = []  # (start, end, status, timing)
    errors: dict[str, int] = {}
    answered: set[int] = set()
    state = {"issued": 0, "window": None, "stop": False}
    t0, cpu_start = time.monotonic(), time.process_time()
    # one single-connection client per worker: a closed-loop client needs no pool, and
    # httpx's shared pool costs O(connections) CPU per request (at 128 clients the
    # load generator then used a whole core by itself, measured)
    limits = httpx.Limits(max_connections=1, max_keepalive_connections=1)
    timeout = float(spec.get("timeout_s", 300))
    tls = ssl.create_default_context()  # plain http here; one context instead of one per client
    parts = urlsplit(spec["url"])
    metrics_url = f"{parts.scheme}://{parts.netloc}/metrics"
    metrics_model = spec.get("metrics_model")
    counters: dict[str, tuple[float, float] | None] = {}

    async with contextlib.AsyncExitStack() as stack:
        pool = [await stack.enter_async_context(httpx.AsyncClient(limits=limits, timeout=timeout, verify=tls))
                for _ in range(clients)]
        scraper = await stack.enter_async_context(httpx.AsyncClient(limits=limits, timeout=30, verify=tls))

        async def read_counters(key: str) -> None:
            if metrics_model:
                got = await batch_counters(scraper, metrics_url, metrics_model)
                counters[key] = None if got is None else (*got, time.monotonic())

        async def worker(w: int) -> None:
            client = pool[w]
            j = 0
            while not state["stop"] and state["issued"] < max_requests:
                state["issued"] += 1
                body = bodies[(w + j * clients) % len(bodies)]
                j += 1
                start = time.monotonic()
                try:
                    r = await client.post(spec["url"], content=body, headers=headers)
                except httpx.HTTPError as exc:
                    errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1
                    continue
                timing = None
                if r.status_code == 200 and r.headers.get("content-type", "").startswith("application/json"):
                    data = r.json()
                    timing = dict(data.get("timing_ms", {}), validity=data.get("validity"),
                                  single_path=data.get("single_path"), drawn=data.get("drawn"))
                records.append((start, time.monotonic(), r.status_code, timing))
                answered.add(w)

        async def clock() -> None:
            while True:
                now = time.monotonic()
                if state["window"] is None and now - t0 >= warmup and (
                        len(answered) == clients or now - t0 >= max_warmup):
                    await read_counters("open")
                    now = time.monotonic()
                    state["window"] = (now, now + duration)
                    state["cpu0"] = time.process_time()
                if state["window"] is not None and now >= state["window"][1]:
                    state["stop"] = True
                    state["cpu1"] = time.process_time()
                    await read_counters("close")
                    return
                if state["issued"] >= max_requests and state["window"] is None:
                    state["window"] = (now, now)  # count-bounded before the window opened
                await asyncio.sleep(0.01)

        tasks = [asyncio.create_task(worker(w)) for w in range(clients)]
        ticker = asyncio.create_task(clock())
        await asyncio.wait(tasks + [ticker], return_when=asyncio.FIRST_COMPLETED)
        while not ticker.done() and not all(t.done() for t in tasks):
            await asyncio.sleep(0.01)
        end_of_issue, cpu_end = time.monotonic(), time.process_time()
        ticker.cancel()
        for t in tasks:  # requests in flight at the end: drop them (the server drops their rows)
            t.cancel()
        await asyncio.gather(*tasks, ticker, return_exceptions=True)

    w0, w1 = state["window"] or (t0, end_of_issue)
    w1 = min(w1, end_of_issue)
    if w1 - w0 < 1e-3:  # count-bounded before the window opened: use the whole run
        w0, w1 = t0, end_of_issue
        state["cpu0"], state["cpu1"] = cpu_start, cpu_end
    inside = [r for r in records if w0 <= r[1] <= w1]
    ok = [r for r in inside if r[2] == 200]
    lat = [1000 * (r[1] - r[0]) for r in ok]
    timings = [r[3] for r in ok if r[3]]
    status: dict[str, int] = {}
    for r in records:
        status[str(r[2])] = status.get(str(r[2]), 0) + 1

    def mean(key):
        vals = [t[key] for t in timings if isinstance(t.get(key), (int, float))]
        return sum(vals) / len(vals) if vals else None

    opened, closed = counters.get("open"), counters.get("close")
    window_rows = window_calls = rows_s = None
    if opened and closed:
        window_rows, window_calls = closed[0] - opened[0], closed[1] - opened[1]
        rows_s = closed[2] - w0  # the window opened right after the first read
    return {"clients": clients, "issued": state["issued"], "answered": len(records), "status": status,
            "errors": errors, "window_s": w1 - w0, "ok_in_window": len(ok),
            "throughput_rps": len(ok) / (w1 - w0) if w1 > w0 else None,
            "latencies_ms": sorted(lat),
            "server_ms": {"queue": mean("queue"), "compute": mean("compute"), "total": mean("total")},
            "valid_fraction": (sum(bool(t.get("validity")) for t in timings) / len(timings)) if timings else None,
            "single_path_fraction": (sum(bool(t.get("single_path")) for t in timings) / len(timings))
            if timings else None,
            "drawn_mean": mean("drawn"),
            "window_rows": window_rows, "window_calls": window_calls, "window_rows_s": rows_s,
            "steady": len(answered) == clients, "wall_s": time.monotonic() - t0,
            # the load generator's own CPU seconds inside the window (it shares the CPUs with the server)
            "cpu_window_s": state.get("cpu1", cpu_end) - state.get("cpu0", cpu_start)}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    with open(argv[0]) as f:
        spec = json.load(f)
    print(json.dumps(asyncio.run(run(spec))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
