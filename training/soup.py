"""Weight soups: the uniform average of several nets' EMA weights, as a run
checkpoint that ``export`` and ``train --init`` read like any other.

Nets fine-tuned from one parent stay in one basin of the loss, so their mean is
a net too, and often a better one than each (Wortsman et al., "Model soups",
2022).  The sources must share the model config, the kind and the grid size;
the soup keeps the first source's config.

Compute is counted once: sources that share a lineage (a common stretch of
their training histories, or a source the others trained on from) pay for it
once, and each adds only what it spent after it.  A source that is already a
member of another source (a soup of soups, or a soup and a net trained on from
it) adds nothing: its run is inside that source's count.
The checkpoint records every source under ``soup`` (its path, sha256, step,
CPU count and run config: a source given k times weighs k), and its history
ends with a row naming them and their (step, cpu_seconds), so a later soup can tell.
"""
from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path

import torch

from .lineage import common_prefix, lineage_cost
from .train import RunConfig, load_parent


def _fingerprint(step, cpu_seconds) -> tuple[int, float]:
    """How a soup names a member run: its step and CPU count (to 0.1 s)."""
    return int(step), round(float(cpu_seconds), 1)


def _members(part: dict) -> set[tuple[int, float]]:
    """The runs a source already contains: the members of every soup in its
    lineage (its own ``soup`` list, and the soup rows of its history)."""
    rows = list(part.get("soup") or [])
    for row in part["history"]:
        rows += row.get("members", [])
    return {_fingerprint(m["step"], m["cpu_seconds"]) for m in rows}


def _descends(part: dict, other: dict) -> bool:
    """Whether ``part`` was trained on from ``other`` (its history starts with
    all of ``other``'s): then ``other`` cannot contain it, whatever their
    fingerprints say (two tiny runs can share a step and a CPU count to 0.1 s)."""
    a, b = part["history"], other["history"]
    return len(common_prefix([a, b])) == len(b) < len(a)


def soup(sources: list[Path]) -> dict:
    """A run checkpoint whose ``ema`` is the mean of the sources' EMA weights;
    it has no optimizer state or raw net, so it is a parent (``train --init``,
    ``export``), not a run to ``--resume``."""
    if len(sources) < 2:
        raise ValueError("a soup needs at least two sources")
    parts = [load_parent(s) for s in sources]
    first = parts[0]
    runs = [asdict(RunConfig.from_dict(p["config"])) for p in parts]  # one spelling (tuples, defaults) for all
    for src, run, p in zip(sources[1:], runs[1:], parts[1:]):
        for section, fields in (("model", None), ("data", ("size",)), ("train", ("kind",))):
            a, b = runs[0][section], run[section]
            if fields is None and a != b or fields and any(a[f] != b[f] for f in fields):
                raise ValueError(f"{src}: its {section} config differs from {sources[0]}'s; only nets of one "
                                 f"architecture, kind and grid size can be averaged")
        if set(p["weights"]) != set(first["weights"]):
            raise ValueError(f"{src}: its weights have other names than {sources[0]}'s")
    weights = {}
    for k, v in first["weights"].items():
        if any(p["weights"][k].shape != v.shape for p in parts):
            raise ValueError(f"weight {k}: shapes differ between sources")
        if v.is_floating_point():
            weights[k] = (sum(p["weights"][k].double() for p in parts) / len(parts)).to(torch.float32)
        else:
            weights[k] = v.clone()
    prefix = common_prefix([p["history"] for p in parts])
    # a source another one already contains is paid for there
    contains = [_members(q) for q in parts]
    paid = [p for i, p in enumerate(parts)
            if not any(i != j and _fingerprint(p["step"], p["cpu_seconds"]) in c and not _descends(p, parts[j])
                       for j, c in enumerate(contains))]
    totals = {key: lineage_cost(paid, key) for key in ("cpu_seconds", "seconds")}
    # each member as data: where it came from (path and sha256 of the file) and its run's config
    members = [{"source": str(s), "sha256": hashlib.sha256(Path(s).read_bytes()).hexdigest(), "step": p["step"],
                "cpu_seconds": round(p["cpu_seconds"], 1), "config": run}
               for s, p, run in zip(sources, parts, runs)]
    history = prefix + [{"soup_of": [str(s) for s in sources],
                         "members": [{"step": m["step"], "cpu_seconds": m["cpu_seconds"]} for m in members],
                         "seconds": round(totals["seconds"], 1), "cpu_seconds": round(totals["cpu_seconds"], 1)}]
    return {"config": first["config"], "ema": weights,
            "step": max(p["step"] for p in parts), "train_seconds": totals["seconds"],
            "cpu_seconds": totals["cpu_seconds"], "threads": first["threads"], "history": history, "warmup_from": 0,
            "soup": members}


def write_soup(sources: list[Path], out: Path) -> dict:
    sd = soup(sources)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".pt.tmp")
    torch.save(sd, tmp)
    tmp.replace(out)
    return sd


__all__ = ["soup", "write_soup"]
