"""The training loop: AdamW + EMA, optional bf16 autocast, channels_last,
CUDA when present, DDP when launched by ``torchrun``.

Exact resume: the batch indices and noise of step k come from a generator
seeded by (seed, k, rank), so a run resumed from the checkpoint of step k
draws exactly what the uninterrupted run would have drawn.  The checkpoint
holds model, EMA, optimizer, step, history and the run config (as primitives,
so ``torch.load(weights_only=True)`` reads it).

Warm restart: when no training checkpoint exists, ``--resume`` falls back to the
exported model in ``model_store/`` (its EMA weights and card), with a fresh
optimizer — how a later run continues a committed model.
"""
from __future__ import annotations

import copy
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel as DDP

from genplanner import exported
from genplanner.metrics import summarize
from genplanner.nn.grow import SELF_COND_STEM, load_grown
from genplanner.nn.unet import UNet, UNetConfig, check_size
from genplanner.symmetry import dihedral

from .augment import canonical_paths
from .data import DataConfig, ensure_dataset
from .objectives import DIFF_WEIGHTINGS, KINDS, loss_fn
from .onestep import LOSSES as ONESTEP_LOSSES, check_weight, onestep_loss
from .onpolicy import LOSSES as ONPOLICY_LOSSES, onpolicy_loss
from .predict import conditions, predict, score, targets


@dataclass(frozen=True)
class TrainConfig:
    kind: str = "flow"
    steps: int = 3000  # total optimizer steps (the run stops there)
    batch_size: int = 32  # per process
    lr: float = 1e-3
    weight_decay: float = 0.0
    warmup: int = 200
    cooldown: int = 0  # linear lr decay to 0 over the last `cooldown` steps before `steps`
    ema_decay: float = 0.999
    grad_clip: float = 1.0
    seed: int = 0
    augment: bool = False  # random dihedral transform of each batch
    relabel: bool = False  # with augment: the transformed mazes' own A* paths as targets (training.augment)
    precision: str = "auto"  # fp32 | bf16 | auto (bf16 on CUDA or AMX CPUs)
    diff_weighting: str = "uniform"  # diff only: per-step ε-loss weights (training.objectives.diff_weight)
    t1_fraction: float = 0.0  # flow only: share of rows trained at t = 1 (the 1-step sampler's call)
    length_power: float = 0.0  # draw train mazes with probability ∝ (A* path length)^p; 0 = uniform (the paper's)
    onpolicy_fraction: float = 0.0  # flow only: share of each batch trained on the sampler's own states (training.onpolicy)
    onpolicy_loss: str = "velocity"  # velocity | x0: the space of the on-policy rows' MSE (training.onpolicy)
    onestep_fraction: float = 0.0  # flow only: share of rows at t = 1 toward the route the net's own estimate favours (training.onestep)
    onestep_loss: str = "mse"  # mse | hinge: the one-step rows' loss (training.onestep)
    onestep_fail_weight: float = 1.0  # weight of a one-step row whose own plan is not single-path (training.onestep)
    self_cond_passes: int = 1  # self-conditioned flow: x̂_0 shown from up to K chained passes (training.objectives)
    eval_every: int = 500
    eval_mazes: int = 100
    ckpt_every: int = 250

    def __post_init__(self):
        if self.relabel and not self.augment:
            raise ValueError("relabel needs augment: it relabels the transformed mazes")
        if self.diff_weighting not in DIFF_WEIGHTINGS:
            raise ValueError(f"diff weighting must be one of {DIFF_WEIGHTINGS}, got {self.diff_weighting!r}")
        if self.diff_weighting != "uniform" and self.kind != "diff":
            raise ValueError("a diff weighting other than uniform is for --model diff only")
        if self.t1_fraction and self.kind != "flow":
            raise ValueError("t1_fraction is for --model flow only")
        if not 0.0 <= self.t1_fraction <= 1.0:
            raise ValueError(f"t1_fraction must be in [0, 1], got {self.t1_fraction}")
        if not 0.0 <= self.length_power <= 4.0:
            raise ValueError(f"length_power must be in [0, 4], got {self.length_power}")
        if not 0.0 <= self.onpolicy_fraction <= 1.0:
            raise ValueError(f"onpolicy_fraction must be in [0, 1], got {self.onpolicy_fraction}")
        if self.onpolicy_fraction and self.kind != "flow":
            raise ValueError("on-policy rows are for --model flow only")
        if not 0.0 <= self.onestep_fraction <= 1.0:
            raise ValueError(f"onestep_fraction must be in [0, 1], got {self.onestep_fraction}")
        if self.onestep_fraction and self.kind != "flow":
            raise ValueError("one-step rows are for --model flow only")
        if self.onpolicy_fraction + self.onestep_fraction > 1.0:
            raise ValueError("onpolicy_fraction + onestep_fraction must be at most 1, got "
                             f"{self.onpolicy_fraction} + {self.onestep_fraction}")
        if self.onestep_loss not in ONESTEP_LOSSES:
            raise ValueError(f"onestep_loss must be one of {ONESTEP_LOSSES}, got {self.onestep_loss!r}")
        check_weight(self.onestep_fail_weight, "onestep_fail_weight")
        if self.onestep_fail_weight != 1 and not self.onestep_fraction:
            raise ValueError("onestep_fail_weight weights the one-step rows: it needs onestep_fraction > 0")
        if not 1 <= self.self_cond_passes <= 8:
            raise ValueError(f"self_cond_passes must be in 1..8, got {self.self_cond_passes}")
        if self.self_cond_passes > 1 and self.kind != "flow":
            raise ValueError("self_cond_passes is for --model flow only")
        if self.onestep_loss != "mse" and not self.onestep_fraction:
            raise ValueError("onestep_loss is the loss of the one-step rows: it needs onestep_fraction > 0")
        if self.onpolicy_loss not in ONPOLICY_LOSSES:
            raise ValueError(f"onpolicy_loss must be one of {ONPOLICY_LOSSES}, got {self.onpolicy_loss!r}")

    @staticmethod
    def from_dict(d: dict) -> "TrainConfig":
        """The config a checkpoint or card saved.  A field this code no longer
        has (``REMOVED``) is dropped when it holds its old default, so older
        files still load; any other value is refused, since this code cannot
        train what it meant."""
        d = dict(d)
        for key, default in REMOVED.items():
            value = d.pop(key, default)
            if value != default:
                raise ValueError(f"train config {key} = {value!r}: that lever was removed from the code "
                                 f"(only its old default {default!r} still loads; docs/experiments/ records it)")
        return TrainConfig(**d)


