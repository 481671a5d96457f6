"""Compare a freshly exported model with the committed one before keeping it.

    python scripts/compare_models.py flow-48 [--base HEAD] [--seeds 0 1] [--limit N] [--steps 10]

The old model is read from git (``git show BASE:model_store/NAME.pt``), the new
one from ``model_store/``. Both are scored with ``training.evaluate.evaluate``
on the same mazes and noise: seed 0 is the Table-1 eval split (what the tables
report), seed 1 the same generator with another seed (validation mazes, for
choosing without looking at the eval split), seed 2 a second validation split
(the committed nets have won gates on seed 1, so score candidates on seed 2 too:
``--seeds 1 2``). Keep the new file only if it wins;
otherwise ``git checkout model_store/NAME.pt model_store/NAME.json``.
Both are the plain nets: a card's guide is not applied
(``scripts/failure_buckets.py`` samples each model as its card says).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runs from a checkout without `pip install -e .`
    sys.path.insert(0, str(ROOT))

from genplanner import exported  # noqa: E402
from training.data import generate_split, table1_config  # noqa: E402
from training.evaluate import evaluate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name", help="KIND-SIZE, e.g. flow-48")
    ap.add_argument("--base", default="HEAD", help="git revision of the old model")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--limit", type=int, default=None, help="first N mazes of each split")
    ap.add_argument("--steps", type=int, default=None, help="sampler steps (default: 10, CNN 1)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    kind, size = args.name.split("-")[0], int(args.name.split("-")[1])
    steps = args.steps or (1 if kind == "cnn" else 10)
    rel = f"model_store/{args.name}.pt"
    with tempfile.TemporaryDirectory() as tmp:
        old_path = Path(tmp) / "old.pt"
        shown = subprocess.run(["git", "show", f"{args.base}:{rel}"], cwd=ROOT, capture_output=True)
        if shown.returncode != 0:
            raise SystemExit(f"cannot read {rel} at {args.base}: {shown.stderr.decode().strip()}")
        old_path.write_bytes(shown.stdout)
        models = {"old": exported.load(old_path), "new": exported.load(ROOT / rel)}
        for seed in args.seeds:
            arrays = generate_split(table1_config(size, seed=seed), "eval", workers=1)
            for label, module in models.items():
                r = evaluate(kind, module, arrays, steps, args.limit)
                print(f"{args.name} seed {seed} {label}: validity {r['validity']:.1f} single-path "
                      f"{r['single_path']:.1f} LR {r['length_ratio'] or float('nan'):.3f} BR {r['branch_rate']:.2f} % "
                      f"({r['n']} mazes, {steps} steps)",
                      flush=True)


if __name__ == "__main__":
    main()
