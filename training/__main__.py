"""``python -m training {data,train,eval,export,soup,ensemble,guide,curves} ...`` — see README."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from genplanner import exported

from .data import TABLE1, ensure_dataset, parse_density, table1_config
from .family_data import FAMILY_SIZES
from .objectives import DIFF_WEIGHTINGS
from .onestep import LOSSES as ONESTEP_LOSSES
from .onpolicy import LOSSES as ONPOLICY_LOSSES


def _fmt(prog: str) -> argparse.HelpFormatter:
    """Help with each option on one line where it fits (a verb's help fits a screen)."""
    return argparse.HelpFormatter(prog, max_help_position=30)


def _common(p: argparse.ArgumentParser, dataset: bool = True, mazes: bool = False) -> None:
    p.add_argument("--data-dir", type=Path, default=Path("data"), metavar="DIR", help="dataset cache (default data/)")
    if dataset:  # the verbs that name a dataset themselves (the others read it from a checkpoint or card)
        p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
        if mazes:  # data and train: Table 1's generator at a density, or the maze families
            p.add_argument("--mazes", type=_mazes, default=("", (0.3, 0.3)), metavar="SPEC",
                           help="table1[:P|:LO:HI], mix[+[K]NAME...], a family")
        else:
            p.add_argument("--density", type=parse_density, default=(0.3, 0.3), metavar="P",
                           help="wall probability, or lo:hi (default 0.3)")
    p.add_argument("--threads", type=int, default=None, metavar="N", help="torch threads (default: all cores)")


def _data_config(args, size: int):
    """The dataset a data/train command names (--mazes): Table 1's (sizes 8-48), or
    the families' (Table 1's sizes and FAMILY_SIZES' larger ones, e.g. 64)."""
    from dataclasses import replace
    from .data import DataConfig
    from .family_data import DEFAULT_N_TRAIN, route_floor
    family, density = args.mazes
    if family and size not in TABLE1:  # a larger side of FAMILY_SIZES (--size's choices)
        return DataConfig(size=size, n_train=args.n_train or DEFAULT_N_TRAIN, n_eval=500,
                          min_length=route_floor(size, size), density=(0.0, 0.0), seed=args.seed, family=family)
    if size not in TABLE1:
        raise ValueError(f"no Table-1 dataset for size {size} (Table 1 has {sorted(TABLE1)}); "
                         f"larger sizes are for the maze families (--mazes mix+table1)")
    cfg = table1_config(size, args.seed, density, args.n_train)
    if not family:
        return cfg
    return replace(cfg, family=family, density=(0.0, 0.0), n_eval=500)


# The compound flags: TEXT is split at ':', and an empty (or left-out) part keeps its default.
def _parts(text: str, n: int, spec: str) -> list[str]:
    parts = text.split(":")
    if len(parts) > n:
        raise argparse.ArgumentTypeError(f"expected {spec}, got {text!r}")
    return parts + [""] * (n - len(parts))


def _number(text: str, kind: type, default, what: str, low: float | None = None):
    if text == "":
        return default
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {'a whole number' if kind is int else 'a number'}, "
                                         f"got {text!r}") from None
    if low is not None and not value >= low:  # (NaN fails too)
        raise argparse.ArgumentTypeError(f"{what} must be >= {low}, got {text}")
    return value


def _fraction(text: str, what: str) -> float:
    if text == "":
        raise argparse.ArgumentTypeError(f"{what}: the fraction F is required")
    value = _number(text, float, 0.0, what)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{what} must be in [0, 1], got {text}")
    return value


def _loss(text: str, losses: tuple[str, ...], default: str, what: str) -> str:
    if text and text not in losses:
        raise argparse.ArgumentTypeError(f"{what} loss must be one of {', '.join(losses)}, got {text!r}")
    return text or default


def _lr(text: str) -> tuple[float, int, int]:
    """LR[:WARMUP[:COOLDOWN]] -> (lr, warmup, cooldown)."""
    lr, warmup, cooldown = _parts(text, 3, "LR[:WARMUP[:COOLDOWN]]")
    return (_number(lr, float, 1e-3, "lr", 0.0), _number(warmup, int, 200, "warm-up", 0),
            _number(cooldown, int, 0, "cool-down", 0))


