"""``python -m training eval``: the paper's Tables 2-4, the verified best-of-8
row and the generalisation report, on the exported models in model_store/.

Protocol (the paper's): Table-1 eval splits, raw output thresholded at 0, the
shared metrics module, one sample per maze unless stated.  Each table is
printed, and written as markdown + JSON under docs/results/ together with the
command line that produced it.
"""
from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from genplanner.guidance import FULL, guide_entry, guide_interval, guide_min_steps, load_planner
from genplanner.maze import Maze
from genplanner.metrics import summarize
from genplanner.symmetry import from_candidates, to_candidates
from genplanner.verifier import best_of

from .data import TABLE1, DataConfig, beyond_table1, ensure_dataset, table1_config
from .ensemble import member_calls
from .figures import render_all
from .generalisation import SPLITS as GENERALISATION_SPLITS, generalisation_split
from .generalisation import label as generalisation_label
from .predict import conditions, predict, score

# The paper's numbers: validity %, single-path %, length ratio, branch-rate %.
PAPER_T2 = {
    (8, "cnn"): (92.8, 89.2, 1.00, 0.29), (8, "flow"): (94.0, 92.4, 1.00, 0.26), (8, "diff"): (90.4, 77.2, 1.02, 1.95),
    (16, "cnn"): (74.0, 65.2, 1.00, 0.82), (16, "flow"): (88.6, 86.2, 1.01, 0.19), (16, "diff"): (84.6, 67.6, 1.03, 2.15),
    (32, "cnn"): (49.6, 45.2, 1.00, 0.42), (32, "flow"): (82.2, 81.6, 1.01, 0.05), (32, "diff"): (88.6, 82.8, 1.03, 0.44),
    (48, "cnn"): (38.7, 28.4, 1.00, 0.95), (48, "flow"): (88.0, 86.1, 1.02, 0.09), (48, "diff"): (89.0, 76.1, 1.04, 0.47),
}
PAPER_T3 = {"none": (0.0, 33.7, None, 0.18), "start_goal": (6.4, 6.3, 1.06, 0.03),
            "walls": (0.1, 73.3, 1.00, 0.22), "all": (88.0, 86.1, 1.02, 0.09)}
PAPER_T4 = {
    "flow": {50: (88.0, 86.1, 1.02, 0.09), 30: (87.7, 85.5, 1.02, 0.10), 20: (86.4, 84.6, 1.02, 0.10),
             10: (85.8, 83.0, 1.02, 0.15), 5: (79.1, 75.9, 1.01, 0.14), 1: (23.7, 20.4, 1.00, 0.65)},
    "diff": {50: (89.0, 76.1, 1.04, 0.47), 30: (88.0, 71.1, 1.04, 0.62), 20: (85.5, 65.6, 1.03, 0.71),
             10: (81.3, 52.0, 1.03, 1.27), 5: (65.7, 10.7, 1.03, 3.91), 1: (98.9, 0.0, 1.00, 71.05)},
}
SIZES = (8, 16, 32, 48)


def load_model(store: Path, name: str, guidance: bool = True):
    """(model, card) or None if the model is not in the store.  The model is the
    exported net, autoguided when its card names a guide and ``guidance`` is on
    (``genplanner.guidance``); the card then keeps its ``guidance`` entry, else
    the entry is dropped so labels say what ran."""
    path = store / f"{name}.pt"
    if not path.exists():
        return None
    module, card = load_planner(path, guidance=guidance)
    if not guidance:
        card = {k: v for k, v in card.items() if k != "guidance"}
    return module, card


def guidance_note(card: dict, steps: int | None = None) -> str:
    """' (ensemble: ...)' for an ensemble (``training.ensemble``), then
    ' (autoguided, w = 2: ...)' for a guided planner sampled with ``steps``
    steps, else '' (no guide, or a run too short for it: ``min_steps``)."""
    k = member_calls(card)
    note = (f" (ensemble: mean output of {k} nets, {k} network calls per planner call)" if k > 1 else "")
    return note + _guide_note(card, steps)


