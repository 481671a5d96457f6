"""``python -m training {data,train,reflow,distill,eval,export,soup,ensemble,guide,shift,curves} ...`` — see README."""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import torch

from genplanner import exported

from .data import TABLE1, ensure_dataset, parse_density, table1_config
from .objectives import DIFF_WEIGHTINGS
from .onestep import LOSSES as ONESTEP_LOSSES


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data-dir", type=Path, default=Path("data"), help="where datasets are cached (default: data/)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--density", type=parse_density, default=(0.3, 0.3),
                   help="wall probability p, or a range lo:hi sampled per maze (default 0.3)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: all cores)")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _flow_teacher(ap: argparse.ArgumentParser, args):
    """(teacher, dataset config, train split) for ``reflow`` and ``distill``:
    the exported FlowPlanner ``--teacher`` names (its card beside it), sampling
    as it is served, on its card's Euler times."""
    from genplanner.guidance import with_sampling
    card_path = args.teacher.with_suffix(".json")
    if not args.teacher.exists() or not card_path.exists():
        ap.error(f"--teacher: {args.teacher} and its card {card_path} must both exist")
    card = json.loads(card_path.read_text())
    if card.get("kind") != "flow":
        ap.error(f"--teacher must be a FlowPlanner, {args.teacher} is {card.get('kind')!r}")
    cfg = table1_config(card["grid_size"], args.seed, args.density, args.n_train)
    try:
        teacher = with_sampling(exported.load(args.teacher), card)
    except RuntimeError as e:
        ap.error(f"--teacher: {e}")
    return teacher, cfg, ensure_dataset(cfg, args.data_dir)["train"]


