"""Average the EMA weights of training runs that share a parent (a "model soup").

    python scripts/weight_mean.py runs_X/a/last.pt runs_X/b/last.pt --parent-card model_store/flow-32.json --out /tmp/mean/last.pt

The runs must have the same network (same keys and shapes). The output is a
training checkpoint like the first run's (its config and history), with the
averaged EMA net, so ``python -m training export`` takes it as usual. Its
``cpu_seconds`` count every run: the first run's total plus what each other run
spent beyond the parent (``--parent-card``: the exported model they all
started from). Session 32's ``flow-32`` is such a mean of two runs.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from training.train import prior_cpu_seconds  # noqa: E402


def mean_state(states: list[dict]) -> dict:
    """Each floating tensor the mean over states; others (integer buffers) from the first."""
    keys = list(states[0])
    for i, sd in enumerate(states[1:], 1):
        if list(sd) != keys:
            raise ValueError(f"run {i} has other weights than run 0 (keys differ)")
        for k in keys:
            if sd[k].shape != states[0][k].shape:
                raise ValueError(f"run {i}: {k} is {tuple(sd[k].shape)}, run 0 has {tuple(states[0][k].shape)}")
    out = {}
    for k in keys:
        t = states[0][k]
        out[k] = (torch.stack([sd[k].float() for sd in states]).mean(0).to(t.dtype)
                  if t.is_floating_point() else t.clone())
    return out


def weight_mean(ckpts: list[dict], parent_cpu_seconds: float) -> dict:
    if len(ckpts) < 2:
        raise ValueError("a weight mean needs at least two runs")
    if any(c["config"]["model"] != ckpts[0]["config"]["model"] for c in ckpts[1:]):
        raise ValueError("the runs have different model configs")  # train seeds may differ
    out = dict(ckpts[0])
    out["ema"] = mean_state([c["ema"] for c in ckpts])
    out["cpu_seconds"] = prior_cpu_seconds(ckpts[0]) + sum(prior_cpu_seconds(c) - parent_cpu_seconds for c in ckpts[1:])
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoints", nargs="+", help="runs/NAME/last.pt of runs from the same parent")
    ap.add_argument("--parent-card", required=True, help="card (.json) of the exported model the runs started from")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    ckpts = [torch.load(p, map_location="cpu", weights_only=True) for p in args.checkpoints]
    parent = prior_cpu_seconds(json.loads(Path(args.parent_card).read_text()))
    out = weight_mean(ckpts, parent)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    torch.save(out, args.out)
    print(f"{args.out}: mean of {len(ckpts)} runs, {out['cpu_seconds'] / 3600:.2f} CPU-h")


if __name__ == "__main__":
    main()
