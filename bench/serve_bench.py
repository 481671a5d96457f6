"""Serving benchmark: real uvicorn servers, a load generator in its own process.

    python -m bench.serve_bench                 # the full run -> docs/benchmarks.md, bench/results.json
    python -m bench.serve_bench --quick         # a smoke run (16x16, a few seconds per setting) -> a temp dir
    python -m bench.serve_bench --sizes 48 16 --duration 20 --clients 1 8 32 128 --ks 1 4 8

What it measures (issue 5), all in one run on one machine:

1. plans/s and p50/p95/p99 latency at 1, 8, 32, 128 concurrent closed-loop
   clients for FlowPlanner (10 Euler steps) and DiffPlanner (10 DDIM steps) at
   each size, against two servers started side by side from the same store:
   step-level batching on (``GENPLANNER_MAX_BATCH_ROWS=64``) and off (``=1``);
   runs alternate between them, so drift in the machine's load hits both;
2. the compute floor: FLOPs per network call (counted with
   ``torch.utils.flop_counter.FlopCounterMode`` on the TorchScript module), the
   raw sampler-step time at batch 1..64 and at the batch sizes the batcher
   formed (from ``genplanner_batch_rows``), and the served throughput at 128
   clients over the raw batched throughput at the batch the server formed;
3. best-of-K (K = 1, 4, 8) throughput, latency and validity;
4. A* (``genplanner.astar``) on the same mazes, and the other per-request CPU
   work of the service (grid parsing, scoring, JSON), in µs;
5. the hostile inputs, overload, deadline and shutdown table (bench.hostile_inputs);
6. how close that is to the machine (issue 67): the fp32 matmul rate
   (``torch.mm`` 2048 x 2048) beside each runtime's GFLOP/s per batch size; the
   single-client p50 on each runtime (``GENPLANNER_RUNTIME``: the main servers
   run the first of ``--runtimes``, one more batching-on server per other
   runtime); the served batching gain on vs off beside the raw model's own gain
   between batch 1 and the batch the server formed; and the verified preset
   (``--preset``: early-stopped best-of-K, ``genplanner.early_stop``) beside
   the default request, single client: compute per plan and p50.

Sizes: for each ``--sizes`` entry the model of that size, else the largest of
the kind below it (the report says which).  Mazes: the Table-1 eval
distribution of each model's size (``training.data``), the same for every setting.
"""
from __future__ import annotations

import argparse
import base64
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # `python bench/serve_bench.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import hostile_inputs, op_profile  # noqa: E402
from bench.common import (ROOT, Server, histogram_delta, machine, maze_pool, percentile, pick_model,  # noqa: E402
                          plan_body, scrape, store_cards, subset_store, wait_idle)
from genplanner.runtimes import CACHE_DIR, DEFAULT_RUNTIME, RUNTIMES, cpu_features  # noqa: E402

BATCH_ON, BATCH_OFF = 64, 1
TARGET_RATIO, TARGET_P99_X, TARGET_FLOOR = 4.0, 2.0, 0.80
# issue 67: default runtime p50 / torchscript p50; best raw GFLOP/s / matmul; served gain / raw gain;
# the preset's compute per plan and p50 over the default request's
TARGET_RUNTIME_P50, TARGET_MATMUL, TARGET_GAIN, TARGET_PRESET = 0.6, 0.90, 0.8, 0.25
PRESET = "model=flow-48-1step samples=16 early_stop=true"  # the verified preset (docs/benchmarks.md)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="GenPlanner serving benchmark (writes docs/benchmarks.md)")
    p.add_argument("--quick", action="store_true", help="smoke run: 16x16, clients 1 8, K 1 4, ~2 s per setting; "
                   "writes to a temp dir unless --out/--json are given")
    p.add_argument("--sizes", type=int, nargs="+", help="grid sizes (default 48 16; quick: 16)")
    p.add_argument("--clients", type=int, nargs="+", help="concurrent clients (default 1 8 32 128)")
    p.add_argument("--ks", type=int, nargs="+", help="best-of-K values (default 1 4 8)")
    p.add_argument("--k-clients", type=int, nargs="+", help="clients for the best-of-K runs (default 8 32)")
    p.add_argument("--kinds", nargs="+", default=["flow", "diff"], choices=["flow", "diff"])
    p.add_argument("--steps", type=int, default=10, help="sampler steps per plan")
    p.add_argument("--duration", type=float, help="measurement window per setting, s (default 15; quick 2)")
    p.add_argument("--warmup", type=float, help="minimum warm-up per setting, s (default 2; quick 0.5)")
    p.add_argument("--max-warmup", type=float, help="warm-up cap, s (default 90; quick 10)")
    p.add_argument("--max-requests", type=int, help="requests per setting at most (default 20000; quick 60)")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="torch threads of each server")
    p.add_argument("--max-wait-ms", type=float, help="GENPLANNER_MAX_WAIT_MS of both servers (default: the "
                   "service's default, 2)")
    p.add_argument("--mazes", type=int, default=64, help="maze pool per size")
    p.add_argument("--store", type=Path, default=ROOT / "model_store")
    p.add_argument("--out", type=Path, help="markdown report (default docs/benchmarks.md)")
    p.add_argument("--json", type=Path, help="results (default bench/results.json)")
    p.add_argument("--no-hostile", action="store_true", help="skip the hostile-inputs / overload table")
    p.add_argument("--no-op-profile", action="store_true", help="skip ONNX Runtime's per-node profile")
    p.add_argument("--runtimes", nargs="+", choices=RUNTIMES, default=[DEFAULT_RUNTIME, "torchscript"],
                   help="GENPLANNER_RUNTIME of the main (on / off) servers first, then the runtimes compared at "
                        "1 client and in the raw floor (default: %(default)s)")
    p.add_argument("--preset", default=PRESET, help="the verified preset's request options, 'key=value ...' "
                   "('none' to skip; default: %(default)r)")
    a = p.parse_args(argv)
    a.argv = list(sys.argv[1:] if argv is None else argv)
    q = a.quick
    a.sizes = a.sizes or ([16] if q else [48, 16])
    a.clients = a.clients or ([1, 8] if q else [1, 8, 32, 128])
    a.ks = a.ks or ([1, 4] if q else [1, 4, 8])
    a.k_clients = a.k_clients or ([8] if q else [8, 32])
    a.duration = a.duration if a.duration is not None else (2.0 if q else 15.0)
    a.warmup = a.warmup if a.warmup is not None else (0.5 if q else 2.0)
    a.max_warmup = a.max_warmup if a.max_warmup is not None else (10.0 if q else 90.0)
    a.max_requests = a.max_requests or (60 if q else 20000)
    if q:
        a.mazes = min(a.mazes, 16)
    tmp = Path(tempfile.gettempdir()) / "genplanner_bench_quick"
    a.out = a.out or (tmp / "benchmarks.md" if q else ROOT / "docs" / "benchmarks.md")
    a.json = a.json or (tmp / "results.json" if q else ROOT / "bench" / "results.json")
    return a