def _teacher_sha256(ap: argparse.ArgumentParser, flag: str, path: Path | None, loader) -> str:
    """The teacher sha256 recorded in a couplings or targets file ("" without one);
    a usage error naming ``flag`` when ``loader`` cannot read it."""
    if path is None:
        return ""
    try:
        return loader(path)[1]["teacher_sha256"]
    except (OSError, ValueError) as e:
        ap.error(f"{flag}: {e}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training")
    sub = ap.add_subparsers(dest="cmd", required=True)

    d = sub.add_parser("data", help="generate (or check) the Table-1 datasets")
    d.add_argument("--size", type=int, nargs="+", default=sorted(TABLE1))
    _common(d)

    t = sub.add_parser("train", help="train one model")
    t.add_argument("--model", choices=["flow", "diff", "cnn"], required=True)
    t.add_argument("--size", type=int, choices=sorted(TABLE1), required=True)
    t.add_argument("--steps", type=int, default=3000, help="total optimizer steps")
    t.add_argument("--batch-size", type=int, default=32)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--ema-decay", type=float, default=0.999)
    t.add_argument("--warmup", type=int, default=200)
    t.add_argument("--cooldown", type=int, default=0,
                   help="decay the lr linearly to 0 over the last N steps before --steps")
    t.add_argument("--augment", action="store_true", help="random dihedral transform per batch")
    t.add_argument("--relabel", action="store_true",
                   help="with --augment: train on each transformed maze's own A* path (the eval split's "
                        "tie-break), not on the transformed path")
    t.add_argument("--precision", choices=["auto", "fp32", "bf16"], default="auto")
    t.add_argument("--diff-weighting", choices=DIFF_WEIGHTINGS, default="uniform",
                   help="diff only: uniform is the paper's ε-MSE; snr-trunc weighs step i by "
                        "clamp(1/SNR, 1, 10) (an x0-error at high noise; training.objectives)")
    t.add_argument("--couplings", type=Path, default=None,
                   help="flow only: train on reflow pairs (noise, verified teacher plan) from `reflow` "
                        "instead of independent noise (training.reflow)")
    t.add_argument("--t1-fraction", type=float, default=0.0,
                   help="flow only: share of rows trained at t=1, the one-step sampler's only call")
    t.add_argument("--length-power", type=float, default=0.0,
                   help="draw train mazes with probability proportional to (A* path length)^P, "
                        "favouring long routes (0: uniform, the paper's; still Table 1's mazes)")
    t.add_argument("--onpolicy-fraction", type=float, default=0.0,
                   help="flow only: share of each batch trained on the states the net's own Euler sampler "
                        "reaches, toward the shortest route nearest its estimate (training.onpolicy)")
    t.add_argument("--onpolicy-steps", type=int, default=10,
                   help="with --onpolicy-fraction: the Euler run those states come from (default 10)")
    t.add_argument("--onpolicy-loss", choices=["velocity", "x0"], default="velocity",
                   help="with --onpolicy-fraction: MSE to the velocity (the flow's loss) or to the plan "
                        "x̂_0 (t² times it: late states do not outweigh the batch)")
    t.add_argument("--onestep-fraction", type=float, default=0.0,
                   help="flow only: share of each batch trained at t=1 (the one-step sampler's call) toward the "
                        "shortest route its own estimate favours, not A*'s tie-break (training.onestep)")
    t.add_argument("--onestep-loss", choices=ONESTEP_LOSSES, default="mse",
                   help="with --onestep-fraction: MSE of x̂_0 to the ±1 route, or the squared hinge "
                        "relu(1 - y x̂_0)², zero once a cell is past its target (training.onestep)")
    t.add_argument("--onestep-lean", type=int, default=1, metavar="M",
                   help="with --onestep-fraction: choose each one-step row's route from the mean x̂_0 over M "
                        "noises (its own, its negation, then antithetic pairs; training.onestep); 1 = its own")
    t.add_argument("--onestep-fail-weight", type=float, default=1.0, metavar="W",
                   help="with --onestep-fraction: a one-step row whose own plan is not single-path counts W times "
                        "(training.onestep); 1 = every row alike")
    t.add_argument("--onestep-cell-weight", type=float, default=1.0, metavar="V",
                   help="with --onestep-fraction: a one-step cell whose sign (the plan) disagrees with its target "
                        "counts V times in its row (training.onestep); 1 = every cell alike")
    t.add_argument("--onestep-tie-noise", type=float, default=0.0, metavar="D",
                   help="with --onestep-fraction: choose each one-step row's route from x̂_0 + D x_1, so near-ties "
                        "(a hedged turn) go to the cell of larger noise (training.onestep); 0 = x̂_0 alone")
    t.add_argument("--onestep-tie-right", type=float, default=0.0, metavar="D",
                   help="with --onestep-fraction: each column further right counts as D more belief when each "
                        "one-step row's route is chosen, so a hedged turn goes right for every noise "
                        "(training.onestep); 0 = none")
    t.add_argument("--onestep-targets", type=Path, default=None,
                   help="with --onestep-fraction: fixed routes per maze from `distill` (a teacher's verified "
                        "best-of-K) instead of the route the row's own estimate favours; trains on those mazes only")
    t.add_argument("--n-train", type=int, default=None,
                   help="train mazes (default: Table 1's count; more is data beyond Table 1, and the results tables say so)")
    t.add_argument("--conditioning", choices=["all", "walls", "start_goal", "none"], default="all",
                   help="condition channels shown to the net (Table 3 ablation)")
    t.add_argument("--self-cond", action="store_true", default=None,
                   help="flow only: the net also sees its previous x̂_0 (genplanner.selfcond); with --init "
                        "from a net without it, the new input starts at zero weight")
    t.add_argument("--base-channels", type=int, default=None)
    t.add_argument("--res-blocks", type=int, default=None,
                   help="res blocks per level (default 1; --resume keeps the saved run's; above the --init parent's grows it)")
    t.add_argument("--attn-levels", type=int, nargs="+", default=None,
                   help="U-Net levels with self-attention after each block (0 = full resolution; default 3). "
                        "With --init, attention the weights lack starts as the identity")
    t.add_argument("--eval-every", type=int, default=500)
    t.add_argument("--ckpt-every", type=int, default=250)
    t.add_argument("--train-seed", type=int, default=0)
    t.add_argument("--runs", type=Path, default=Path("runs"), help="checkpoint folder (default runs/)")
    t.add_argument("--name", default=None, help="run name (default KIND-SIZE[-CONDITIONING])")
    t.add_argument("--resume", action="store_true",
                   help="continue runs/NAME/last.pt exactly, else warm-restart from model_store/NAME.pt")
    t.add_argument("--init", type=Path, default=None, help="initial weights (checkpoint or exported model), e.g. a smaller size")
    t.add_argument("--store", type=Path, default=Path("model_store"))
    t.add_argument("--max-minutes", type=float, default=None, help="stop (and checkpoint) after this long")
    t.add_argument("--no-progress", action="store_true")
    _common(t)

    r = sub.add_parser("reflow", help="reflow couplings: noises and the verified plans a FlowPlanner makes from them")
    r.add_argument("--teacher", type=Path, required=True, help="an exported FlowPlanner, e.g. model_store/flow-48.pt")
    r.add_argument("--out", type=Path, required=True, help="the couplings .npz to write")
    r.add_argument("--steps", type=int, default=10, help="the teacher's Euler steps")
    r.add_argument("--tries", type=int, default=4, help="noises drawn per maze until a plan is valid and single-path")
    r.add_argument("--limit", type=int, default=None, help="only the first N train mazes")
    r.add_argument("--n-train", type=int, default=None, help="train mazes (default: Table 1's count)")
    _common(r)

    ds = sub.add_parser("distill", help="fixed one-step targets: the shortest route nearest a FlowPlanner's "
                                        "verified best-of-K plan for each train maze (training.distill)")
    ds.add_argument("--teacher", type=Path, required=True, help="an exported FlowPlanner, e.g. model_store/flow-48-1step.pt")
    ds.add_argument("--out", type=Path, required=True, help="the targets .npz to write")
    ds.add_argument("--samples", type=_positive_int, default=8, help="candidates per maze (candidate i on symmetry i mod 8)")
    ds.add_argument("--steps", type=_positive_int, default=1, help="the teacher's Euler steps per candidate")
    ds.add_argument("--sample-seed", type=int, default=0, help="seed of the candidates' noise")
    ds.add_argument("--limit", type=_positive_int, default=None, help="only the first N train mazes")
    ds.add_argument("--n-train", type=int, default=None, help="train mazes (default: Table 1's count)")
    _common(ds)

    e = sub.add_parser("eval", help="the paper's tables on the committed checkpoints")
    e.add_argument("--store", type=Path, default=Path("model_store"))
    e.add_argument("--out", type=Path, default=Path("docs/results"))
    e.add_argument("--tables", nargs="+", default=["2", "3", "4", "verifier"],
                   help="which tables: 2 3 4 verifier verifier-cnn generalisation")
    e.add_argument("--limit", type=int, default=None, help="evaluate only the first N eval mazes")
    e.add_argument("--sizes", type=int, nargs="+", default=None, help="grid sizes for Table 2 / verifier (default all)")
    e.add_argument("--figures", action="store_true", help="also render the Fig. 4/5/6 PNGs")
    e.add_argument("--kinds", nargs="+", default=None, choices=["flow", "diff"],
                   help="Table 4: only these models (default flow diff)")
    e.add_argument("--steps", type=int, nargs="+", default=None, choices=[50, 30, 20, 10, 5, 1],
                   help="Table 4: only these of the paper's step counts 50 30 20 10 5 1 (default all); "
                        "a part of Table 4 gets its own file, e.g. tables_4_size48_diff_steps50.md")
    e.add_argument("--no-guidance", action="store_true",
                   help="sample every planner without the guide its card names (files get an _unguided suffix)")
    _common(e)

    x = sub.add_parser("export", help="TorchScript + model card into model_store/")
    x.add_argument("checkpoints", type=Path, nargs="*", help="runs/NAME/last.pt files")
    x.add_argument("--refresh-latency", action="store_true",
                   help="only re-measure the per-call latency in every card of --store (only --name's with --name)")
    x.add_argument("--store", type=Path, default=Path("model_store"))
    x.add_argument("--name", default=None,
                   help="store name (default KIND-SIZE[-CONDITIONING]; one checkpoint only), e.g. flow-48-reflow")
    x.add_argument("--eval-mazes", type=_positive_int, default=None, help="score the card on the first N eval mazes (default all)")
    x.add_argument("--storage", choices=sorted(exported.STORAGE), default=exported.DEFAULT_STORAGE,
                   help="dtype the weights are stored in (loaded back as float32; genplanner.exported)")
    _common(x)

    sp = sub.add_parser("soup", help="average the EMA weights of several nets into one run checkpoint (training.soup)")
    sp.add_argument("sources", type=Path, nargs="+",
                    help="run checkpoints (runs/NAME/last.pt) or exported models (card beside them), one architecture")
    sp.add_argument("--out", type=Path, required=True, help="the soup's checkpoint, e.g. runs/soup/last.pt")

    en = sub.add_parser("ensemble", help="export the mean output of several exported nets as one model (training.ensemble)")
    en.add_argument("sources", type=Path, nargs="+", help="exported models (.pt, card beside each) of one kind, size and input")
    en.add_argument("--name", required=True, help="store name of the ensemble, e.g. flow-32")
    en.add_argument("--store", type=Path, default=Path("model_store"))
    en.add_argument("--labels", nargs="+", default=None,
                    help="where each source came from, one per source, for the card (default: the paths)")
    en.add_argument("--eval-mazes", type=_positive_int, default=None, help="score the card on the first N eval mazes (default all)")
    en.add_argument("--storage", choices=sorted(exported.STORAGE), default=exported.DEFAULT_STORAGE,
                    help="dtype the weights are stored in (loaded back as float32; genplanner.exported)")
    _common(en)

    gd = sub.add_parser("guide", help="give an exported planner an autoguidance guide (training.guide)")
    gd.add_argument("name", help="the planner in --store, e.g. flow-48")
    gd.add_argument("--guide", type=Path, default=None,
                    help="an exported net of the same kind and size (and its card beside it), e.g. an older export")
    gd.add_argument("--weight", type=float, default=2.0, help="guidance weight w >= 1 (default 2; 1 = no guidance)")
    gd.add_argument("--interval", type=float, nargs=2, default=[0.0, 1.0], metavar=("LO", "HI"),
                    help="guide only the steps whose network time t (0..1, noise at 1) is in [LO, HI] (default 0 1)")
    gd.add_argument("--min-steps", type=int, default=1, metavar="N",
                    help="guide only runs of at least N sampler steps; shorter runs use the planner alone (default 1)")
    gd.add_argument("--source", default="", help="where the guide came from, for the card (e.g. a git revision)")
    gd.add_argument("--remove", action="store_true", help="drop the planner's guide instead")
    gd.add_argument("--store", type=Path, default=Path("model_store"))
    gd.add_argument("--eval-mazes", type=_positive_int, default=None, help="score the guided planner on the first N eval mazes")
    _common(gd)

    sh = sub.add_parser("shift", help="set the Euler time shift an exported FlowPlanner is sampled with (training.shift)")
    sh.add_argument("name", help="the flow planner in --store, e.g. flow-48")
    sh.add_argument("--time-shift", type=float, default=None,
                    help="s > 0: Euler times t' = s t / (1 + (s - 1) t); s > 1 puts more steps near the noise end")
    sh.add_argument("--remove", action="store_true", help="back to the uniform schedule")
    sh.add_argument("--source", default="", help="where the choice was made, for the card")
    sh.add_argument("--store", type=Path, default=Path("model_store"))
    sh.add_argument("--eval-mazes", type=_positive_int, default=None, help="score the shifted planner on the first N eval mazes")
    _common(sh)

    c = sub.add_parser("curves", help="learning curves (validity vs CPU-hours) from the model cards")
    c.add_argument("--store", type=Path, default=Path("model_store"))
    c.add_argument("--out", type=Path, default=Path("docs/results/learning_curves.md"))

    args = ap.parse_args(argv)
    if getattr(args, "threads", None):
        torch.set_num_threads(args.threads)

    if args.cmd == "data":
        import time
        for size in args.size:
            t0 = time.time()
            data = ensure_dataset(table1_config(size, args.seed, args.density), args.data_dir)
            print(f"{size}x{size}: {len(data['train']['walls'])} train / {len(data['eval']['walls'])} eval "
                  f"({time.time() - t0:.1f} s)")
        return 0

    if args.cmd == "train":
        from .train import RunConfig, TrainConfig, model_config_for, model_name, resumed_model_shape, train
        name = args.name or model_name(args.model, args.size, args.conditioning, bool(args.self_cond))
        attn = tuple(sorted(set(args.attn_levels))) if args.attn_levels is not None else None
        overrides = {k: v for k, v in (("base_channels", args.base_channels), ("res_blocks", args.res_blocks),
                                       ("attn_levels", attn), ("self_cond", args.self_cond)) if v is not None}
        if args.self_cond and args.model != "flow":
            ap.error("--self-cond is for the flow model only")
        if args.resume:  # continue the saved net's shape unless told otherwise
            overrides = {**resumed_model_shape(args.runs / name / "last.pt", args.store / f"{name}.pt"), **overrides}
        try:
            mcfg = model_config_for(args.model, conditioning=args.conditioning, **overrides)
        except ValueError as e:
            ap.error(str(e))
        from .distill import load_targets
        from .reflow import load_couplings
        teacher = _teacher_sha256(ap, "--couplings", args.couplings, load_couplings)
        targets_teacher = _teacher_sha256(ap, "--onestep-targets", args.onestep_targets, load_targets)
        try:
            tcfg = TrainConfig(kind=args.model, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                               warmup=args.warmup, cooldown=args.cooldown, ema_decay=args.ema_decay,
                               seed=args.train_seed, augment=args.augment, relabel=args.relabel,
                               diff_weighting=args.diff_weighting,
                               couplings=str(args.couplings or ""), couplings_teacher=teacher,
                               t1_fraction=args.t1_fraction, length_power=args.length_power,
                               onpolicy_fraction=args.onpolicy_fraction, onpolicy_steps=args.onpolicy_steps,
                               onpolicy_loss=args.onpolicy_loss, onestep_fraction=args.onestep_fraction,
                               onestep_loss=args.onestep_loss, onestep_lean=args.onestep_lean,
                               onestep_fail_weight=args.onestep_fail_weight,
                               onestep_tie_noise=args.onestep_tie_noise,
                               onestep_tie_right=args.onestep_tie_right,
                               onestep_cell_weight=args.onestep_cell_weight,
                               onestep_targets=str(args.onestep_targets or ""),
                               onestep_targets_teacher=targets_teacher,
                               precision=args.precision, eval_every=args.eval_every, ckpt_every=args.ckpt_every)
        except ValueError as e:
            ap.error(str(e))
        run = RunConfig(table1_config(args.size, args.seed, args.density, args.n_train), mcfg, tcfg)
        try:
            st = train(run, args.runs / name, args.data_dir, resume=args.resume, init=args.init,
                       store_file=args.store / f"{name}.pt", max_minutes=args.max_minutes,
                       progress=not args.no_progress)
        except ValueError as e:  # a run that cannot start as asked (e.g. a resume with other inputs)
            ap.error(str(e))
        print(json.dumps({"name": name, "step": st.step, "seconds": round(st.train_seconds, 1),
                          "last_eval": st.history[-1] if st.history else None}))
        return 0

    if args.cmd == "export":
        from .export import export, refresh_latency
        if args.refresh_latency:
            try:
                print("\n".join(refresh_latency(args.store, [args.name] if args.name else None)))
            except FileNotFoundError as e:
                ap.error(str(e))
            return 0
        if args.name and len(args.checkpoints) != 1:
            ap.error("--name exports exactly one checkpoint")
        for ck in args.checkpoints:
            out = export(ck, args.store, args.data_dir, name=args.name, eval_mazes=args.eval_mazes,
                         storage=args.storage)
            card = json.loads(out.with_suffix(".json").read_text())
            print(f"{out}: validity {card['eval']['validity']:.1f}% single-path {card['eval']['single_path']:.1f}% "
                  f"({card['eval']['n']} mazes, {card['default_steps']} steps)")
        return 0

    if args.cmd == "soup":
        from .soup import write_soup
        try:
            sd = write_soup(args.sources, args.out)
        except (ValueError, FileNotFoundError) as e:
            ap.error(str(e))
        print(f"{args.out}: mean of {len(args.sources)} nets, {sd['cpu_seconds'] / 3600:.2f} CPU-h in all")
        return 0

    if args.cmd == "ensemble":
        from .ensemble import build
        try:
            out = build(args.sources, args.store, args.name, args.data_dir, eval_mazes=args.eval_mazes,
                        storage=args.storage, labels=args.labels)
        except ValueError as e:
            ap.error(str(e))
        card = json.loads(out.with_suffix(".json").read_text())
        print(f"{out}: mean of {len(args.sources)} nets, validity {card['eval']['validity']:.1f}% single-path "
              f"{card['eval']['single_path']:.1f}% ({card['eval']['n']} mazes, {card['default_steps']} steps), "
              f"{card['training']['cpu_hours']:.2f} CPU-h in all")
        return 0

    if args.cmd == "guide":
        from .guide import attach, remove
        if args.remove:
            print(f"{args.name}: guide removed" if remove(args.store, args.name) else f"{args.name} had no guide")
            return 0
        if args.guide is None:
            ap.error("guide: --guide PATH is required (or --remove)")
        try:
            entry = attach(args.store, args.name, args.guide, args.weight, args.data_dir,
                           eval_mazes=args.eval_mazes, source=args.source, interval=args.interval,
                           min_steps=args.min_steps)
        except ValueError as e:
            ap.error(str(e))
        ev = entry["eval"]
        print(f"{args.name} guided by {entry['guide']} (w = {entry['weight']:g}, t in {entry['interval']}, runs of {entry['min_steps']}+ steps): validity {ev['validity']:.1f}% "
              f"single-path {ev['single_path']:.1f}% ({ev['n']} mazes, {ev['steps']} steps), "
              f"{entry['latency_ms_per_call']['batch_1']} ms per step at batch 1")
        return 0

    if args.cmd == "shift":
        from .shift import remove as remove_shift, set_shift
        if args.remove:
            print(f"{args.name}: uniform schedule" if remove_shift(args.store, args.name) else f"{args.name} had no time shift")
            return 0
        if args.time_shift is None:
            ap.error("shift: --time-shift S is required (or --remove)")
        try:
            ev = set_shift(args.store, args.name, args.time_shift, args.data_dir, eval_mazes=args.eval_mazes,
                           source=args.source)
        except ValueError as e:
            ap.error(str(e))
        print(f"{args.name} sampled with time shift {args.time_shift:g}{' (guided)' if ev['guided'] else ''}: "
              f"validity {ev['validity']:.1f}% single-path {ev['single_path']:.1f}% ({ev['n']} mazes, {ev['steps']} steps)")
        return 0

    if args.cmd == "reflow":
        import time
        from genplanner.samplers import time_shift

        from .export import sha256
        from .reflow import make_couplings, save_couplings
        teacher, cfg, train_split = _flow_teacher(ap, args)
        n = len(train_split["walls"]) if args.limit is None else min(args.limit, len(train_split["walls"]))
        t0 = time.time()
        try:
            pairs = make_couplings(teacher, train_split, steps=args.steps, tries=args.tries, seed=args.seed, n=n)
        except ValueError as e:
            ap.error(str(e))
        meta = {"teacher": str(args.teacher), "teacher_sha256": sha256(args.teacher), "steps": args.steps,
                "teacher_time_shift": time_shift(teacher),
                "tries": args.tries, "seed": args.seed, "mazes": n, "data": asdict(cfg)}
        save_couplings(args.out, pairs, meta)
        first = int((pairs["tries_used"] == 1).sum())
        print(json.dumps({"out": str(args.out), "pairs": len(pairs["maze_index"]), "mazes": n,
                          "first_try": first, "seconds": round(time.time() - t0, 1)}))
        return 0

    if args.cmd == "distill":
        import time

        from .distill import make_targets, save_targets, summary
        from .export import sha256
        teacher, cfg, train_split = _flow_teacher(ap, args)
        t0 = time.time()

        def report(done, n):
            if done % 600 < 12 or done == n:
                print(f"{done}/{n} mazes ({time.time() - t0:.0f} s)", flush=True)
        try:
            tg = make_targets(teacher, train_split, samples=args.samples, steps=args.steps,
                              seed=args.sample_seed, n=args.limit, progress=report)
        except ValueError as e:
            ap.error(str(e))
        meta = {"teacher": str(args.teacher), "teacher_sha256": sha256(args.teacher), "samples": args.samples,
                "steps": args.steps, "sample_seed": args.sample_seed, "mazes": len(tg["maze_index"]),
                "data": asdict(cfg)}
        save_targets(args.out, tg, meta)
        print(json.dumps({"out": str(args.out), **summary(tg), "seconds": round(time.time() - t0, 1)}))
        return 0

    if args.cmd == "curves":
        from .curves import write
        print(write(args.store, args.out))
        return 0

    if args.cmd == "eval":
        from .evaluate import run_eval
        try:
            run_eval(args)
        except ValueError as e:
            ap.error(str(e))
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
