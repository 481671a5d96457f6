"""Where a planner fails: invalid plans by A* route length, on validation mazes.

    python scripts/failure_buckets.py MODEL [MODEL ...] [--seed 1 [2 ...]] [--gate] [--limit 300] [--steps 10]

MODEL is an exported file (``model_store/flow-48.pt``) or ``REV:PATH`` read from
git (``HEAD:model_store/flow-48.pt``), so a candidate and the committed net can
be set side by side. Every model runs on the same mazes and the same noise
(``training.predict``, scored by ``genplanner.metrics``). Seeds 1 and 2 are
validation splits used for choosing models (every committed net has won gates on
seed 1, so its seed-1 score is biased upward; seed 2 is the fresh check, used
since 2026-12-17; seeds 3 and 4 were first used on 2026-12-18, to settle flow-32; at 32, seeds 5 and 6
and 8 and 9 confirmed or refused candidates, and 7 fed a smoke test; at 48, seeds 3 and 4
refused a time shift; later gates take fresh seeds, listed in docs/experiments/); seed 0 is the eval split the tables report. For each length bucket it prints mazes, invalid plans and the failure
rate; for the invalid plans, how many cells of the A* route the plan misses.

``--split corridors`` (or ``density-0.1``, ``density-0.2``, ``density-0.4``) plans
the generalisation report's mazes instead (``training.generalisation``; the
report's are ``--seed 1000``).

Several seeds (``--seed 223 224 225 226``) plan each split in turn and end with
each model's pooled row over all of them. ``--gate`` reads the first model as the
incumbent and says of every other whether it passes the campaign's gate: pooled
validity and single-path both at least the incumbent's, and one of them higher.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runs from a checkout without `pip install -e .`
    sys.path.insert(0, str(ROOT))

from genplanner import exported  # noqa: E402
from genplanner.guidance import check_sampling, guide_entry, guide_min_steps, guided  # noqa: E402
from genplanner.metrics import summarize  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402
from training.ensemble import member_calls  # noqa: E402
from training.generalisation import SPLITS, generalisation_split  # noqa: E402
from training.predict import predict, score  # noqa: E402

EDGES = (30, 45, 60)  # bucket edges in A* moves: < 30, 30-44, 45-59, >= 60


def bucket_labels(edges=EDGES) -> list[str]:
    labels = [f"<{edges[0]}"]
    labels += [f"{a}-{b - 1}" for a, b in zip(edges, edges[1:])]
    return labels + [f">={edges[-1]}"]


def failure_table(lengths: np.ndarray, valid: np.ndarray, edges=EDGES) -> list[tuple[str, int, int]]:
    """(label, mazes, invalid) per length bucket."""
    which = np.digitize(lengths, edges)
    return [(label, int((which == b).sum()), int(((which == b) & ~valid).sum()))
            for b, label in enumerate(bucket_labels(edges))]


def missed_cells(arrays, outputs: np.ndarray, i: int) -> int:
    """Cells of maze i's A* route (start and goal excluded) the plan leaves out."""
    route = arrays["path"][i].astype(bool) & ~arrays["start"][i].astype(bool) & ~arrays["goal"][i].astype(bool)
    return int((route & (outputs[i] <= 0)).sum())


def passes_gate(incumbent: list, candidate: list) -> bool:
    """The gate on pooled results (``PlanMetrics`` over the same mazes): as many
    valid and as many single-path plans as the incumbent, and more of one."""
    if len(incumbent) != len(candidate):
        raise ValueError(f"gate on different maze counts: {len(incumbent)} and {len(candidate)}")
    counts = [(sum(m.validity for m in rs), sum(m.single_path for m in rs)) for rs in (incumbent, candidate)]
    (v0, s0), (v1, s1) = counts
    return v1 >= v0 and s1 >= s0 and (v1 > v0 or s1 > s0)


def _row(row: dict, digits: int = 1) -> str:
    """One summary row; pooled rows of thousands of mazes take 2 digits (0.05 % a maze at 2,000)."""
    return (f"validity {row['validity']:.{digits}f} single-path {row['single_path']:.{digits}f} "
            f"LR {row['length_ratio'] or float('nan'):.3f} BR {row['branch_rate']:.2f} %")


def _read(spec: str, tmp: Path, suffix: str) -> Path:
    """The file behind spec (PATH or REV:PATH) with its suffix swapped to suffix."""
    if ":" in spec and not Path(spec).exists():
        rev, rel = spec.split(":", 1)
        rel = str(Path(rel).with_suffix(suffix))
        shown = subprocess.run(["git", "show", f"{rev}:{rel}"], cwd=ROOT, capture_output=True)
        if shown.returncode != 0:
            raise SystemExit(f"cannot read {rel} at {rev}: {shown.stderr.decode().strip()}")
        path = tmp / f"{len(list(tmp.iterdir()))}{suffix}"
        path.write_bytes(shown.stdout)
        return path
    return Path(spec).with_suffix(suffix)