# --- load runs ----------------------------------------------------------------------

def run_load(server: Server, model: str, bodies: list[bytes], clients: int, args) -> dict:
    """One closed-loop run by bench/loadgen.py in its own process, with the
    server's batch and model-call histograms over the run."""
    spec = {"url": server.url + "/plan", "bodies_b64": [base64.b64encode(b).decode() for b in bodies],
            "clients": clients, "duration_s": args.duration, "warmup_s": args.warmup,
            "max_warmup_s": args.max_warmup, "max_requests": args.max_requests, "timeout_s": 600,
            "metrics_model": model}
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(spec, f)
    before = scrape(server.url)
    cpu0, kids0 = server.cpu_seconds(), resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        out = subprocess.run([sys.executable, str(ROOT / "bench" / "loadgen.py"), f.name], capture_output=True,
                             text=True, timeout=args.max_warmup + args.duration + 900, cwd=ROOT)
    finally:
        os.unlink(f.name)
    cpu1, kids1 = server.cpu_seconds(), resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"loadgen failed:\n{out.stderr[-3000:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    # where the 2 CPUs went during the run (the loadgen shares them with the server)
    res["cpu_s"] = {"server": None if cpu0 is None or cpu1 is None else round(cpu1 - cpu0, 2),
                    "loadgen": round(kids1.ru_utime + kids1.ru_stime - kids0.ru_utime - kids0.ru_stime, 2)}
    wait_idle(server.url)  # requests cut off at the end leave rows to drop
    after = scrape(server.url)
    lat = res.pop("latencies_ms")
    res["latency_ms"] = {f"p{q}": percentile(lat, q) for q in (50, 95, 99)}
    res["latency_ms"]["mean"] = statistics.fmean(lat) if lat else None
    res["batch_rows"] = histogram_delta(before, after, "genplanner_batch_rows", model)
    res["model_call_s"] = histogram_delta(before, after, "genplanner_model_call_duration_seconds", model)
    return res