# Fields removed from TrainConfig, with the default each had: levers measured
# and refused (reflow couplings, fixed one-step targets, a lean over noises,
# tie-breaks by noise or to the right, wrong-sign cell weights), and the
# on-policy rollout length, which every run left at 10 (training.onpolicy.STEPS).
REMOVED = {
    "couplings": "", "couplings_teacher": "", "onestep_targets": "", "onestep_targets_teacher": "",
    "onestep_lean": 1, "onestep_tie_noise": 0.0, "onestep_tie_right": 0.0, "onestep_cell_weight": 1.0,
    "onpolicy_steps": 10,
}


@dataclass(frozen=True)
class RunConfig:
    data: DataConfig
    model: UNetConfig
    train: TrainConfig

    def __post_init__(self):
        if self.train.self_cond_passes > 1 and not self.model.self_cond:
            raise ValueError("self_cond_passes > 1 chains the net's x̂_0 input: it needs a self-conditioned net (--self-cond)")

    @staticmethod
    def from_dict(d: dict) -> "RunConfig":
        return RunConfig(DataConfig.from_dict(d["data"]), UNetConfig.from_dict(d["model"]),
                         TrainConfig.from_dict(d["train"]))


def model_name(kind: str, size: int, conditioning: str = "all", self_cond: bool = False) -> str:
    """The default name of a run and of its export: KIND-SIZE[-sc][-CONDITIONING]."""
    return (f"{kind}-{size}" + ("-sc" if self_cond else "")
            + ("" if conditioning == "all" else f"-{conditioning}"))


def model_config_for(kind: str, **overrides) -> UNetConfig:
    base = dict(base_channels=16, channel_mults=(1, 2, 4, 8), res_blocks=1, attn_levels=(3,))
    if kind == "cnn":
        base.update(time_embedding=False, use_x=False)
    base.update(overrides)
    return UNetConfig(**base)


