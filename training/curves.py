"""Learning curves (held-out validity vs compute) from the model cards.

Every exported card keeps its run's ``training.history``: one row per periodic
evaluation (step, cumulative training seconds including curriculum parents,
CPU seconds where recorded, held-out validity / single-path on the first
``eval_mazes`` eval mazes, 10 sampler steps) and an ``init_from`` row where a
curriculum parent was loaded.
A parent of the same kind and size (a net grown deeper) keeps its rows before
its child's, so that curve goes on across the init row.
This renders them as one markdown table per model.
"""
from __future__ import annotations

import json
from pathlib import Path


def curve_rows(card: dict) -> list[dict]:
    """The card's evaluation rows (init rows dropped), in step order."""
    hist = (card.get("training") or {}).get("history") or []
    return sorted((h for h in hist if "step" in h and "validity" in h), key=lambda h: (h["seconds"], h["step"]))


def render(store: Path, names: list[str] | None = None) -> str:
    cards = {p.stem: json.loads(p.read_text()) for p in sorted(Path(store).glob("*.json"))}
    names = names or sorted(cards, key=lambda n: (cards[n].get("kind", ""), int(cards[n].get("grid_size", 0))))
    out = ["# Learning curves", "",
           "Held-out validity during training (first `eval_mazes` eval mazes of the Table-1 split, 10 sampler "
           "steps, EMA weights), from each card's `training.history`; written by `python -m training curves`. "
           "CPU-hours = the training processes' CPU time (all threads) / 3600, counting the curriculum "
           "parents' compute and the periodic evaluations; rows written before that count existed "
           "(before commit 555c62b, 2026-12-15) use wall seconds × threads / 3600, pauses included.", ""]
    for name in names:
        card = cards.get(name)
        if card is None:
            continue
        tr = card.get("training") or {}
        threads = tr.get("threads") or 1
        members = (card.get("ensemble") or {}).get("members") or []
        if members:  # an ensemble (training.ensemble): its members' curves, one table each
            out += [f"## {name}", "", f"an ensemble of {len(members)} nets (the mean of their outputs), "
                    f"{tr.get('cpu_hours', '?')} CPU-hours in all (shared training counted once)", ""]
            for i, m in enumerate(members, 1):
                out += _header(f"Member {i} (`{m.get('source', '?')}`): ", m.get("training") or {})
                out += _table(m, (m.get("training") or {}).get("threads") or threads)
                out.append("")
            continue
        out += [f"## {name}", ""] + _header("", tr)
        out += _table(card, threads)
        out.append("")
    return "\n".join(out)


def _header(prefix: str, tr: dict) -> list[str]:
    """A curve's heading line (steps, CPU-hours, curriculum parents) and its table head."""
    parents = [f"`{h['init_from']}`" + (f" ({h['grown_blocks']} blocks grown, identity at first)"
                                        if h.get("grown_blocks") else "")
               + (" (x̂_0 input gained, zero weight at first)" if h.get("gained_self_cond") else "")
               for h in tr.get("history") or [] if "init_from" in h]
    return [prefix + f"{tr.get('steps', '?')} steps, {tr.get('cpu_hours', '?')} CPU-hours"
            + (f"; curriculum: started from {parents[0]}" if parents else "")
            + "".join(f"; then from {p}, step count from 0 again" for p in parents[1:]), "",
            "| step | CPU-hours | loss | validity % | single-path % |", "|---|---|---|---|---|"]


def _table(card: dict, threads: int) -> list[str]:
    return [f"| {h['step']} | {h.get('cpu_seconds', h['seconds'] * threads) / 3600:.3f} | {h.get('loss', float('nan')):.4f} "
            f"| {h['validity']:.1f} | {h['single_path']:.1f} |" for h in curve_rows(card)]


def write(store: Path, out: Path, names: list[str] | None = None) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(store, names))
    return out