def _rel(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def fmt(v, digits: int = 1, none: str = "-") -> str:
    if v is None:
        return none
    if isinstance(v, float) and (v != v):
        return none
    return f"{v:,.{digits}f}"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# --- the floor: FLOPs and raw model-call time ----------------------------------------

def parse_options(text: str | None) -> dict | None:
    """'model=flow-48 samples=16 early_stop=true' -> request options (ints and booleans typed); None for 'none'."""
    if not text or text.strip().lower() == "none":
        return None
    out = {}
    for item in text.split():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--preset: {item!r} is not key=value")
        out[key] = {"true": True, "false": False}.get(value.lower(), int(value) if value.isdigit() else value)
    if "model" not in out:
        raise SystemExit(f"--preset must name its model, got {text!r}")
    return out


def planner_flops(store: Path, name: str, card: dict) -> int:
    """FLOPs of one network call (batch 1) of the planner as the service loads it."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from genplanner import selfcond
    from genplanner.guidance import load_planner

    module, card = load_planner(store / f"{name}.pt", card)
    n = int(card["grid_size"])
    cond = selfcond.input_for(module, torch.zeros(1, 3, n, n))
    with torch.inference_mode(), FlopCounterMode(display=False) as fc:
        module(torch.randn(1, 1, n, n), torch.ones(1), cond)
    return int(fc.get_total_flops())


def matmul_rate(threads: int, n: int = 2048, min_time_s: float = 2.0) -> float:
    """The fp32 matmul rate of this machine, GFLOP/s: the median of ``torch.mm``
    of two n x n float32 matrices (2 n^3 FLOPs) on ``threads`` threads."""
    import torch

    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(2):
        torch.mm(a, b)
    times, end = [], time.perf_counter() + min_time_s
    while len(times) < 5 or time.perf_counter() < end:
        t0 = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - t0)
    return 2 * n ** 3 / statistics.median(times) / 1e9


def raw_floor(store: Path, name: str, card: dict, steps: int, batches: list[int], threads: int,
              mazes, min_time_s: float, runtime: str = "torchscript", cache_dir: Path | None = None) -> dict:
    """FLOPs per call and the median time of one sampler step (the work of one
    batched model call in the server) at each batch size, in this process, of
    the planner as the service runs a run of ``steps`` (guided where it guides such runs) on
    ``runtime`` (``genplanner.runtimes``)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from genplanner import runtimes, selfcond
    from genplanner.guidance import load_planner
    from genplanner.samplers import SAMPLERS

    # as the service runs them: torch on 1 thread beside ONNX Runtime's pool (service.app)
    torch.set_num_threads(1 if runtime != "torchscript" else threads)
    pt = store / f"{name}.pt"
    scripted, card = load_planner(pt, card)
    guide = card.get("guidance")
    done = runtimes.convert(scripted, runtime, int(card["grid_size"]), threads, pt,
                            pt.parent / guide["guide"] if guide else None, cache_dir, card)
    module = done.module
    if hasattr(module, "for_steps"):  # a guided planner guides runs of min_steps and more only
        module, scripted = module.for_steps(steps), scripted.for_steps(steps)
    sampler = SAMPLERS[card["kind"]]
    n = int(card["grid_size"])
    conds = selfcond.input_for(module, torch.stack([torch.from_numpy(m.padded(n, n).condition()) for m in mazes]))
    sched = sampler.schedule(steps)
    out = {"grid_size": n, "params": card.get("parameters"), "threads": threads, "step_ms": {},
           "runtime": done.runtime, "runtime_note": done.fallback}
    with torch.inference_mode():
        x1 = torch.randn(1, 1, n, n)
        with FlopCounterMode(display=False) as fc:  # counted on the TorchScript planner: the same maths
            scripted(x1, sched[:1], conds[:1])
        out["flops_per_row"] = int(fc.get_total_flops())
        for b in sorted(set(batches)):
            cond = conds[torch.arange(b) % len(conds)]
            x = torch.randn(b, 1, n, n)
            t, t_next = sched[:1].expand(b), sched[1:2].expand(b)
            for _ in range(3):  # TorchScript profiles the first calls of a shape; ONNX Runtime plans its memory
                sampler.step(module, x, cond, t, t_next)
            times, t_end = [], time.perf_counter() + min_time_s
            while len(times) < 3 or time.perf_counter() < t_end:
                t0 = time.perf_counter()
                sampler.step(module, x, cond, t, t_next)
                times.append(time.perf_counter() - t0)
                if len(times) >= 200:
                    break
            out["step_ms"][str(b)] = 1000 * statistics.median(times)
    out["rows_per_s"] = {b: int(b) / (ms / 1000) for b, ms in out["step_ms"].items()}
    out["plans_per_s"] = {b: r / steps for b, r in out["rows_per_s"].items()}  # K = 1
    out["gflops_per_s"] = {b: out["flops_per_row"] * r / 1e9 for b, r in out["rows_per_s"].items()}
    return out


def cpu_work_us(mazes, reps: int = 3) -> dict:
    """µs per maze of the service's CPU work besides the network: A* (which the
    planner runs once per request for the reference length), grid parsing,
    scoring a candidate (evaluate_plan, which runs A* inside P) and the answer's JSON."""
    import numpy as np

    from genplanner import codec
    from genplanner.astar import astar, route_mask
    from genplanner.metrics import evaluate_plan

    def per_maze(fn) -> float:
        best = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            for m in mazes:
                fn(m)
            best = min(best, (time.perf_counter() - t0) / len(mazes))
        return 1e6 * best

    routes = {id(m): astar(m.walls, m.start, m.goal) for m in mazes}
    outputs = {id(m): np.where(route_mask(routes[id(m)], m.shape), 1.0, -1.0) for m in mazes}
    grids = {id(m): codec.format_grid(m) for m in mazes}
    lengths = [len(r) - 1 for r in routes.values()]
    return {
        "astar": per_maze(lambda m: astar(m.walls, m.start, m.goal)),
        "parse_grid": per_maze(lambda m: codec.parse_grid(grids[id(m)])),
        "evaluate_plan": per_maze(lambda m: evaluate_plan(m, outputs[id(m)], len(routes[id(m)]) - 1)),
        "response_json": per_maze(lambda m: json.dumps({"path_mask": codec.format_grid(m, outputs[id(m)]),
                                                        "path": [list(c) for c in routes[id(m)]]})),
        "mean_shortest_length": statistics.fmean(lengths),
    }


# --- the run ---------------------------------------------------------------------------

def main(argv=None) -> int:
    args = parse_args(argv)
    t_start = time.time()
    info = machine()
    cards = store_cards(args.store)
    chosen, notes = [], []
    for kind in args.kinds:
        for size in args.sizes:
            name, note = pick_model(cards, kind, size)
            notes.append(note)
            if name and name not in chosen:
                chosen.append(name)
    if not chosen:
        print("no model of the requested kinds in", args.store, file=sys.stderr)
        return 1
    for n in notes:
        log(n)
    preset = parse_options(args.preset)
    extra = [preset["model"]] if preset and preset["model"] in cards and preset["model"] not in chosen else []
    store = subset_store(args.store, chosen + extra)
    try:
        return _run(args, info, cards, chosen, notes, store, t_start)
    finally:
        shutil.rmtree(store, ignore_errors=True)  # symlinks only


def _run(args, info, cards, chosen, notes, store, t_start) -> int:
    preset = parse_options(args.preset)
    pools = {int(cards[n]["grid_size"]): None for n in chosen}
    for size in pools:
        pools[size] = maze_pool(size, args.mazes)
    results = {"machine": info, "command": "python -m bench.serve_bench " + " ".join(args.argv),
               "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
               "model_notes": notes, "models": {}, "load": [], "best_of_k": [], "floor": {}, "cpu_work_us": {},
               "runtime_p50": [], "floors": {}, "preset": None}
    for n in chosen:
        c = cards[n]
        results["models"][n] = {"kind": c["kind"], "grid_size": c["grid_size"], "sampler": c.get("sampler"),
                                "parameters": c.get("parameters"),
                                "training_steps": (c.get("training") or {}).get("steps"),
                                "eval": {k: (c.get("eval") or {}).get(k) for k in ("validity", "single_path", "steps")}}
    common_env = {"GENPLANNER_THREADS": str(args.threads), "GENPLANNER_MAX_QUEUE_ROWS": "8192",
                  "GENPLANNER_REQUEST_TIMEOUT_MS": "600000", "GENPLANNER_MAX_SAMPLES": str(max(16, *args.ks)),
                  "GENPLANNER_MAX_STEPS": str(max(50, args.steps))}
    if args.max_wait_ms is not None:
        common_env["GENPLANNER_MAX_WAIT_MS"] = str(args.max_wait_ms)
    # converted nets are cached by the .pt's sha256: the store's own cache serves the subset store
    cache = args.store / CACHE_DIR
    common_env.update(GENPLANNER_RUNTIME_CACHE=str(cache), GENPLANNER_RUNTIME=args.runtimes[0])
    on = Server(store, dict(common_env, GENPLANNER_MAX_BATCH_ROWS=str(BATCH_ON)), name="batching-on")
    off = Server(store, dict(common_env, GENPLANNER_MAX_BATCH_ROWS=str(BATCH_OFF)), name="batching-off")
    refs = {rt: Server(store, dict(common_env, GENPLANNER_MAX_BATCH_ROWS=str(BATCH_ON), GENPLANNER_RUNTIME=rt),
                       name=f"runtime-{rt}") for rt in dict.fromkeys(args.runtimes[1:]) if rt != args.runtimes[0]}
    try:
        log(f"starting the servers ({args.runtimes[0]} batching on / off; {', '.join(refs) or 'no other runtime'})")
        t0 = time.monotonic()
        on.start()
        results["startup_s"] = {args.runtimes[0]: round(time.monotonic() - t0, 1)}
        off.start()
        for rt, srv in refs.items():
            t0 = time.monotonic()
            srv.start()
            results["startup_s"][rt] = round(time.monotonic() - t0, 1)
        for name in chosen:
            size = int(cards[name]["grid_size"])
            bodies = [plan_body(m, name, args.steps, 1, i) for i, m in enumerate(pools[size])]
            for i, c in enumerate(args.clients):  # on/off, then off/on: the order does not favour one
                for label, srv in ((("on", on), ("off", off)) if i % 2 == 0 else (("off", off), ("on", on))):
                    log(f"{name}: {c} clients, batching {label}")
                    r = run_load(srv, name, bodies, c, args)
                    r.update(model=name, batching=label, samples=1, steps=args.steps)
                    results["load"].append(r)
                    log(f"  {fmt(plan_rate(r), 2)} plans/s ({fmt(r['throughput_rps'], 2)} answers/s), p50 {fmt(r['latency_ms']['p50'])} ms, "
                        f"p99 {fmt(r['latency_ms']['p99'])} ms, mean batch {fmt(r['batch_rows']['mean'])}")
            bodies = [plan_body(m, name, args.steps, 1, i) for i, m in enumerate(pools[size])]
            for rt, srv in [(args.runtimes[0], on), *refs.items()]:  # one client on each runtime
                if rt == args.runtimes[0] and 1 in args.clients:
                    r = dict(_load(results, name, "on", 1))
                else:
                    log(f"{name}: 1 client, runtime {rt}")
                    r = run_load(srv, name, bodies, 1, args)
                    r.update(model=name, batching="on", samples=1, steps=args.steps)
                r["runtime"] = rt
                results["runtime_p50"].append(r)
        if preset:
            size = int(cards[preset["model"]]["grid_size"])
            pool = pools.get(size) or maze_pool(size, args.mazes)
            bodies = [json.dumps(dict(json.loads(plan_body(m, preset["model"], 1, 1, i)), **preset)).encode()
                      for i, m in enumerate(pool)]
            log(f"the verified preset {args.preset!r}: 1 client, batching on")
            r = run_load(on, preset["model"], bodies, 1, args)
            r.update(options=preset, grid_size=size)
            results["preset"] = r
            results["preset_flops_per_call"] = planner_flops(store, preset["model"], cards[preset["model"]])
        flows = [n for n in chosen if cards[n]["kind"] == "flow"] or chosen
        kname = max(flows, key=lambda n: cards[n]["grid_size"])
        ksize = int(cards[kname]["grid_size"])
        for k in args.ks:
            bodies = [plan_body(m, kname, args.steps, k, i) for i, m in enumerate(pools[ksize])]
            for c in args.k_clients:
                log(f"{kname}: best-of-{k}, {c} clients, batching on")
                r = run_load(on, kname, bodies, c, args)
                r.update(model=kname, batching="on", samples=k, steps=args.steps)
                results["best_of_k"].append(r)
        results["server_rss_mb"] = {"on": on.rss_mb(), "off": off.rss_mb()}
    finally:
        on.stop()
        off.stop()
        for srv in refs.values():
            srv.stop()

    # the floor, measured with the servers gone (nothing else of ours running)
    for name in chosen:
        size = int(cards[name]["grid_size"])
        formed = [round(r["batch_rows"]["mean"]) for r in results["load"]
                  if r["model"] == name and r["batching"] == "on" and r["batch_rows"]["mean"]]
        batches = ([1, 8, 64] if args.quick else [1, 2, 4, 8, 16, 32, 64]) + formed
        for rt in dict.fromkeys(args.runtimes):
            log(f"{name}: raw model-call time at batch {sorted(set(batches))}, runtime {rt}")
            results["floors"].setdefault(rt, {})[name] = raw_floor(
                store, name, cards[name], args.steps, batches, args.threads, pools[size],
                0.3 if args.quick else 1.5, rt, args.store / CACHE_DIR)
        results["floor"][name] = results["floors"][args.runtimes[0]][name]  # what the servers ran
    log("fp32 matmul rate (torch.mm 2048 x 2048)")
    results["matmul_gflops"] = matmul_rate(args.threads, min_time_s=0.5 if args.quick else 2.0)
    results["cpu_features"] = cpu_features()
    for size, mazes in pools.items():
        results["cpu_work_us"][str(size)] = cpu_work_us(mazes)
    if not args.no_op_profile and "onnxruntime" in args.runtimes:
        batches = [1, 8] if args.quick else [1, 64]
        log(f"ONNX Runtime per-node profile at batch {batches}")
        results["op_profile"] = op_profile.collect(store, [n for n in chosen if cards[n]["kind"] == "flow"] or chosen,
                                                   batches, args.threads,
                                                   16 if args.quick else 128, results["matmul_gflops"],
                                                   args.store / CACHE_DIR)
    if not args.no_hostile:
        log("hostile inputs, overload, deadline, shutdown")
        results["hostile"] = hostile_inputs.collect(args.store)
    results["targets"] = machine_targets(results, args) + targets(results, args)
    results["elapsed_s"] = round(time.time() - t_start, 1)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1, default=str))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report(results, args))
    log(f"wrote {args.out} and {args.json} in {results['elapsed_s']} s")
    for t in results["targets"]:
        log(f"target {t['target']} [{t['model']}]: {t['value']} -> {t['verdict']}")
    return 0