def _guide_note(card: dict, steps: int | None) -> str:
    entry = guide_entry(card)
    if entry is None:
        return ""
    min_steps = guide_min_steps(entry)
    if steps is not None and steps < min_steps:
        return ""
    guide_steps = entry.get("guide_steps")
    lo, hi = guide_interval(entry)
    where = "per step" if (lo, hi) == FULL else f"per step with t in [{lo:g}, {hi:g}], 1 elsewhere"
    guide = f", guide: {guide_steps:,}-step net" if guide_steps else ""
    runs = f"; runs of {min_steps}+ steps only" if min_steps > 1 else ""
    return f" (autoguided, w = {entry['weight']:g}{guide}; {member_calls(card) + 1} network calls {where}{runs})"


_load_model = load_model  # run_eval's own load_model fixes the guidance setting


def train_data_note(card: dict) -> str:
    """'' for a model trained on Table 1's data as it is, else a note: how many train
    mazes it saw, and whether its (last) run drew random dihedral transforms of them
    (``--augment``: still Table 1's mazes, but not the paper's protocol).  For an
    ensemble (``training.ensemble``), each member's note where they differ."""
    members = (card.get("ensemble") or {}).get("members")
    if members:
        notes = [_config_note(m["config"]) for m in members]
        if len(set(notes)) == 1:
            return f" ({notes[0]})" if notes[0] else ""
        return " (" + "; ".join(f"member {i}: {n or 'Table 1 data'}" for i, n in enumerate(notes, 1)) + ")"
    note = _config_note(card["config"])
    return f" ({note})" if note else ""


def _config_note(config: dict) -> str:
    d = DataConfig.from_dict(config["data"])
    notes = []
    if beyond_table1(d):
        base = TABLE1.get(d.size, {}).get("n_train")
        notes.append(f"{d.n_train:,} train mazes" + (f", Table 1: {base:,}" if base else ""))
    train_cfg = config.get("train", {})
    if train_cfg.get("augment"):
        notes.append("dihedral augmentation" + (", relabelled by A*" if train_cfg.get("relabel") else ""))
    if train_cfg.get("diff_weighting", "uniform") != "uniform":
        notes.append(f"{train_cfg['diff_weighting']} ε-loss weighting")
    if train_cfg.get("t1_fraction"):
        notes.append(f"{train_cfg['t1_fraction']:.0%} of rows at t=1")
    if train_cfg.get("length_power"):
        notes.append(f"mazes drawn ∝ path length^{train_cfg['length_power']:g}")
    if train_cfg.get("onpolicy_fraction"):
        notes.append(f"{train_cfg['onpolicy_fraction']:.0%} of rows on the sampler's own states")
    if train_cfg.get("onestep_fraction"):
        notes.append(f"{train_cfg['onestep_fraction']:.0%} of rows one-step, self-consistent targets"
                     + (f", rows whose plan is not single-path weighted ×{train_cfg['onestep_fail_weight']:g}"
                        if train_cfg.get("onestep_fail_weight", 1) != 1 else ""))
    return "; ".join(notes)


def _fmt(v, digits=2):
    return "—" if v is None else f"{v:.{digits}f}"


def _row(label: list[str], ours: dict | None, paper) -> str:
    cells = list(label)
    if ours is None:
        cells += ["not trained"] * 4
    else:
        cells += [_fmt(ours["validity"]), _fmt(ours["single_path"]), _fmt(ours["length_ratio"]),
                  _fmt(ours["branch_rate"])]
    cells += ["—"] * 4 if paper is None else [_fmt(paper[0]), _fmt(paper[1]), _fmt(paper[2]), _fmt(paper[3])]
    return "| " + " | ".join(cells) + " |"


HEAD = ("Validity % | Single-Path % | Length Ratio | Branch-Rate % | "
        "paper Validity | paper Single-Path | paper LR | paper BR")


