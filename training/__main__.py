"""``python -m training {data,train,eval,export,soup,ensemble,guide,curves} ...`` — see README."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from genplanner import exported

from .data import TABLE1, ensure_dataset, parse_density, table1_config
from .objectives import DIFF_WEIGHTINGS
from .onestep import LOSSES as ONESTEP_LOSSES
from .onpolicy import LOSSES as ONPOLICY_LOSSES


def _fmt(prog: str) -> argparse.HelpFormatter:
    """Help with each option on one line where it fits (a verb's help fits a screen)."""
    return argparse.HelpFormatter(prog, max_help_position=30)


def _common(p: argparse.ArgumentParser, dataset: bool = True) -> None:
    p.add_argument("--data-dir", type=Path, default=Path("data"), metavar="DIR", help="dataset cache (default data/)")
    if dataset:  # the verbs that name a dataset themselves (the others read it from a checkpoint or card)
        p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
        p.add_argument("--density", type=parse_density, default=(0.3, 0.3), metavar="P",
                       help="wall probability, or lo:hi (default 0.3)")
    p.add_argument("--threads", type=int, default=None, metavar="N", help="torch threads (default: all cores)")


def _family_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--family", default="", metavar="NAME",
                   help="maze families: mix, or one (training.family_data)")


def _data_config(args, size: int):
    """The dataset a data/train command names: Table 1's, or the families' (--family) with Table 1's sizes."""
    from dataclasses import replace

    from .family_data import check_family_tag
    cfg = table1_config(size, args.seed, args.density, args.n_train)
    if not args.family:
        return cfg
    check_family_tag(args.family)
    return replace(cfg, family=args.family, density=(0.0, 0.0), n_eval=500)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def verb(name: str, help: str, usage: str | None = None) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, usage=usage, formatter_class=_fmt)

    d = verb("data", "generate (or check) the Table-1 datasets")
    d.add_argument("--size", type=int, nargs="+", default=sorted(TABLE1), metavar="N", help="grid sizes (default all)")
    d.add_argument("--n-train", type=int, default=None, metavar="N", help="train mazes (default: Table 1's)")
    _family_option(d)
    _common(d)

    t = verb("train", "train one model (docs/training.md)",
             usage="python -m training train --model KIND --size N [options]")
    t.add_argument("--model", choices=["flow", "diff", "cnn"], required=True)
    t.add_argument("--size", type=int, choices=sorted(TABLE1), required=True)
    t.add_argument("--steps", type=int, default=3000, metavar="N", help="total optimizer steps (default 3000)")
    t.add_argument("--batch-size", type=int, default=32, metavar="N", help="per process (default 32)")
    t.add_argument("--lr", type=float, default=1e-3, help="peak learning rate (default 1e-3)")
    t.add_argument("--ema-decay", type=float, default=0.999, metavar="D", help="(default 0.999)")
    t.add_argument("--warmup", type=int, default=200, metavar="N", help="linear lr warm-up steps (default 200)")
    t.add_argument("--cooldown", type=int, default=0, metavar="N", help="linear lr decay to 0 over the last N steps")
    t.add_argument("--augment", action="store_true", help="a random dihedral transform per batch")
    t.add_argument("--relabel", action="store_true", help="with --augment: targets are the new mazes' A* paths")
    t.add_argument("--precision", choices=["auto", "fp32", "bf16"], default="auto", metavar="P",
                   help="auto (bf16 on CUDA/AMX), fp32 or bf16")
    t.add_argument("--diff-weighting", choices=DIFF_WEIGHTINGS, default="uniform", metavar="W",
                   help="diff: uniform (the paper's) or snr-trunc")
    t.add_argument("--t1-fraction", type=float, default=0.0, metavar="F", help="flow: share of rows at t = 1")
    t.add_argument("--length-power", type=float, default=0.0, metavar="P",
                   help="draw mazes ∝ (A* length)^P (default 0)")
    t.add_argument("--onpolicy-fraction", type=float, default=0.0, metavar="F",
                   help="flow: share of rows on the sampler's states")
    t.add_argument("--onpolicy-loss", choices=ONPOLICY_LOSSES, default="velocity", metavar="L",
                   help="their MSE: velocity (default) or x0")
    t.add_argument("--onestep-fraction", type=float, default=0.0, metavar="F",
                   help="flow: share of self-consistent rows at t = 1")
    t.add_argument("--onestep-loss", choices=ONESTEP_LOSSES, default="mse", metavar="L",
                   help="their loss: mse (default) or hinge")
    t.add_argument("--onestep-fail-weight", type=float, default=1.0, metavar="W",
                   help="weight of a row whose plan fails (default 1)")
    t.add_argument("--n-train", type=int, default=None, metavar="N", help="train mazes (default: Table 1's)")
    t.add_argument("--conditioning", choices=["all", "walls", "start_goal", "none"], default="all", metavar="C",
                   help="channels shown: all walls start_goal none")
    t.add_argument("--self-cond", action="store_true", default=None, help="flow: the net also sees its last x̂_0")
    t.add_argument("--base-channels", type=int, default=None, metavar="N", help="U-Net width (default 16)")
    t.add_argument("--res-blocks", type=int, default=None, metavar="N", help="res blocks per level (default 1)")
    t.add_argument("--attn-levels", type=int, nargs="+", default=None, metavar="L",
                   help="levels with attention (default 3)")
    t.add_argument("--eval-every", type=int, default=500, metavar="N", help="held-out check every N steps")
    t.add_argument("--ckpt-every", type=int, default=250, metavar="N", help="checkpoint every N steps")
    t.add_argument("--train-seed", type=int, default=0, metavar="S", help="weights, batches and noise (default 0)")
    t.add_argument("--runs", type=Path, default=Path("runs"), metavar="DIR", help="checkpoints (default runs/)")
    t.add_argument("--name", default=None, help="run name (default KIND-SIZE[-COND])")
    t.add_argument("--resume", action="store_true", help="continue RUNS/NAME/last.pt, else STORE/NAME.pt")
    t.add_argument("--init", type=Path, default=None, metavar="PT", help="start from these weights (or grow them)")
    t.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR",
                   help="exported models (default model_store/)")
    _family_option(t)
    t.add_argument("--max-minutes", type=float, default=None, metavar="M", help="stop (and checkpoint) after M")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    _common(t)

    e = verb("eval", "the paper's tables on the committed checkpoints")
    e.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR")
    e.add_argument("--out", type=Path, default=Path("docs/results"), metavar="DIR")
    e.add_argument("--tables", nargs="+", default=["2", "3", "4", "verifier"], metavar="T",
                   help="2 3 4 verifier verifier-cnn generalisation")
    e.add_argument("--limit", type=int, default=None, metavar="N", help="only the first N eval mazes")
    e.add_argument("--sizes", type=int, nargs="+", default=None, metavar="N", help="Table 2 / verifier sizes")
    e.add_argument("--figures", action="store_true", help="also render the Fig. 4/5/6 PNGs")
    e.add_argument("--kinds", nargs="+", default=None, choices=["flow", "diff"], metavar="K",
                   help="Table 4: only these of flow diff")
    e.add_argument("--steps", type=int, nargs="+", default=None, choices=[50, 30, 20, 10, 5, 1], metavar="S",
                   help="Table 4: only these step counts (own file)")
    e.add_argument("--no-guidance", action="store_true", help="ignore the cards' guides (_unguided files)")
    _common(e)

    x = verb("export", "TorchScript + model card into model_store/")
    x.add_argument("checkpoints", type=Path, nargs="*", help="runs/NAME/last.pt files")
    x.add_argument("--refresh-latency", action="store_true", help="only re-measure the cards' latency")
    x.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR")
    x.add_argument("--name", default=None, help="store name (one checkpoint only)")
    x.add_argument("--eval-mazes", type=_positive_int, default=None, metavar="N", help="score on N eval mazes")
    x.add_argument("--storage", choices=sorted(exported.STORAGE), default=exported.DEFAULT_STORAGE,
                   metavar="DTYPE", help=f"weights dtype: {' or '.join(sorted(exported.STORAGE))}")
    _common(x, dataset=False)

    sp = verb("soup", "average the EMA weights of nets into one checkpoint")
    sp.add_argument("sources", type=Path, nargs="+", help="run checkpoints or exported models, one architecture")
    sp.add_argument("--out", type=Path, required=True, help="the soup's checkpoint, e.g. runs/soup/last.pt")

    en = verb("ensemble", "export the mean output of exported nets as one model")
    en.add_argument("sources", type=Path, nargs="+", help="exported models of one kind, size and input")
    en.add_argument("--name", required=True, help="store name, e.g. flow-32")
    en.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR")
    en.add_argument("--labels", nargs="+", default=None, help="each source's origin (default: paths)")
    en.add_argument("--eval-mazes", type=_positive_int, default=None, metavar="N", help="score on N eval mazes")
    en.add_argument("--storage", choices=sorted(exported.STORAGE), default=exported.DEFAULT_STORAGE,
                    metavar="DTYPE", help=f"weights dtype: {' or '.join(sorted(exported.STORAGE))}")
    _common(en, dataset=False)

    gd = verb("guide", "give an exported planner an autoguidance guide")
    gd.add_argument("name", help="the planner in --store, e.g. flow-48")
    gd.add_argument("--guide", type=Path, default=None, metavar="PT", help="a weaker export of the same kind and size")
    gd.add_argument("--weight", type=float, default=2.0, metavar="W", help="w >= 1 (default 2; 1 = none)")
    gd.add_argument("--interval", type=float, nargs=2, default=[0.0, 1.0], metavar=("LO", "HI"),
                    help="guide steps with t in [LO, HI] (default 0 1)")
    gd.add_argument("--min-steps", type=int, default=1, metavar="N", help="guide runs of N+ steps (default 1)")
    gd.add_argument("--source", default="", help="where the guide came from, for the card")
    gd.add_argument("--remove", action="store_true", help="drop the planner's guide instead")
    gd.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR")
    gd.add_argument("--eval-mazes", type=_positive_int, default=None, metavar="N", help="score on N eval mazes")
    _common(gd, dataset=False)

    c = verb("curves", "learning curves (validity vs CPU-hours) of the cards")
    c.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR")
    c.add_argument("--out", type=Path, default=Path("docs/results/learning_curves.md"), metavar="MD")

    args = ap.parse_args(argv)
    if getattr(args, "threads", None):
        torch.set_num_threads(args.threads)

    if args.cmd == "data":
        import time
        for size in args.size:
            t0 = time.time()
            try:
                cfg = _data_config(args, size)
            except ValueError as e:
                ap.error(str(e))
            data = ensure_dataset(cfg, args.data_dir)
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
        try:
            tcfg = TrainConfig(kind=args.model, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                               warmup=args.warmup, cooldown=args.cooldown, ema_decay=args.ema_decay,
                               seed=args.train_seed, augment=args.augment, relabel=args.relabel,
                               diff_weighting=args.diff_weighting, t1_fraction=args.t1_fraction,
                               length_power=args.length_power, onpolicy_fraction=args.onpolicy_fraction,
                               onpolicy_loss=args.onpolicy_loss, onestep_fraction=args.onestep_fraction,
                               onestep_loss=args.onestep_loss, onestep_fail_weight=args.onestep_fail_weight,
                               precision=args.precision, eval_every=args.eval_every, ckpt_every=args.ckpt_every)
        except ValueError as e:
            ap.error(str(e))
        try:
            run = RunConfig(_data_config(args, args.size), mcfg, tcfg)
        except ValueError as e:
            ap.error(str(e))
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