# --- targets and the report ----------------------------------------------------------------

def plan_rate(r: dict) -> float | None:
    """Plans/s of a run at step granularity: the rows its model's batches advanced
    inside the window (loadgen reads /metrics at both ends) / (steps x K) / window.
    Answers arrive in bursts (a batch's plans finish together: every ~4 s at 48x48),
    so answers-in-window / window is only a coarse estimate of the same rate; it
    is the fallback when the counters are missing."""
    if r.get("window_rows") and r.get("window_rows_s"):
        return r["window_rows"] / (r["steps"] * r["samples"]) / r["window_rows_s"]
    return r["throughput_rps"]


def _load(results, model, batching, clients):
    for r in results["load"]:
        if r["model"] == model and r["batching"] == batching and r["clients"] == clients:
            return r
    return None


def served_vs_floor(results, model: str, clients: int) -> dict | None:
    """Served plans/s over the raw batched model throughput at the batch size
    the server formed in that run (steps x one sampler step per plan)."""
    r, fl = _load(results, model, "on", clients), results["floor"].get(model)
    if not r or not fl or not r["batch_rows"]["mean"] or not plan_rate(r):
        return None
    b = str(round(r["batch_rows"]["mean"]))
    raw = fl["plans_per_s"].get(b)
    return {"batch": int(b), "served": plan_rate(r), "raw": raw, "ratio": plan_rate(r) / raw,
            "server_call_ms": 1000 * r["model_call_s"]["mean"] if r["model_call_s"]["mean"] else None,
            "raw_call_ms": fl["step_ms"][b]}