def use_bf16(precision: str, device: torch.device) -> bool:
    if precision == "auto":
        # on AVX2-only CPUs bf16 is emulated and ~10x slower than fp32 (measured)
        return device.type == "cuda" or "AMX" in torch.backends.cpu.get_cpu_capability()
    return precision == "bf16"


def lr_at(tc: TrainConfig, step: int, warmup_from: int = 0) -> float:
    """Warm-up / stable / linear cool-down ("WSD"): a stable run can be continued
    later with a larger ``steps``, and the cool-down is just its last stretch."""
    scale = min(1.0, (step - warmup_from + 1) / tc.warmup) if tc.warmup else 1.0
    if tc.cooldown:
        scale = min(scale, max(0.0, (tc.steps - step) / tc.cooldown))
    return tc.lr * scale


def resume_warmup_from(tc: TrainConfig, saved: TrainConfig, step: int) -> int:
    """Where the lr warm-up counts from on an exact resume: 0 (as if never
    interrupted) unless the new schedule asks for a higher lr than the saved one
    had reached -- a cooled-down run extended with more steps -- and then from
    here, so Adam's state is not hit by a jump from ~0 to the peak lr."""
    return step if lr_at(tc, step) > lr_at(saved, step) + 1e-12 else 0


def batch_indices(g: torch.Generator, n: int, batch: int, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Rows of one batch: uniform with replacement, or (weights) drawn in proportion
    to them.  Why weights: flow-48's failures are mostly the long routes (median
    A* length 64.5 among its 18 failures on 300 validation mazes, 42 over all), so
    ``length_power`` shows the net those more often; still Table 1's mazes."""
    if weights is None:
        return torch.randint(0, n, (batch,), generator=g)
    return torch.multinomial(weights, batch, replacement=True, generator=g)


def length_weights(lengths: np.ndarray, power: float) -> torch.Tensor | None:
    """(N,) sampling weights ∝ length^power, None for the uniform draw."""
    if not power:
        return None
    return torch.from_numpy(np.maximum(lengths, 1).astype(np.float64)) ** power


def onpolicy_rows(tc: TrainConfig, batch: int) -> int:
    """How many rows of a batch (the first ones) are on-policy rows."""
    return int(round(tc.onpolicy_fraction * batch))


def trains_only_t1(tc: TrainConfig) -> bool:
    """True for a flow run whose every row is at t = 1: a one-step net (its calls
    at any other t are its parent's, not trained here; training.export)."""
    return tc.kind == "flow" and not tc.onpolicy_fraction and (tc.onestep_fraction == 1.0 or tc.t1_fraction == 1.0)


def onestep_rows(tc: TrainConfig, batch: int) -> int:
    """How many rows of a batch (the ones after the on-policy rows) are
    self-consistent one-step rows (training.onestep)."""
    return min(int(round(tc.onestep_fraction * batch)), batch - onpolicy_rows(tc, batch))


def step_generator(seed: int, step: int, rank: int) -> torch.Generator:
    return torch.Generator().manual_seed((seed * 1_000_003 + step) * 131 + rank)


@dataclass
class State:
    model: torch.nn.Module
    ema: torch.nn.Module
    opt: torch.optim.Optimizer
    step: int = 0
    train_seconds: float = 0.0
    cpu_seconds: float = 0.0  # CPU time of the training process (all its threads; rank 0 under DDP), parents included
    history: list = field(default_factory=list)
    warmup_from: int = 0  # the step the lr warm-up counts from (0, or a warm restart's first step)


def save_checkpoint(path: Path, run: RunConfig, st: State) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save({"config": asdict(run), "model": st.model.state_dict(), "ema": st.ema.state_dict(),
                "opt": st.opt.state_dict(), "step": st.step, "train_seconds": st.train_seconds,
                "cpu_seconds": st.cpu_seconds, "threads": torch.get_num_threads(),
                "history": st.history, "warmup_from": st.warmup_from}, tmp)
    tmp.replace(path)


def prior_cpu_seconds(saved: dict) -> float:
    """The CPU seconds a checkpoint (``cpu_seconds``) or a model card
    (``training.cpu_hours``) says were spent on it.  Checkpoints written before
    the count existed hold only wall seconds: they count one thread per second,
    as the 1-thread CPU lanes ran."""
    if "training" in saved:  # a model card
        tr = saved["training"]
        return 3600 * tr["cpu_hours"] if "cpu_hours" in tr else tr["seconds"]
    return saved.get("cpu_seconds", saved["train_seconds"])