def load(spec: str, tmp: Path, guidance: bool = True):
    """(model, card) of an exported model; the card is the .json beside it. A card
    that names a guide (``genplanner.guidance``) gives the guided planner, the guide
    read from the same revision, unless ``guidance`` is off."""
    pt = _read(spec, tmp, ".pt")
    card = json.loads(_read(spec, tmp, ".json").read_text())
    check_sampling(card)
    module = exported.load(pt)
    entry = guide_entry(card) if guidance else None
    if entry is None:
        return module, {k: v for k, v in card.items() if k != "guidance"}
    if ":" in spec and not Path(spec).exists():
        rev, rel = spec.split(":", 1)
        guide_spec = f"{rev}:{(Path(rel).parent / entry['guide']).as_posix()}"
    else:
        guide_spec = str(Path(spec).parent / entry["guide"])
    return guided(module, exported.load(_read(guide_spec, tmp, ".pt")), entry), card


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="exported .pt files or REV:PATH")
    ap.add_argument("--seed", type=int, nargs="+", default=[1],
                    help="maze seed(s) (1: validation, 0: the eval split); several end with pooled rows")
    ap.add_argument("--gate", action="store_true",
                    help="the first model is the incumbent: say whether each other passes the gate (pooled)")
    ap.add_argument("--split", choices=["table1", *SPLITS], default="table1",
                    help="table1: the Table-1 eval split of each --seed (default); otherwise a distribution "
                         "of the generalisation report (training.generalisation), --limit mazes per --seed "
                         "(the report's mazes are --seed 1000)")
    ap.add_argument("--limit", type=int, default=300)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--edges", type=int, nargs="+", default=list(EDGES),
                    help="bucket edges in A* moves (default 30 45 60)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-guidance", action="store_true", help="plain nets, even where a card names a guide")
    args = ap.parse_args()
    edges = tuple(sorted(args.edges))
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        modules = [(spec, load(spec, Path(tmp), not args.no_guidance)) for spec in args.models]
    sizes = {int(card["grid_size"]) for _, (_, card) in modules}
    if len(sizes) > 1:
        raise SystemExit(f"models of different grid sizes: {sorted(sizes)}")
    size = sizes.pop()
    if args.gate and len(modules) < 2:
        raise SystemExit("--gate needs the incumbent and at least one candidate")
    pooled: dict[int, list] = {k: [] for k in range(len(modules))}
    for seed in args.seed:
        for k, res in enumerate(report_seed(modules, size, seed, args, edges)):
            pooled[k] += res
    if len(args.seed) > 1 or args.gate:
        print(f"pooled over seeds {' '.join(map(str, args.seed))} ({len(pooled[0])} mazes):")
        for k, (spec, _) in enumerate(modules):
            verdict = ""
            if args.gate and k:
                verdict = " PASS" if passes_gate(pooled[0], pooled[k]) else " fail"
            elif args.gate:
                verdict = " (incumbent)"
            print(f"  {spec}: {_row(summarize(pooled[k]), digits=2)}{verdict}")


def report_seed(modules, size: int, seed: int, args, edges) -> list[list]:
    """Plan one split with every model, print its rows; each model's PlanMetrics."""
    if args.split == "table1":
        arrays = generate_split(table1_config(size, seed=seed), "eval", workers=1)
    else:
        arrays = generalisation_split(args.split, size, args.limit, seed=seed)
    n = min(args.limit, len(arrays["walls"]))
    lengths = arrays["length"][:n]
    where = "" if args.split == "table1" else f" {args.split}"
    print(f"{n}{where} mazes of {size}x{size}, seed {seed}, {args.steps} steps; "
          f"buckets by A* moves: " + ", ".join(f"{lab} {cnt}" for lab, cnt, _ in
                                               failure_table(lengths, np.ones(n, bool), edges)))
    results = []
    for spec, (module, card) in modules:
        kind = card["kind"]
        out = predict(kind, module, arrays, n=n, steps=args.steps, seed=0)
        res = score(arrays, out)
        results.append(res)
        valid = np.array([r.validity for r in res])
        rows = failure_table(lengths, valid, edges)
        missed = [missed_cells(arrays, out, i) for i in np.flatnonzero(~valid)]
        label = ""
        if card.get("guidance"):
            entry = card["guidance"]
            label = (f" (guided, w = {entry['weight']:g})" if args.steps >= guide_min_steps(entry)
                      else f" (not guided: its guide starts at {guide_min_steps(entry)} steps)")
        if member_calls(card) > 1:
            label += f" [{member_calls(card)} member calls per planner call]"
        print(f"{spec}{label}: {_row(summarize(res))}, {int((~valid).sum())} invalid")
        print("  invalid by length: " + ", ".join(
            f"{lab} {bad}/{cnt} ({100 * bad / cnt:.1f} %)" if cnt else f"{lab} 0/0" for lab, cnt, bad in rows))
        if missed:
            print(f"  A* cells missed by invalid plans: median {int(np.median(missed))}, "
                  f">= 7 in {sum(m >= 7 for m in missed)} of {len(missed)}")
    return results


if __name__ == "__main__":
    main()