def floor_bounds(results, model: str) -> dict:
    """The same ratios for the raw model calls alone (the compute floor), i.e. what
    the targets would read with a zero-overhead server: ``batching_max`` = best raw
    batch plans/s / batch-1 plans/s; ``latency_min`` = raw step(8) / step(1) (eight
    plans sharing every step vs a lone one).  Not strict bounds: the server's fixed
    per-request overhead can push a measured ratio past them either way."""
    fl = results["floor"].get(model)
    if not fl:
        return {}
    pps, ms = fl["plans_per_s"], fl["step_ms"]
    out = {}
    if "1" in pps:
        out["batching_max"] = max(pps.values()) / pps["1"]
    if "1" in ms and "8" in ms:
        out["latency_min"] = ms["8"] / ms["1"]
    return out


def targets(results, args) -> list[dict]:
    out = []
    for model in results["models"]:
        bounds = floor_bounds(results, model)
        for c in [c for c in args.clients if c >= 32]:
            a, b = _load(results, model, "on", c), _load(results, model, "off", c)
            if a and b and plan_rate(a) and plan_rate(b):
                ratio = plan_rate(a) / plan_rate(b)
                bound = bounds.get("batching_max")
                out.append({"target": f"batching on >= {TARGET_RATIO:g}x off at {c} clients", "model": model,
                            "value": f"{ratio:.2f}x", "verdict": "met" if ratio >= TARGET_RATIO else "not met",
                            "bound": None if bound is None else f"best batch / batch 1 = {bound:.2f}x"})
        one, eight = _load(results, model, "on", 1), _load(results, model, "on", 8)
        if one and eight and one["latency_ms"]["p50"] and eight["latency_ms"]["p99"]:
            x = eight["latency_ms"]["p99"] / one["latency_ms"]["p50"]
            bound = bounds.get("latency_min")
            out.append({"target": f"p99 at 8 clients <= {TARGET_P99_X:g}x p50 at 1 client (batching on)",
                        "model": model, "value": f"{eight['latency_ms']['p99']:.0f} ms / "
                                                 f"{one['latency_ms']['p50']:.0f} ms = {x:.2f}x",
                        "verdict": "met" if x <= TARGET_P99_X else "not met",
                        "bound": None if bound is None else f"step(8) / step(1) = {bound:.2f}x"})
        top = max(args.clients)
        f = served_vs_floor(results, model, top)
        if f:
            out.append({"target": f"served at {top} clients >= {TARGET_FLOOR:.0%} of raw batched model throughput",
                        "model": model, "value": f"{f['served']:.2f} / {f['raw']:.2f} plans/s at batch "
                                                 f"{f['batch']} = {f['ratio']:.0%}",
                        "verdict": "met" if f["ratio"] >= TARGET_FLOOR else "not met"})
    return out


def _runtime_run(results, model: str, runtime: str):
    for r in results.get("runtime_p50", []):
        if r["model"] == model and r["runtime"] == runtime:
            return r
    return None


def batching_gain(results, model: str, clients: int) -> dict | None:
    """Served plans/s batching on / off at ``clients``, beside the raw model's
    plans/s at the batch the server formed / at batch 1 (what a zero-overhead
    server would gain)."""
    a, b, fl = _load(results, model, "on", clients), _load(results, model, "off", clients), results["floor"].get(model)
    if not (a and b and fl and plan_rate(a) and plan_rate(b) and a["batch_rows"]["mean"]):
        return None
    batch = str(round(a["batch_rows"]["mean"]))
    if batch not in fl["plans_per_s"] or "1" not in fl["plans_per_s"]:
        return None
    served, raw = plan_rate(a) / plan_rate(b), fl["plans_per_s"][batch] / fl["plans_per_s"]["1"]
    return {"batch": int(batch), "served": served, "raw": raw, "ratio": served / raw}


def best_rate(fl: dict) -> tuple[str, float]:
    """(batch, GFLOP/s) of the raw floor's best batch."""
    b = max(fl["gflops_per_s"], key=lambda k: fl["gflops_per_s"][k])
    return b, fl["gflops_per_s"][b]


def preset_figures(results, args) -> dict | None:
    """The verified preset beside the default request (1 client, the main runtime):
    compute per plan (candidates drawn x steps x FLOPs per call) and p50."""
    p = results.get("preset")
    if not p or not p.get("latency_ms", {}).get("p50"):
        return None
    opts = p["options"]
    default = next((n for n, c in results["models"].items()  # the default flow model of the preset's grid
                    if c["kind"] == "flow" and int(c["grid_size"]) == p["grid_size"]), None)
    d, fl = _load(results, default, "on", 1), results["floor"].get(default)
    if not d or not fl or not d["latency_ms"]["p50"]:
        return None
    steps = int(opts.get("steps") or 1)
    drawn = p.get("drawn_mean") or opts.get("samples", 1)
    gflop = drawn * steps * results["preset_flops_per_call"] / 1e9
    gflop_default = args.steps * fl["flops_per_row"] / 1e9
    return {"default": default, "drawn": drawn, "calls": drawn * steps, "gflop": gflop,
            "gflop_default": gflop_default, "compute_ratio": gflop / gflop_default,
            "p50": p["latency_ms"]["p50"], "p50_default": d["latency_ms"]["p50"],
            "p50_ratio": p["latency_ms"]["p50"] / d["latency_ms"]["p50"], "valid": p.get("valid_fraction"),
            "single_path": p.get("single_path_fraction"), "answers": p.get("ok_in_window")}