def load_weights_from_store(store_file: Path) -> tuple[dict, dict]:
    """(state_dict, card) of an exported TorchScript model; ValueError for an
    ensemble (``training.ensemble``): it is several nets, not one to train on."""
    card = json.loads(store_file.with_suffix(".json").read_text())
    if "ensemble" in card:
        raise ValueError(f"{store_file} is an ensemble of {card['ensemble'].get('calls_per_step', 'several')} nets; "
                         f"train on from one of its members instead")
    weights = exported.load(store_file).state_dict()
    # TorchScript keeps non-persistent buffers (UNet.cond_keep, rebuilt from the config) in its state_dict
    return {k: v for k, v in weights.items() if k != "cond_keep"}, card


def load_parent(src: Path, map_location="cpu") -> dict:
    """What a net trained on from (``train --init``) or averaged (``training.soup``)
    takes of a run checkpoint or an exported model (``.pt`` with its card beside
    it): its EMA ``weights``, ``config``, ``history``, ``step``, wall ``seconds``,
    ``cpu_seconds``, ``threads`` and, for a weight soup, its members (``soup``)."""
    src = Path(src)
    if src.suffix == ".pt" and src.with_suffix(".json").exists():
        weights, card = load_weights_from_store(src)
        tr = card["training"]
        return {"weights": weights, "config": card["config"], "history": tr.get("history", []),
                "step": tr["steps"], "seconds": tr["seconds"], "cpu_seconds": prior_cpu_seconds(card),
                "threads": tr.get("threads"), "soup": tr.get("soup", [])}
    sd = torch.load(src, map_location=map_location, weights_only=True)
    if not isinstance(sd, dict) or "ema" not in sd or "config" not in sd:
        raise ValueError(f"{src} is neither a run checkpoint (last.pt) nor an exported model with its card")
    return {"weights": sd["ema"], "config": sd["config"], "history": sd.get("history", []),
            "step": sd["step"], "seconds": sd["train_seconds"], "cpu_seconds": prior_cpu_seconds(sd),
            "threads": sd.get("threads"), "soup": sd.get("soup", [])}


SHAPE_FIELDS = ("base_channels", "res_blocks", "attn_levels", "self_cond")  # the model fields the train CLI can override


def resumed_model_shape(ckpt: Path, store_file: Path | None = None) -> dict:
    """The base_channels / res_blocks / attn_levels / self_cond of the run a ``--resume``
    continues: its runs/ checkpoint, else the exported model's card; {} when
    neither exists. So a grown run resumes as itself without repeating
    the shape in --unet."""
    if Path(ckpt).exists():
        cfg = torch.load(ckpt, map_location="cpu", weights_only=True)["config"]["model"]
    elif store_file is not None and Path(store_file).with_suffix(".json").exists():
        cfg = json.loads(Path(store_file).with_suffix(".json").read_text())["config"]["model"]
    else:
        return {}
    return {k: tuple(cfg[k]) if isinstance(cfg[k], list) else cfg[k] for k in SHAPE_FIELDS if k in cfg}


def _ddp_setup() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return (dist.get_rank(), world) if world > 1 else (0, 1)


def _check_same_input(model: UNetConfig, saved: dict, source: Path) -> None:
    """A resumed run keeps its inputs: gaining (or losing) the x̂_0 input of
    self-conditioning is a new run from ``--init``, not a resume."""
    if bool(saved.get("self_cond", False)) != model.self_cond:
        have = "is" if saved.get("self_cond") else "is not"
        raise ValueError(f"{source} {have} self-conditioned and this run {'is' if model.self_cond else 'is not'}: "
                         "start a new run from it with --init (and a new --name) instead of resuming")