def _onpolicy(text: str) -> tuple[float, str]:
    """F[:LOSS] -> (onpolicy_fraction, onpolicy_loss)."""
    f, loss = _parts(text, 2, "F[:LOSS]")
    return _fraction(f, "on-policy fraction"), _loss(loss, ONPOLICY_LOSSES, "velocity", "on-policy")


def _onestep(text: str) -> tuple[float, str, float]:
    """F[:LOSS[:W]] -> (onestep_fraction, onestep_loss, onestep_fail_weight)."""
    f, loss, w = _parts(text, 3, "F[:LOSS[:W]]")
    return (_fraction(f, "one-step fraction"), _loss(loss, ONESTEP_LOSSES, "mse", "one-step"),
            _number(w, float, 1.0, "one-step fail weight", 1))


def _unet(text: str) -> dict:
    """C:B:A -> the given ones of base_channels, res_blocks and attn_levels (A comma-separated)."""
    c, b, a = _parts(text, 3, "C:B:A (width, res blocks, attention levels)")
    shape = {"base_channels": _number(c, int, None, "U-Net width", 1),
             "res_blocks": _number(b, int, None, "res blocks", 1)}
    if a:
        if "" in a.split(","):
            raise argparse.ArgumentTypeError(f"attention levels: expected levels like 2,3, got {a!r}")
        shape["attn_levels"] = tuple(sorted({_number(x, int, None, "attention level") for x in a.split(",")}))
    return {k: v for k, v in shape.items() if v is not None}


def _every(text: str) -> tuple[int, int]:
    """EVAL[:CKPT] -> (eval_every, ckpt_every)."""
    ev, ck = _parts(text, 2, "EVAL[:CKPT]")
    return _number(ev, int, 500, "eval every", 1), _number(ck, int, 250, "checkpoint every", 1)