def evaluate(kind, module, arrays, steps, limit, samples: int = 1, seed: int = 0) -> dict:
    """Metrics of one split's first ``limit`` mazes (all: None).  samples > 1:
    verified best-of-K, candidate i on symmetry i mod 8 of the maze
    (:mod:`genplanner.symmetry`; square mazes only)."""
    n = len(arrays["walls"]) if limit is None else min(limit, len(arrays["walls"]))
    t0 = time.time()
    if samples == 1:
        res = score(arrays, predict(kind, module, arrays, n=n, steps=steps, seed=seed))
        valid_any = None
    else:
        res, valid_any = [], 0
        g = torch.Generator().manual_seed(seed)
        from genplanner.samplers import sample
        per_call = max(1, 96 // samples)  # mazes per batch: all K candidates of a maze in one call
        with torch.inference_mode():
            for i0 in range(0, n, per_call):
                idx = slice(i0, min(n, i0 + per_call))
                # candidate i of a maze sees symmetry i mod 8 of it (genplanner.symmetry)
                cond = torch.cat([to_candidates(c, samples) for c in conditions(arrays, idx)])
                x, _ = sample(kind, module, cond, steps, g)
                x = torch.stack([from_candidates(xm) for xm in x.reshape(-1, samples, *x.shape[1:])])
                x = x[:, :, 0].numpy()
                for j, i in enumerate(range(idx.start, idx.stop)):
                    maze = Maze.from_masks(arrays["walls"][i], arrays["start"][i], arrays["goal"][i])
                    _, best, n_valid = best_of(maze, x[j], int(arrays["length"][i]))
                    res.append(best)
                    valid_any += n_valid > 0
    row = summarize(res)
    row.update(steps=steps, samples=samples, seconds=round(time.time() - t0, 1))
    if valid_any is not None:
        row["any_valid"] = 100.0 * valid_any / n
    return row


T4_KINDS = ("flow", "diff")
ONE_STEP_48 = "flow-48-1step"  # a one-step student of flow-48 (training.onestep), if the store has one
T4_STEPS = (50, 30, 20, 10, 5, 1)


def run_eval(args) -> dict:
    store, out = Path(args.store), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = tuple(getattr(args, "sizes", None) or SIZES)
    needed = set(sizes)
    if {"3", "4", "generalisation"} & set(args.tables):
        needed.add(48)  # these tables are at 48x48
    if getattr(args, "figures", False):
        needed |= {32, 48}
    data = {s: ensure_dataset(table1_config(s, args.seed, args.density), args.data_dir)["eval"] for s in needed}
    guidance = not getattr(args, "no_guidance", False)
    t4_kinds = tuple(getattr(args, "kinds", None) or T4_KINDS)
    t4_steps = tuple(getattr(args, "steps", None) or T4_STEPS)
    if bad := [k for k in t4_kinds if k not in T4_KINDS]:
        raise ValueError(f"Table 4 kinds are {T4_KINDS}, got {bad}")
    if bad := [n for n in t4_steps if n not in T4_STEPS]:
        raise ValueError(f"Table 4 step counts are the paper's {T4_STEPS}, got {bad}")

    def load_model(store, name):  # every table here samples with the same guidance setting
        return _load_model(store, name, guidance)

    results: dict = {"command": "python -m training eval " + " ".join(sys.argv[2:] if sys.argv[1:2] == ["eval"] else []),
                     "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                     "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads",
                     "limit": args.limit, "guidance": guidance, "tables": {}}
    md = [f"# Results\n\nCommand: `{results['command']}`  \nDate: {results['date']}  \nMachine: {results['machine']}  \n"
          f"Eval mazes per row: {'all (Table 1 eval split)' if args.limit is None else f'first {args.limit} of each eval split'}  \n"
          f"Guidance: {'as each card says (genplanner.guidance; guided rows are marked)' if guidance else 'off (--no-guidance): every row is the plain net'}\n"]

    if "2" in args.tables:
        md += ["## Table 2 — CNN / DiffPlanner / FlowPlanner (single sample, card default steps; the paper used 50)\n",
               f"| Size | Model | Steps | {HEAD} |", "|" + "---|" * 11]
        t2 = {}
        for size in sizes:
            for kind in ("cnn", "diff", "flow"):
                loaded = load_model(store, f"{kind}-{size}")
                row, label = None, kind
                if loaded:
                    module, card = loaded
                    row = evaluate(kind, module, data[size], card["default_steps"], args.limit)
                    label = kind + train_data_note(card) + guidance_note(card, card["default_steps"])
                    row["train_mazes"] = card["config"]["data"]["n_train"]
                    row["augment"] = bool(card["config"].get("train", {}).get("augment"))
                    t2[f"{kind}-{size}"] = row
                steps = "—" if row is None else str(row["steps"])
                md.append(_row([f"{size}×{size}", label, steps], row, PAPER_T2[(size, kind)]))
                print(md[-1], flush=True)
        results["tables"]["2"] = t2

    if "3" in args.tables:
        md += ["\n## Table 3 — conditioning ablation, FlowPlanner 48×48, 10 steps\n",
               f"| Conditioning | {HEAD} |", "|" + "---|" * 9]
        t3 = {}
        for cond in ("none", "start_goal", "walls", "all"):
            loaded = load_model(store, "flow-48" + ("" if cond == "all" else f"-{cond}"))
            row = evaluate("flow", loaded[0], data[48], 10, args.limit) if loaded else None
            t3[cond] = row
            md.append(_row([cond + (guidance_note(loaded[1], 10) if loaded else "")], row, PAPER_T3[cond]))
            print(md[-1], flush=True)
        results["tables"]["3"] = t3

    if "4" in args.tables:
        md += ["\n## Table 4 — sampling steps at 48×48 (single sample)\n",
               f"| Model | Steps | {HEAD} |", "|" + "---|" * 10]
        t4 = {}
        for kind in t4_kinds:
            loaded = load_model(store, f"{kind}-48")
            for steps in t4_steps:
                row = evaluate(kind, loaded[0], data[48], steps, args.limit) if loaded else None
                t4[f"{kind}-{steps}"] = row
                md.append(_row([kind + (guidance_note(loaded[1], steps) if loaded else ""), str(steps)], row,
                               PAPER_T4[kind][steps]))
                print(md[-1], flush=True)
        student = load_model(store, ONE_STEP_48) if "flow" in t4_kinds and 1 in t4_steps else None
        if student:  # the one-step student (training.onestep) beside the flow's own 1-step row
            t4["flow-1step-1"] = row = evaluate("flow", student[0], data[48], 1, args.limit)
            md.append(_row([f"flow, one-step student `{ONE_STEP_48}`" + train_data_note(student[1]), "1"], row,
                           PAPER_T4["flow"][1]))
            print(md[-1], flush=True)
        results["tables"]["4"] = t4

    verifier_tables = {  # table -> (kind, steps, heading)
        "verifier": ("flow", 10, "Verified best-of-8 (FlowPlanner, 10 Euler steps, 8 candidates in one batch; "
                                 "candidate i on symmetry i of the maze, genplanner.symmetry)"),
        "verifier-cnn": ("cnn", 1, "Verified best-of-8, CNN baseline (one pass per candidate; the 8 candidates are "
                                   "the 8 symmetries of the maze, genplanner.symmetry, so they differ though the net "
                                   "is deterministic)"),
    }
    for table, (kind, steps, heading) in verifier_tables.items():
        if table not in args.tables:
            continue
        md += [f"\n## {heading}\n", f"| Size | {HEAD} |", "|" + "---|" * 9]
        tv = {}
        for size in sizes:
            loaded = load_model(store, f"{kind}-{size}")
            row = evaluate(kind, loaded[0], data[size], steps, args.limit, samples=8) if loaded else None
            tv[str(size)] = row
            md.append(_row([f"{size}×{size}" + (guidance_note(loaded[1], steps) if loaded else "")], row, None))
            print(md[-1], flush=True)
        results["tables"][table] = tv

    if "generalisation" in args.tables:
        loaded = load_model(store, "flow-48")
        md += ["\n## Generalisation — FlowPlanner 48×48 on unseen maze distributions (10 steps)"
               + (guidance_note(loaded[1], 10) if loaded else "") + "\n",
               f"| Mazes | {HEAD} |", "|" + "---|" * 9]
        tg = {}
        n = args.limit or 200
        for name in GENERALISATION_SPLITS:
            row = evaluate("flow", loaded[0], generalisation_split(name, 48, n), 10, None) if loaded else None
            tg[name] = row
            md.append(_row([generalisation_label(name)], row, None))
        results["tables"]["generalisation"] = tg

    if getattr(args, "figures", False):
        md += ["\n## Figures\n"] + [f"![{p.stem}]({p.name})" for p in render_all(store, data, out, load_model)]

    tag = "_".join(args.tables) + ("" if sizes == SIZES else "_size" + "-".join(map(str, sizes)))
    if "4" in args.tables and (t4_kinds, t4_steps) != (T4_KINDS, T4_STEPS):  # a part of Table 4
        tag += "_" + "-".join(t4_kinds) + "_steps" + "-".join(map(str, t4_steps))
    tag += "" if guidance else "_unguided"
    (out / f"tables_{tag}.md").write_text("\n".join(md) + "\n")
    (out / f"tables_{tag}.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out / f'tables_{tag}.md'}")
    return results