def train(run: RunConfig, out_dir: Path, data_dir: Path, resume: bool = False,
          init: Path | None = None, store_file: Path | None = None,
          max_minutes: float | None = None, progress: bool = True) -> State:
    """Train until run.train.steps (or max_minutes); checkpoints to out_dir/last.pt."""
    tc = run.train
    if tc.kind not in KINDS:
        raise ValueError(f"model kind must be one of {KINDS}, got {tc.kind!r}")
    check_size(run.model, run.data.size, run.data.size)
    rank, world = _ddp_setup()
    if world > 1 and tc.onpolicy_fraction:
        # two forward passes with gradient in one step (plain rows, on-policy rows) are not
        # something DistributedDataParallel allows before one backward
        raise ValueError("--onpolicy runs in one process only, not under torchrun (DDP)")
    if world > 1 and tc.onestep_fraction and tc.onestep_fraction < 1.0:
        raise ValueError("--onestep with a share below 1 runs in one process only, not under torchrun (DDP)")
    device = torch.device(f"cuda:{rank % torch.cuda.device_count()}" if torch.cuda.is_available() else "cpu")
    bf16 = use_bf16(tc.precision, device)
    if rank == 0:
        data = ensure_dataset(run.data, data_dir)
    if world > 1:
        dist.barrier()
    if rank != 0:
        data = ensure_dataset(run.data, data_dir)
    tr, ev = data["train"], data["eval"]
    x0_all, cond_all = targets(tr, slice(None)), conditions(tr, slice(None))

    with torch.random.fork_rng(devices=[]):
        # initial weights from the run's seed: the same config gives the same run,
        # and every DDP rank builds the same model (and so the same EMA copy)
        torch.manual_seed(tc.seed)
        model = UNet(run.model)
    model = model.to(device).to(memory_format=torch.channels_last)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    st = State(model, ema, opt)
    warmup_from = 0  # lr warm-up counts from step 0, so a resumed run matches an uninterrupted one
    ckpt = Path(out_dir) / "last.pt"
    if resume and ckpt.exists():
        sd = torch.load(ckpt, map_location=device, weights_only=True)
        _check_same_input(run.model, sd["config"]["model"], ckpt)
        model.load_state_dict(sd["model"])
        ema.load_state_dict(sd["ema"])
        opt.load_state_dict(sd["opt"])
        st.step, st.train_seconds, st.history = sd["step"], sd["train_seconds"], sd["history"]
        st.cpu_seconds = prior_cpu_seconds(sd)
        warmup_from = resume_warmup_from(tc, TrainConfig.from_dict(sd["config"]["train"]), st.step) or sd.get("warmup_from", 0)
        if rank == 0 and warmup_from and warmup_from == st.step:
            print(f"resumed at step {st.step} with a higher lr than the run left off with: warming up again")
    elif resume and store_file is not None and store_file.exists():
        weights, card = load_weights_from_store(store_file)
        _check_same_input(run.model, card["config"]["model"], store_file)
        model.load_state_dict(weights)
        ema.load_state_dict(weights)
        st.step, st.train_seconds = card["training"]["steps"], card["training"]["seconds"]
        st.cpu_seconds = prior_cpu_seconds(card)
        st.history = card["training"].get("history", [])
        warmup_from = st.step  # fresh optimizer: warm up again
        if rank == 0:
            print(f"warm restart from {store_file} at step {st.step} (fresh optimizer)")
    elif init is not None:
        src = Path(init)
        parent = load_parent(src, map_location=device)
        weights, prior, parent_cfg = parent["weights"], parent["seconds"], parent["config"]
        st.cpu_seconds, parent_hist = parent["cpu_seconds"], parent["history"]
        grown = load_grown(model, weights)  # the same net, or a deeper one (new blocks = identity)
        ema.load_state_dict(model.state_dict())
        gained_self_cond = SELF_COND_STEM in grown
        grown = [p for p in grown if p != SELF_COND_STEM]
        if rank == 0 and grown:
            print(f"grew {len(grown)} new blocks (identity at first): {', '.join(grown)}")
        if rank == 0 and gained_self_cond:
            print("gained the x̂_0 input of self-conditioning (zero weight at first)")
        st.train_seconds = prior  # curriculum: the compute of the parent counts too
        # a parent of the same kind and size (e.g. a shallower net grown deeper) is
        # the same learning curve, continued: keep its rows; other parents (a
        # smaller size, another objective) measured something else
        same_task = (parent_cfg["data"]["size"] == run.data.size and parent_cfg["train"]["kind"] == tc.kind)
        st.history = (list(parent_hist) if same_task else []) + [{"init_from": str(src), "seconds": prior,
                                                                       "cpu_seconds": round(st.cpu_seconds, 1)}]
        if grown:
            st.history[-1]["grown_blocks"] = len(grown)
        if gained_self_cond:
            st.history[-1]["gained_self_cond"] = True
    st.warmup_from = warmup_from
    start_step = st.step
    # broadcast_buffers=False: the only buffer is UNet.cond_keep, a constant, and
    # syncing it each step fails under channels_last ((1,3,1,1) with two stride views)
    net = DDP(model, broadcast_buffers=False) if world > 1 else model

    bar = None
    if progress and rank == 0:
        from tqdm import tqdm
        bar = tqdm(total=tc.steps, initial=st.step, desc=f"{tc.kind}-{run.data.size}", mininterval=5)
    t0 = time.time()
    seconds_at_start = st.train_seconds
    c0, cpu_at_start = time.process_time(), st.cpu_seconds
    n = len(x0_all)
    weights = length_weights(tr["length"], tc.length_power)
    done = False
    while st.step < tc.steps and not done:
        g = step_generator(tc.seed, st.step, rank)
        idx = batch_indices(g, n, tc.batch_size, weights)
        x0, cond = x0_all[idx], cond_all[idx]
        if tc.augment:
            k = int(torch.randint(0, 8, (1,), generator=g))
            x0, cond = dihedral(x0, k), dihedral(cond, k)
            if tc.relabel and k:
                x0 = canonical_paths(cond)
        x0 = x0.to(device).contiguous(memory_format=torch.channels_last)
        cond = cond.to(device).contiguous(memory_format=torch.channels_last)
        lr = lr_at(tc, st.step, warmup_from)
        for group in opt.param_groups:
            group["lr"] = lr
        m = onpolicy_rows(tc, len(x0))
        o = m + onestep_rows(tc, len(x0))
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            loss = loss_fn(tc.kind, net, x0[o:], cond[o:], g, tc.diff_weighting, t1_fraction=tc.t1_fraction,
                           self_cond=run.model.self_cond, self_cond_passes=tc.self_cond_passes) if o < len(x0) else 0.0
            if o:  # the batch's mean over its plain, on-policy and one-step rows
                total = loss * (len(x0) - o)
                if m:
                    total = total + onpolicy_loss(net, model, cond[:m], g, self_cond=run.model.self_cond,
                                                  space=tc.onpolicy_loss) * m
                if o > m:
                    total = total + onestep_loss(net, cond[m:o], g, self_cond=run.model.self_cond,
                                                  loss=tc.onestep_loss, fail_weight=tc.onestep_fail_weight) * (o - m)
                loss = total / len(x0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if tc.grad_clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
        opt.step()
        with torch.no_grad():
            for pe, pm in zip(ema.parameters(), model.parameters()):
                pe.lerp_(pm, 1 - tc.ema_decay)
        st.step += 1
        st.train_seconds = seconds_at_start + (time.time() - t0)
        st.cpu_seconds = cpu_at_start + (time.process_time() - c0)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{loss.item():.4f}", ips=f"{tc.batch_size * world * (st.step - start_step) / (time.time() - t0):.0f}")
        done = st.step >= tc.steps or (max_minutes is not None and time.time() - t0 > 60 * max_minutes)
        if rank == 0 and (st.step % tc.eval_every == 0 or done):
            ema.eval()
            out = predict(tc.kind, ema, ev, n=tc.eval_mazes, steps=10 if tc.kind != "cnn" else 1)
            row = summarize(score(ev, out))
            st.history.append({"step": st.step, "seconds": round(st.train_seconds, 1),
                               "cpu_seconds": round(st.cpu_seconds, 1), "loss": loss.item(),
                               "validity": row["validity"], "single_path": row["single_path"]})
            if bar is not None:
                bar.write(f"step {st.step}: held-out validity {row['validity']:.1f}% single-path {row['single_path']:.1f}% "
                          f"({st.train_seconds / 60:.1f} min)")
        if rank == 0 and (st.step % tc.ckpt_every == 0 or done):
            save_checkpoint(ckpt, run, st)
    if rank == 0 and st.step > start_step:
        save_checkpoint(ckpt, run, st)
    if bar is not None:
        bar.close()
    return st
