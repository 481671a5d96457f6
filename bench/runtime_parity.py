"""The eval metrics of every served model on each runtime, beside its card's.

For every ``<name>.pt`` of the store (guided as served, ``<name>-unguided``
too where the card names a guide), the card's own eval protocol (its eval
split, its ``eval.n`` mazes, its default steps, one sample, noise seed 0:
``training.predict``) is run on TorchScript and on each other runtime
(``genplanner.runtimes``), and the report says the metrics of both, the
card's, and on how many mazes the two runtimes' plans (path cells) differ.

    python -m bench.runtime_parity [--store model_store] [--runtimes onnxruntime] [--threads 2]
        [--out docs/benchmarks_runtime_parity.md]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # `python bench/runtime_parity.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from genplanner import runtimes  # noqa: E402
from genplanner.guidance import Guided, load_planner  # noqa: E402
from genplanner.metrics import summarize  # noqa: E402
from training.data import DataConfig, generate_split, table1_config  # noqa: E402
from training.predict import predict, score  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
METRICS = ("validity", "single_path", "length_ratio", "branch_rate")


def eval_split(card: dict):
    data = (card.get("config") or {}).get("data")
    if data is None:  # an ensemble's card: its members' data (training.ensemble)
        data = card["ensemble"]["members"][0]["config"]["data"]
    cfg = DataConfig.from_dict(data) if data else table1_config(int(card["grid_size"]), seed=0)
    return generate_split(cfg, "eval", workers=1)


def planners(pt: Path, runtime: str, threads: int, cache: Path):
    """(name, module, runtime served) of the model at ``pt`` and of its unguided net."""
    module, card = load_planner(pt)
    guide = card.get("guidance")
    done = runtimes.convert(module, runtime, int(card["grid_size"]), threads, pt,
                            pt.parent / guide["guide"] if guide else None, cache, card)
    out = [(card["name"], done.module, done.runtime)]
    if isinstance(done.module, Guided):
        out.append((f"{card['name']}-unguided", done.module.good, done.runtime))
    return card, out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, default=ROOT / "model_store")
    ap.add_argument("--models", nargs="+", help="names (default: every model of the store)")
    ap.add_argument("--runtimes", nargs="+", default=[r for r in runtimes.RUNTIMES if r != "torchscript"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks_runtime_parity.md")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cache = args.store / runtimes.CACHE_DIR
    rows = []
    for pt in sorted(args.store.glob("*.pt")):
        if args.models and pt.stem not in args.models or not pt.with_suffix(".json").exists():
            continue
        card, refs = planners(pt, "torchscript", args.threads, cache)
        arrays = eval_split(card)
        n, steps = int(card["eval"]["n"]), int(card["eval"]["steps"])
        others = {rt: planners(pt, rt, args.threads, cache)[1] for rt in args.runtimes}
        for k, (name, ref, _) in enumerate(refs):
            t0 = time.time()
            ref_out = predict(card["kind"], ref, arrays, n=n, steps=steps)
            row = {"model": name, "mazes": n, "steps": steps, "torchscript": summarize(score(arrays, ref_out)),
                   "card": None if k else {m: card["eval"].get(m) for m in METRICS}, "seconds": {}}
            row["seconds"]["torchscript"] = time.time() - t0
            for rt, mods in others.items():
                _, module, served = mods[k]
                t0 = time.time()
                out = predict(card["kind"], module, arrays, n=n, steps=steps)
                row["seconds"][rt] = time.time() - t0
                row[rt] = dict(summarize(score(arrays, out)), served_by=served,
                               plans_differ=int(((out > 0) != (ref_out > 0)).any(axis=(1, 2)).sum()),
                               max_abs_diff=float(np.abs(out - ref_out).max()))
            rows.append(row)
            print(json.dumps(row, default=str), flush=True)
    write(args, argv, rows)


def _m(d: dict | None, key: str) -> str:
    v = None if d is None else d.get(key)
    return "—" if v is None else f"{v:.2f}" if key in ("length_ratio", "branch_rate") else f"{v:.1f}"


def write(args, argv, rows) -> None:
    cmd = "python -m bench.runtime_parity " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = [
        "# Eval metrics of every served model on each runtime\n",
        f"Command: `{cmd.strip()}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
        f"Machine: {platform.processor() or platform.machine()}, {args.threads} threads; torch {torch.__version__}\n",
        "Each model on its card's eval protocol (eval split, `eval.n` mazes, default steps, one sample, noise "
        "seed 0). `card` = the numbers in the model card; `plans differ` = mazes whose path cells differ from "
        "TorchScript's; `max |Δ|` = the largest difference of a final raw output.\n",
        "| model | mazes | steps | card V / SP | torchscript V / SP / LR / BR | "
        + " | ".join(f"{rt} V / SP / LR / BR | plans differ | max \\|Δ\\|" for rt in args.runtimes) + " |",
        "|---|---|---|---|---|" + "---|---|---|" * len(args.runtimes),
    ]
    for r in rows:
        ts = r["torchscript"]
        cells = [r["model"], str(r["mazes"]), str(r["steps"]),
                 "—" if r["card"] is None else f"{_m(r['card'], 'validity')} / {_m(r['card'], 'single_path')}",
                 " / ".join(_m(ts, k) for k in METRICS)]
        for rt in args.runtimes:
            o = r[rt]
            served = "" if o["served_by"] == rt else f" (served by {o['served_by']})"
            cells += [" / ".join(_m(o, k) for k in METRICS) + served, str(o["plans_differ"]),
                      f"{o['max_abs_diff']:.1e}"]
        lines.append("| " + " | ".join(cells) + " |")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