def machine_targets(results, args) -> list[dict]:
    """Issue 67's targets: how close the service comes to the machine."""
    out, main_rt = [], args.runtimes[0]
    mm = results.get("matmul_gflops")
    for model in results["models"]:
        a, b = _runtime_run(results, model, main_rt), _runtime_run(results, model, "torchscript")
        if main_rt != "torchscript" and a and b and a["latency_ms"]["p50"] and b["latency_ms"]["p50"]:
            x = a["latency_ms"]["p50"] / b["latency_ms"]["p50"]
            out.append({"target": f"single-client p50, {args.steps} steps: {main_rt} / torchscript <= "
                                  f"{TARGET_RUNTIME_P50:g}x", "model": model,
                        "value": f"{a['latency_ms']['p50']:.0f} / {b['latency_ms']['p50']:.0f} ms = {x:.2f}x",
                        "verdict": "met" if x <= TARGET_RUNTIME_P50 else "not met"})
        fl = results["floors"].get(main_rt, {}).get(model)
        if fl and mm:
            batch, rate = best_rate(fl)
            out.append({"target": f"raw batched throughput at the best batch >= {TARGET_MATMUL:.0%} of the fp32 "
                                  f"matmul rate ({main_rt})", "model": model,
                        "value": f"{rate:.1f} / {mm:.1f} GFLOP/s at batch {batch} = {rate / mm:.0%}",
                        "verdict": "met" if rate / mm >= TARGET_MATMUL else "not met"})
        for c in [c for c in args.clients if c == 32]:
            g = batching_gain(results, model, c)
            if g:
                out.append({"target": f"served batching gain (on / off) at {c} clients >= {TARGET_GAIN:g}x the raw "
                                      "gain (batch formed / batch 1)", "model": model,
                            "value": f"{g['served']:.2f}x / {g['raw']:.2f}x at batch {g['batch']} = {g['ratio']:.2f}",
                            "verdict": "met" if g["ratio"] >= TARGET_GAIN else "not met"})
    f = preset_figures(results, args)
    if f:
        out.append({"target": f"verified preset: compute per plan <= {TARGET_PRESET:g}x the default's",
                    "model": f"{args.preset}", "value": f"{f['gflop']:.2f} / {f['gflop_default']:.2f} GFLOP "
                                                        f"= {f['compute_ratio']:.2f}x",
                    "verdict": "met" if f["compute_ratio"] <= TARGET_PRESET else "not met"})
        out.append({"target": f"verified preset: single-client p50 <= {TARGET_PRESET:g}x the default's",
                    "model": f"{args.preset}", "value": f"{f['p50']:.0f} / {f['p50_default']:.0f} ms "
                                                        f"= {f['p50_ratio']:.2f}x",
                    "verdict": "met" if f["p50_ratio"] <= TARGET_PRESET else "not met"})
    return out


def machine_report(results, args) -> list[str]:
    """The section on how close the service comes to the machine (issue 67)."""
    mm, feats, main_rt = results.get("matmul_gflops"), results.get("cpu_features") or {}, args.runtimes[0]
    rts = list(dict.fromkeys(args.runtimes))
    L = ["", "## How close to the machine", "",
         f"fp32 matmul rate: **{fmt(mm)} GFLOP/s** (`torch.mm`, 2048 x 2048 float32, {args.threads} threads, median, "
         "in the bench process with the servers stopped). CPU: AVX2 "
         f"{'yes' if feats.get('avx2') else 'no'}, AVX-512 {'yes' if feats.get('avx512') else 'no'}, AMX "
         f"{'yes' if feats.get('amx_bf16') else 'no'}"
         + (" — no AMX, so bf16 matmuls would be emulated: every runtime runs fp32." if not feats.get("amx_bf16")
            else " — AMX: bf16 could win here; not measured by this run, every runtime runs fp32.")
         + " Server start-up to ready: "
         + ", ".join(f"{k} {v:g} s" for k, v in (results.get("startup_s") or {}).items()) + " "
         "(every model of the subset store loaded, converted from the cache and warmed up).", "",
         "Raw sampler steps per runtime (`genplanner.runtimes`, the planner as the service loads it): step ms, "
         "GFLOP/s and the share of the matmul rate.", ""]
    for name in results["models"]:
        fls = {rt: results["floors"].get(rt, {}).get(name) for rt in rts}
        if not all(fls.values()):
            continue
        notes = [f"{rt}: {fl['runtime_note']}" for rt, fl in fls.items() if fl.get("runtime_note")]
        L += [f"### {name}: {fls[rts[0]]['flops_per_row'] / 1e6:,.1f} MFLOP per row per call"
              + (f" ({'; '.join(notes)})" if notes else ""), "",
              "| batch | " + " | ".join(f"{rt} ms | {rt} GFLOP/s | share" for rt in rts) + " |",
              "|---|" + "---|---|---|" * len(rts)]
        for b in sorted(fls[rts[0]]["step_ms"], key=int):
            cells = []
            for rt in rts:
                ms, g = fls[rt]["step_ms"].get(b), fls[rt]["gflops_per_s"].get(b)
                cells += [fmt(ms, 2), fmt(g, 1), f"{g / mm:.0%}" if g and mm else "-"]
            L.append(f"| {b} | " + " | ".join(cells) + " |")
        L.append("")
    L += ["Where a call's time goes (why the share stops where it does):", "", op_profile.BEGIN,
          op_profile.markdown(results["op_profile"]) if results.get("op_profile") else "not run (--no-op-profile)",
          op_profile.END, "", "Refresh only this section: `python -m bench.op_profile --update-doc`.", ""]
    L += ["Single client, batching on, one server per runtime (latencies ms, client side):", "",
          "| model | runtime | p50 | p95 | plans/s |", "|---|---|---|---|---|"]
    for r in results.get("runtime_p50", []):
        L.append(f"| {r['model']} | {r['runtime']} | {fmt(r['latency_ms']['p50'], 0)} | "
                 f"{fmt(r['latency_ms']['p95'], 0)} | {fmt(r['throughput_rps'], 2)} |")
    L += ["", f"Batching gain ({main_rt}): served plans/s batching on / off, beside the raw model's plans/s at the "
          "batch the server formed / at batch 1.", "",
          "| model | clients | batch formed | served on / off | raw batch / batch 1 | served / raw |",
          "|---|---|---|---|---|---|"]
    for name in results["models"]:
        for c in args.clients:
            g = batching_gain(results, name, c) if c > 1 else None
            if g:
                L.append(f"| {name} | {c} | {g['batch']} | {g['served']:.2f}x | {g['raw']:.2f}x | {g['ratio']:.2f} |")
    f = preset_figures(results, args)
    if f:
        L += ["", f"### The verified preset beside the default request (1 client, {main_rt})", "",
              f"Preset: `{args.preset}` (`early_stop`: candidates in waves of 1, 1, 2, 4, ..., stop after the first "
              "valid single-path one; `genplanner.early_stop`). Quality on the whole eval split: "
              "`docs/benchmarks_verified_presets.md`; `valid` here = the answers of this run's window "
              f"({args.mazes} mazes, repeated).", "",
              "| request | candidates drawn | network calls | GFLOP per plan | p50 ms | valid | single-path |",
              "|---|---|---|---|---|---|---|",
              f"| default ({f['default']}, 1 sample, {args.steps} steps) | 1 | {args.steps} | "
              f"{f['gflop_default']:.2f} | {f['p50_default']:.0f} | - | - |",
              f"| preset | {f['drawn']:.2f} | {f['calls']:.2f} | {f['gflop']:.2f} | {f['p50']:.0f} | "
              f"{fmt(100 * f['valid'] if f['valid'] is not None else None)}% | "
              f"{fmt(100 * f['single_path'] if f['single_path'] is not None else None)}% |"]
    return L