def _mazes(text: str) -> tuple[str, tuple[float, float]]:
    """table1 (density 0.3), table1:P, table1:LO:HI, mix[+[K]NAME...] (training.family_data.mixture) or one family -> (family, density)."""
    from .family_data import check_family_tag
    name, _, density = text.partition(":")
    if name == "table1":
        try:
            return "", parse_density(density) if density else (0.3, 0.3)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    if density:
        raise argparse.ArgumentTypeError(f"only table1 takes a density (table1:P or table1:LO:HI), got {text!r}")
    try:
        check_family_tag(name)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{e}, or table1[:P]") from None
    return name, (0.3, 0.3)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m training")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def verb(name: str, help: str, usage: str | None = None) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, usage=usage, formatter_class=_fmt)

    d = verb("data", "generate (or check) the Table-1 datasets")
    d.add_argument("--size", type=int, nargs="+", choices=FAMILY_SIZES, default=sorted(TABLE1), metavar="N",
                   help="grid sizes (default Table 1's)")
    d.add_argument("--n-train", type=int, default=None, metavar="N", help="train mazes (default: Table 1's)")
    _common(d, mazes=True)

    t = verb("train", "train one model (docs/training.md)",
             usage="python -m training train --model KIND --size N [options]")
    t.add_argument("--model", choices=["flow", "diff", "cnn"], required=True)
    t.add_argument("--size", type=int, choices=FAMILY_SIZES, required=True, metavar="N",
                   help="grid side: 8, 16, 32, 48; 64 for the families")
    t.add_argument("--steps", type=int, default=3000, metavar="N", help="total optimizer steps (default 3000)")
    t.add_argument("--batch-size", type=int, default=32, metavar="N", help="per process (default 32)")
    t.add_argument("--lr", type=_lr, default=(1e-3, 200, 0), metavar="LR[:WARM[:COOL]]",
                   help="peak lr, warm-up, cool-down steps (1e-3:200:0)")
    t.add_argument("--ema-decay", type=float, default=0.999, metavar="D", help="(default 0.999)")
    t.add_argument("--augment", action="store_true", help="random dihedral transform, A* relabelled")
    t.add_argument("--precision", choices=["auto", "fp32", "bf16"], default="auto", metavar="P",
                   help="auto (bf16 on CUDA/AMX), fp32 or bf16")
    t.add_argument("--diff-weighting", choices=DIFF_WEIGHTINGS, default="uniform", metavar="W",
                   help="diff: uniform (the paper's) or snr-trunc")
    t.add_argument("--length-power", type=float, default=0.0, metavar="P",
                   help="draw mazes ∝ (A* length)^P (default 0)")
    t.add_argument("--onpolicy", type=_onpolicy, default=(0.0, "velocity"), metavar="F[:LOSS]",
                   help="flow: share on sampler states; velocity|x0")
    t.add_argument("--onestep", type=_onestep, default=(0.0, "mse", 1.0), metavar="F[:LOSS[:W]]",
                   help="flow: share at t = 1; mse|hinge; fail weight")
    t.add_argument("--n-train", type=int, default=None, metavar="N", help="train mazes (default: Table 1's)")
    t.add_argument("--conditioning", choices=["all", "walls", "start_goal", "none"], default="all", metavar="C",
                   help="channels shown: all walls start_goal none")
    t.add_argument("--self-cond", action="store_true", default=None, help="flow: the net also sees its last x̂_0")
    t.add_argument("--self-cond-passes", type=_positive_int, default=1, metavar="K",
                   help="x̂_0 shown from up to K chained passes (1)")
    t.add_argument("--unet", type=_unet, default={}, metavar="C:B:A",
                   help="width:res blocks:attn levels a,b (16:1:3)")
    t.add_argument("--every", type=_every, default=(500, 250), metavar="EVAL[:CKPT]",
                   help="held-out check, checkpoint (500:250)")
    t.add_argument("--train-seed", type=int, default=0, metavar="S", help="weights, batches and noise (default 0)")
    t.add_argument("--runs", type=Path, default=Path("runs"), metavar="DIR", help="checkpoints (default runs/)")
    t.add_argument("--name", default=None, help="run name (default KIND-SIZE[-COND])")
    t.add_argument("--resume", action="store_true", help="continue RUNS/NAME/last.pt, else STORE/NAME.pt")
    t.add_argument("--init", type=Path, default=None, metavar="PT", help="start from these weights (or grow them)")
    t.add_argument("--store", type=Path, default=Path("model_store"), metavar="DIR",
                   help="exported models (default model_store/)")
    t.add_argument("--max-minutes", type=float, default=None, metavar="M", help="stop (and checkpoint) after M")
    _common(t, mazes=True)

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
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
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
        overrides = dict(args.unet)  # only the parts of --unet given
        if args.self_cond is not None:
            overrides["self_cond"] = args.self_cond
        if args.self_cond and args.model != "flow":
            ap.error("--self-cond is for the flow model only")
        if args.resume:  # continue the saved net's shape unless told otherwise
            overrides = {**resumed_model_shape(args.runs / name / "last.pt", args.store / f"{name}.pt"), **overrides}
        try:
            mcfg = model_config_for(args.model, conditioning=args.conditioning, **overrides)
        except ValueError as e:
            ap.error(str(e))
        (lr, warmup, cooldown), (eval_every, ckpt_every) = args.lr, args.every
        (onpolicy_fraction, onpolicy_loss), (onestep_fraction, onestep_loss, onestep_fail_weight) = \
            args.onpolicy, args.onestep
        try:
            tcfg = TrainConfig(kind=args.model, steps=args.steps, batch_size=args.batch_size, lr=lr,
                               warmup=warmup, cooldown=cooldown, ema_decay=args.ema_decay,
                               seed=args.train_seed, augment=args.augment, relabel=args.augment,
                               diff_weighting=args.diff_weighting, length_power=args.length_power,
                               onpolicy_fraction=onpolicy_fraction, onpolicy_loss=onpolicy_loss,
                               onestep_fraction=onestep_fraction, onestep_loss=onestep_loss,
                               onestep_fail_weight=onestep_fail_weight, precision=args.precision,
                               self_cond_passes=args.self_cond_passes,
                               eval_every=eval_every, ckpt_every=ckpt_every)
        except ValueError as e:
            ap.error(str(e))
        try:
            run = RunConfig(_data_config(args, args.size), mcfg, tcfg)
        except ValueError as e:
            ap.error(str(e))
        try:  # the progress bar only on a terminal
            st = train(run, args.runs / name, args.data_dir, resume=args.resume, init=args.init,
                       store_file=args.store / f"{name}.pt", max_minutes=args.max_minutes,
                       progress=sys.stderr.isatty())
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
