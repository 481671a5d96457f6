"""Where a network call's time goes: ONNX Runtime's own per-node profile of a served net.

    python -m bench.op_profile                      # flow-48 and flow-16 at batch 64, 2 threads
    python -m bench.op_profile --models flow-48 --batches 1 64 --update-doc

The raw-throughput figure of ``bench.serve_bench`` (GFLOP/s of a whole call
over the machine's ``torch.mm`` rate) says how far the net is from the
machine, not why.  This profile says why: it runs the planner's ONNX graph
(the one the service serves, from the runtime cache) with ONNX Runtime's
profiler on, sums the time of every node by kind and sets each kind's FLOPs
(counted with ``torch.utils.flop_counter`` on the TorchScript module, the same
maths) against its time:

- ``conv``: convolutions (``Conv``, ``FusedConv``, the NCHWc ``Conv``), the bulk of the FLOPs;
- ``matmul``: the attention and time-embedding products (``MatMul``, ``Gemm``, ``FusedMatMul``);
- ``layout``: the NCHWc reorders ONNX Runtime adds around blocked convolutions;
- ``other``: normalisation, activations, adds, resizes, softmax: no FLOPs counted, only time.

The ceiling that follows: the whole call's share of the matmul rate is the
FLOP-weighted rate of the GEMM-like kinds times the share of time they get.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

if __package__ in (None, ""):  # `python bench/op_profile.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import ROOT, emit_section  # noqa: E402

KINDS = ("conv", "matmul", "layout", "other")
BEGIN, END = "<!-- op-profile:begin -->", "<!-- op-profile:end -->"


def kind_of(op_type: str) -> str:
    """The kind of one ONNX Runtime node, by its op type."""
    if op_type in ("Conv", "FusedConv", "ConvTranspose", "QLinearConv"):
        return "conv"
    if op_type in ("MatMul", "Gemm", "FusedMatMul", "FusedGemm", "MatMulNBits"):
        return "matmul"
    if op_type in ("ReorderInput", "ReorderOutput"):
        return "layout"
    return "other"


def flop_kinds(counts: dict) -> dict[str, int]:
    """FLOPs by kind from ``FlopCounterMode.get_flop_counts()['Global']`` (aten op -> FLOPs)."""
    out = dict.fromkeys(KINDS, 0)
    for op, n in counts.items():
        name = str(op)
        if "convolution" in name:
            out["conv"] += int(n)
        elif any(k in name for k in ("mm", "matmul", "linear", "attention", "baddbmm")):
            out["matmul"] += int(n)
        else:
            out["other"] += int(n)
    return out


def node_times(events: list[dict], calls: int) -> dict:
    """Mean µs per call by kind and by op type, from a profile's ``Node`` events
    (``*_kernel_time`` entries: the time of the kernel itself)."""
    by_kind, by_op = defaultdict(float), defaultdict(float)
    for ev in events:
        if ev.get("cat") != "Node" or not str(ev.get("name", "")).endswith("_kernel_time"):
            continue
        op = (ev.get("args") or {}).get("op_name", "?")
        by_kind[kind_of(op)] += float(ev.get("dur", 0))
        by_op[op] += float(ev.get("dur", 0))
    return {"us_per_call": {k: by_kind.get(k, 0.0) / calls for k in KINDS},
            "op_us_per_call": {k: v / calls for k, v in sorted(by_op.items(), key=lambda kv: -kv[1])}}


def summarise(times: dict, flops: dict[str, int], batch: int, matmul_gflops: float) -> dict:
    """Shares of time, GFLOP/s per kind and the share of the matmul rate."""
    us = times["us_per_call"]
    total_us = sum(us.values())
    total_flops = sum(flops.values()) * batch
    out = {"batch": batch, "total_ms": total_us / 1000, "time_share": {}, "gflops_per_s": {},
           "rate_share": {}, "matmul_gflops": matmul_gflops}
    for k in KINDS:
        out["time_share"][k] = us[k] / total_us if total_us else 0.0
        f = flops.get(k, 0) * batch
        out["gflops_per_s"][k] = f / (us[k] * 1e3) if us[k] and f else None  # FLOP / ns = GFLOP/s
        out["rate_share"][k] = out["gflops_per_s"][k] / matmul_gflops if out["gflops_per_s"][k] else None
    out["gflops_per_s"]["all"] = total_flops / (total_us * 1e3) if total_us else None
    out["rate_share"]["all"] = out["gflops_per_s"]["all"] / matmul_gflops if total_us else None
    gemm_us = us["conv"] + us["matmul"]
    gemm_flops = (flops.get("conv", 0) + flops.get("matmul", 0)) * batch
    out["gemm_rate_share"] = gemm_flops / (gemm_us * 1e3) / matmul_gflops if gemm_us else None
    out["top_ops"] = dict(list(times["op_us_per_call"].items())[:8])
    return out


def profile_session(onnx: bytes, threads: int, inputs: dict, calls: int, warmup: int = 3) -> tuple[list[dict], float]:
    """Run ``warmup + calls`` calls with ONNX Runtime's profiler on (the service's
    session settings otherwise); return the events of the last ``calls`` runs
    (those after the end of the warm-up runs' ``model_run`` events) and the wall
    ms per profiled call."""
    import onnxruntime as ort

    from genplanner import runtimes

    so = ort.SessionOptions()
    if runtimes._pool_threads:  # the service's process-wide pool, made by the conversion's session
        so.use_per_session_threads = False
    else:
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    with tempfile.TemporaryDirectory() as tmp:
        so.enable_profiling = True
        so.profile_file_prefix = os.path.join(tmp, "prof")
        sess = ort.InferenceSession(onnx, so, providers=["CPUExecutionProvider"])
        for _ in range(warmup):
            sess.run(None, inputs)
        t0 = time.perf_counter()
        for _ in range(calls):
            sess.run(None, inputs)
        wall = time.perf_counter() - t0
        events = json.loads(Path(sess.end_profiling()).read_text())
    return after_warmup(events, warmup), 1000 * wall / calls


def after_warmup(events: list[dict], warmup: int) -> list[dict]:
    """The events that start after the ``warmup``-th ``model_run`` ended."""
    runs = sorted((e for e in events if e.get("name") == "model_run"), key=lambda e: e.get("ts", 0))
    if warmup <= 0 or len(runs) <= warmup:
        return events if warmup <= 0 else []
    cut = runs[warmup - 1]["ts"] + runs[warmup - 1].get("dur", 0)
    return [e for e in events if e.get("ts", 0) >= cut]


def collect(store: Path, models: list[str], batches: list[int], threads: int, calls: int,
            matmul_gflops: float | None = None, cache: Path | None = None) -> dict:
    """The profile of each model at each batch size (``cache``: the runtime cache
    the ONNX files are read from and written to, default the store's own)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from bench.serve_bench import matmul_rate
    from genplanner import runtimes, selfcond
    from genplanner.guidance import load_planner

    rate = matmul_gflops or matmul_rate(threads)
    res = {"threads": threads, "matmul_gflops": rate, "models": {}}
    torch.set_num_threads(1)
    cache = Path(cache) if cache is not None else store / runtimes.CACHE_DIR
    for name in models:
        pt = store / f"{name}.pt"
        card = json.loads(pt.with_suffix(".json").read_text())
        module, card = load_planner(pt, card)
        if card.get("guidance"):
            res["models"][name] = {"skipped": "a guided planner: two nets a call"}
            continue
        done = runtimes.convert(module, "onnxruntime", int(card["grid_size"]), threads, pt, None, cache, card)
        if done.fallback:
            res["models"][name] = {"skipped": done.fallback}
            continue
        onnx = None
        for source in ("twin", "script"):
            p = cache / runtimes.cache_key(pt, source)
            if p.exists():
                onnx = p.read_bytes()
                break
        if onnx is None:
            res["models"][name] = {"skipped": "no ONNX file in the runtime cache"}
            continue
        n = int(card["grid_size"])
        with torch.inference_mode(), FlopCounterMode(display=False) as fc:
            module(torch.randn(1, 1, n, n), torch.ones(1), selfcond.input_for(module, torch.zeros(1, 3, n, n)))
        flops = flop_kinds(fc.get_flop_counts().get("Global", {}))
        rows = []
        for b in batches:
            g = torch.Generator().manual_seed(0)
            cond = (torch.rand(b, 3, n, n, generator=g) < 0.3).float()
            cond = selfcond.input_for(module, cond)
            feeds = {"x_t": torch.randn(b, 1, n, n, generator=g).numpy(),
                     "t": torch.full((b,), 0.5).numpy(), "cond": cond.numpy()}
            k = max(2, calls // b)
            events, wall_ms = profile_session(onnx, threads, feeds, k)
            row = summarise(node_times(events, k), flops, b, rate)
            row["wall_ms_per_call"] = wall_ms
            rows.append(row)
        res["models"][name] = {"grid_size": n, "flops_per_row": flops, "rows": rows}
    return res


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def markdown(res: dict) -> str:
    L = [f"ONNX Runtime's per-node profile (`{res.get('command') or 'python -m bench.op_profile'}`"
         f"{', ' + res['date'] if res.get('date') else ''}), {res['threads']} thread(s); "
         f"fp32 matmul rate in the same process: {res['matmul_gflops']:.1f} GFLOP/s. "
         "Time share per kind of node, and each kind's FLOPs (counted on the TorchScript module) over its time. "
         "The profiler times every node, which slows small calls most: the profiled ms per call are above the "
         "raw step times above, the shares below theirs; the split between kinds is what this table is for.", ""]
    L.append("| model | batch | ms per call (profiled) | conv: time, GFLOP/s, share of matmul rate | "
             "matmul: time, GFLOP/s | layout reorders: time | other ops: time | whole call: share | "
             "conv + matmul alone: share |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for name, m in res["models"].items():
        if "skipped" in m:
            L.append(f"| {name} | - | skipped: {m['skipped']} | | | | | | |")
            continue
        for r in m["rows"]:
            ts, gf, rs = r["time_share"], r["gflops_per_s"], r["rate_share"]
            L.append(f"| {name} | {r['batch']} | {r['total_ms']:.1f} | {_pct(ts['conv'])}, "
                     f"{(gf['conv'] or 0):.1f}, {_pct(rs['conv'])} | {_pct(ts['matmul'])}, {(gf['matmul'] or 0):.1f} | "
                     f"{_pct(ts['layout'])} | {_pct(ts['other'])} | {_pct(rs['all'])} | {_pct(r['gemm_rate_share'])} |")
    L.append("")
    for name, m in res["models"].items():
        if "skipped" in m:
            continue
        r = m["rows"][-1]
        ops = ", ".join(f"{op} {us / 1000:.1f} ms" for op, us in r["top_ops"].items())
        L.append(f"- {name}, batch {r['batch']}, the costliest op types per call: {ops}.")
    return "\n".join(L)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--store", type=Path, default=ROOT / "model_store")
    p.add_argument("--models", nargs="+", default=["flow-48", "flow-16"])
    p.add_argument("--batches", nargs="+", type=int, default=[1, 64])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--calls", type=int, default=128, help="rows profiled per batch size (at least 2 calls)")
    p.add_argument("--json", type=Path, help="also write the results here")
    p.add_argument("--update-doc", action="store_true", help="rewrite the section in docs/benchmarks.md")
    args = p.parse_args(argv)
    res = collect(args.store, args.models, args.batches, args.threads, args.calls)
    res["command"] = " ".join(["python -m bench.op_profile", *(sys.argv[1:] if argv is None else argv)])
    res["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    if not emit_section(markdown(res), res, args.json, args.update_doc, BEGIN, END, "op-profile"):
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