def report(results, args) -> str:
    m = results["machine"]
    L = ["# Benchmarks", "",
         "Written by `bench/serve_bench.py` from the numbers it measured; do not edit by hand, rerun it.", "",
         f"- **Command**: `{results['command']}`",
         f"- **Date**: {m['date_utc']}; run took {results['elapsed_s']:.0f} s",
         f"- **Machine**: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['memory_gib']} GiB; "
         f"AVX-512: {'yes' if m['avx512'] else 'no'}, AMX: {'yes' if m['amx'] else 'no'}; {m['os']}; "
         f"load average at start {m['load_average_at_start']}",
         f"- **Software**: Python {m['python']}, torch {m['torch']}, commit {m['git_commit']}"
         f"{' (with uncommitted changes)' if m['git_dirty'] else ''}",
         f"- **Servers**: two `python -m service` processes from the same store, GENPLANNER_THREADS="
         f"{args.threads}, MAX_BATCH_ROWS={BATCH_ON} (batching on) and {BATCH_OFF} (off), MAX_WAIT_MS="
         f"{'2 (default)' if args.max_wait_ms is None else f'{args.max_wait_ms:g}'}, MAX_QUEUE_ROWS=8192; "
         f"the load generator (`bench/loadgen.py`, httpx, closed loop, one single-connection client per "
         f"simulated client) runs in its own process on the same "
         f"{m['logical_cpus']} CPUs, so client CPU time is part of what is measured.",
         f"- **Runs**: {args.steps} sampler steps per plan, one JSON grid request per plan (seeded), a pool of "
         f"{args.mazes} Table-1 eval mazes per size; each setting: warm-up until every client had an answer "
         f"(at least {args.warmup:g} s, at most {args.max_warmup:g} s), then a {args.duration:g} s window "
         f"(at most {args.max_requests} requests); plans/s = rows the server's batches advanced in the "
         f"window (its `/metrics`, read by the load generator as the window opens and closes) / "
         f"({args.steps} steps x K) / window: a batch's plans finish together (every few seconds at 48x48), "
         f"so answers / window (`answers/s`) counts whole bursts and is coarse; "
         f"latencies are those of the answers in the window."
         + (" **Quick mode: a smoke test, not a measurement.**" if args.quick else ""),
         "", "## Models", "", "| model | kind | grid | parameters | training steps | eval validity % | note |",
         "|---|---|---|---|---|---|---|"]
    for name, c in results["models"].items():
        note = "; ".join(n for n in results["model_notes"] if name in n and "not in the store" in n)
        L.append(f"| {name} | {c['kind']} ({c['sampler']}) | {c['grid_size']}x{c['grid_size']} | "
                 f"{fmt(c['parameters'], 0)} | {fmt(c['training_steps'], 0)} | {fmt(c['eval']['validity'])} | "
                 f"{note or '-'} |")
    missing = [n for n in results["model_notes"] if "not in the store (" in n]
    if missing:
        L += [""] + [f"- skipped: {n}" for n in missing]

    L += ["", "## Targets", "",
          "`raw model calls`: the same ratio for the raw model calls alone (the compute floor below), i.e. "
          "what a zero-overhead server would measure: the best raw batch's plans/s over batch 1's, and the raw "
          "batch-8 step over the batch-1 step (8 plans share every step). Where it misses the target too, this "
          "CPU's compute scaling rules the target out, not the server.", "",
          "| target | model | measured | verdict | raw model calls |", "|---|---|---|---|---|"]
    for t in results["targets"]:
        L.append(f"| {t['target']} | {t['model']} | {t['value']} | **{t['verdict']}** | {t.get('bound') or '-'} |")

    L += machine_report(results, args)

    L += ["", "## Throughput and latency: batching on vs off", "",
          "Latencies in ms, client side (connection, JSON, queue and sampling). `batch` = mean rows per model "
          "call the server formed (`genplanner_batch_rows`). `ratio` = plans/s on / off."]
    for name in results["models"]:
        L += ["", f"### {name} ({results['models'][name]['sampler']}, {args.steps} steps)", "",
              "| clients | on: plans/s | answers/s | p50 | p95 | p99 | batch | off: plans/s | answers/s | p50 | p95 | "
              "p99 | ratio |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in args.clients:
            a, b = _load(results, name, "on", c), _load(results, name, "off", c)
            if not a or not b:
                continue
            ratio = (plan_rate(a) / plan_rate(b)) if plan_rate(a) and plan_rate(b) else None
            la, lb = a["latency_ms"], b["latency_ms"]
            flag = lambda r: "" if r["steady"] and not r["errors"] and set(r["status"]) <= {"200"} else " ⚠"  # noqa
            L.append(f"| {c} | {fmt(plan_rate(a), 2)}{flag(a)} | {fmt(a['throughput_rps'], 2)} | {fmt(la['p50'], 0)} | "
                     f"{fmt(la['p95'], 0)} | {fmt(la['p99'], 0)} | {fmt(a['batch_rows']['mean'])} | "
                     f"{fmt(plan_rate(b), 2)}{flag(b)} | {fmt(b['throughput_rps'], 2)} | {fmt(lb['p50'], 0)} | "
                     f"{fmt(lb['p95'], 0)} | {fmt(lb['p99'], 0)} | "
                     f"{fmt(ratio, 2)}{'x' if ratio else ''} |")
    L += ["", "⚠ = not steady (some client had no answer within the warm-up cap), or answers other than 200 / "
          f"transport errors (see `{_rel(args.json)}`)."]

    L += ["", "## The compute floor", "",
          "FLOPs counted with `FlopCounterMode` on one call of the exported TorchScript module (batch 1; "
          "they scale linearly with the batch). Step time = the median of one sampler step "
          "(`SAMPLERS[kind].step`: the network call plus the update), measured in the bench process with the "
          f"servers stopped, torch threads = {args.threads}. Raw plans/s = batch / ({args.steps} x step time)."]
    for name, fl in results["floor"].items():
        L += ["", f"### {name}: {fl['flops_per_row'] / 1e6:,.1f} MFLOP per row per network call", "",
              "| batch | step ms | rows/s | raw plans/s | GFLOP/s |", "|---|---|---|---|---|"]
        for b in sorted(fl["step_ms"], key=int):
            L.append(f"| {b} | {fmt(fl['step_ms'][b], 2)} | {fmt(fl['rows_per_s'][b], 0)} | "
                     f"{fmt(fl['plans_per_s'][b], 2)} | {fmt(fl['gflops_per_s'][b], 2)} |")
    L += ["", "Served vs floor (batching on): the raw throughput at the batch size the server formed in that run; "
          "`server call` = mean `genplanner_model_call_duration_seconds` in the server at that load.", "",
          "| model | clients | batch formed | served plans/s | raw plans/s | served / raw | server call ms | "
          "raw step ms |", "|---|---|---|---|---|---|---|---|"]
    for name in results["models"]:
        for c in args.clients:
            f = served_vs_floor(results, name, c)
            if f:
                L.append(f"| {name} | {c} | {f['batch']} | {fmt(f['served'], 2)} | {fmt(f['raw'], 2)} | "
                         f"{f['ratio']:.0%} | {fmt(f['server_call_ms'], 2)} | {fmt(f['raw_call_ms'], 2)} |")
    L += ["", "Where the time of one request goes (batching on, means over the window, ms): `queue` = submit to "
          "first model call, `compute` = first to last model call (the sampler), `service` = the rest inside "
          "the service (parsing, padding, A* and scoring of the K candidates, the answer), `client + HTTP` = "
          "client latency minus the service's total. CPU, in cores busy: `server` = the server process over the "
          "whole run (warm-up included), `loadgen` = the load generator inside the window.", "",
          "| model | clients | client latency | queue | compute | service | client + HTTP | server CPU | "
          "loadgen CPU |", "|---|---|---|---|---|---|---|---|---|"]
    for name in results["models"]:
        for c in args.clients:
            r = _load(results, name, "on", c)
            s = r and r["server_ms"]
            if not s or s["total"] is None:
                continue
            svc = s["total"] - s["queue"] - s["compute"]
            cpu = r.get("cpu_s") or {}
            server_cores = cpu["server"] / r["wall_s"] if cpu.get("server") is not None and r.get("wall_s") else None
            gen_cores = r["cpu_window_s"] / r["window_s"] if r.get("cpu_window_s") is not None and r["window_s"] \
                else None
            L.append(f"| {name} | {c} | {fmt(r['latency_ms']['mean'])} | {fmt(s['queue'])} | {fmt(s['compute'])} | "
                     f"{fmt(svc, 2)} | {fmt(r['latency_ms']['mean'] - s['total'], 2)} | {fmt(server_cores, 2)} | "
                     f"{fmt(gen_cores, 2)} |")

    L += ["", "## Best-of-K", "", f"Batching on, {args.steps} steps; a request of K samples is K rows. "
          "`valid` = share of answers whose chosen candidate is valid.", "",
          "| model | K | clients | plans/s | samples/s | p50 ms | p99 ms | batch | valid |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in results["best_of_k"]:
        tp = plan_rate(r)
        L.append(f"| {r['model']} | {r['samples']} | {r['clients']} | {fmt(tp, 2)} | "
                 f"{fmt(tp * r['samples'] if tp else None, 1)} | {fmt(r['latency_ms']['p50'], 0)} | "
                 f"{fmt(r['latency_ms']['p99'], 0)} | {fmt(r['batch_rows']['mean'])} | "
                 f"{fmt(100 * r['valid_fraction'] if r['valid_fraction'] is not None else None, 0)}% |")

    L += ["", "## A* and the service's other CPU work per request", "",
          "µs per maze on the same mazes, one thread, best of 3 passes: `genplanner.astar` (the classical "
          "reference; the planner also runs it once per request for `shortest_length`), grid parsing, "
          "scoring one candidate (`evaluate_plan`, which runs A* inside the predicted cells) and the answer's JSON.",
          "", "| grid | mean shortest path (moves) | A* µs | parse_grid µs | evaluate_plan µs | answer JSON µs |",
          "|---|---|---|---|---|---|"]
    for size, w in sorted(results["cpu_work_us"].items(), key=lambda kv: int(kv[0])):
        L.append(f"| {size}x{size} | {fmt(w['mean_shortest_length'])} | {fmt(w['astar'])} | {fmt(w['parse_grid'])} | "
                 f"{fmt(w['evaluate_plan'])} | {fmt(w['response_json'])} |")

    L += ["", "## Robustness: hostile inputs, overload, deadline, shutdown", "", hostile_inputs.BEGIN]
    L.append(hostile_inputs.markdown(results["hostile"]) if results.get("hostile") else "not run (--no-hostile)")
    L += [hostile_inputs.END, "",
          "Refresh only this section: `python -m bench.hostile_inputs --update-doc`. The CI-safe versions are "
          "in `tests/robustness/` (property tests of the core, Schemathesis on the OpenAPI schema, these inputs "
          "against the ASGI app, overload / deadline / shutdown with gated models).", ""]
    return "\n".join(L)


if __name__ == "__main__":
    raise SystemExit(main())
