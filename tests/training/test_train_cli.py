"""The train and data verbs' flags (training.__main__): each compound flag sets
the right config fields, bad values are argparse errors, every committed card's
config can be given again on the command line, and `train --help` stays short.
No test here trains: training.train.train is replaced by a stub that keeps the
RunConfig it was handed."""
from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

import training.__main__ as cli
from genplanner.nn.unet import UNetConfig
from training.data import DataConfig
from training.train import TrainConfig

ROOT = Path(__file__).resolve().parents[2]
CARDS = sorted((ROOT / "model_store").glob("*.json"))


@pytest.fixture
def run_train(monkeypatch, tmp_path):
    """run_train(*flags) -> (RunConfig, train's keyword arguments) of `train --model flow --size 8 FLAGS`."""
    seen = {}

    def fake_train(run, out_dir, data_dir, **kw):
        seen.update(run=run, out_dir=out_dir, **kw)
        return SimpleNamespace(step=0, train_seconds=0.0, history=[])

    monkeypatch.setattr("training.train.train", fake_train)

    def call(*flags: str, model: str = "flow", size: int = 8):
        argv = ["train", "--model", model, "--size", str(size), "--runs", str(tmp_path / "runs"),
                "--store", str(tmp_path / "store"), "--data-dir", str(tmp_path / "data"), *flags]
        assert cli.main(argv) == 0
        return seen["run"], seen

    return call


def refused(capsys, *argv: str) -> str:
    """The argparse error message (exit status 2) of a command line."""
    with pytest.raises(SystemExit) as e:
        cli.main(list(argv))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err
    return err


def test_defaults_are_the_dataclasses_defaults(run_train):
    run, kw = run_train()
    assert run.train == TrainConfig(kind="flow")
    assert (run.model.base_channels, run.model.res_blocks, run.model.attn_levels, run.model.self_cond) == \
        (16, 1, (3,), False)
    assert run.data.density == (0.3, 0.3) and run.data.family == "" and run.data.n_eval == 250
    assert kw["progress"] is False  # stderr is not a terminal under pytest


def test_progress_bar_only_on_a_terminal(run_train, monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    assert run_train()[1]["progress"] is True


@pytest.mark.parametrize("flag, want", [
    ("0.5", (0.5, "velocity")),
    ("0.5:x0", (0.5, "x0")),
    ("0.25:velocity", (0.25, "velocity")),
])
def test_onpolicy(run_train, flag, want):
    tc = run_train("--onpolicy", flag)[0].train
    assert (tc.onpolicy_fraction, tc.onpolicy_loss) == want


@pytest.mark.parametrize("flag, want", [
    ("1", (1.0, "mse", 1.0)),
    ("1:hinge", (1.0, "hinge", 1.0)),
    ("1:hinge:3", (1.0, "hinge", 3.0)),
    ("0.5::2", (0.5, "mse", 2.0)),
])
def test_onestep(run_train, flag, want):
    tc = run_train("--onestep", flag)[0].train
    assert (tc.onestep_fraction, tc.onestep_loss, tc.onestep_fail_weight) == want


@pytest.mark.parametrize("flag, want", [
    ("2e-4", (2e-4, 200, 0)),
    ("2e-4:100:700", (2e-4, 100, 700)),
    ("::1500", (1e-3, 200, 1500)),
    (":0", (1e-3, 0, 0)),
])
def test_lr_schedule(run_train, flag, want):
    tc = run_train("--lr", flag)[0].train
    assert (tc.lr, tc.warmup, tc.cooldown) == want


@pytest.mark.parametrize("flag, want", [("400", (400, 250)), ("4500:100", (4500, 100)), (":100", (500, 100))])
def test_every(run_train, flag, want):
    tc = run_train("--every", flag)[0].train
    assert (tc.eval_every, tc.ckpt_every) == want


@pytest.mark.parametrize("flag, want", [
    ("16:4:2,3", (16, 4, (2, 3))),
    (":6", (16, 6, (3,))),
    ("::3,2,3", (16, 1, (2, 3))),  # sorted, without repeats
    ("8", (8, 1, (3,))),
    ("::", (16, 1, (3,))),
])
def test_unet(run_train, flag, want):
    m = run_train("--unet", flag)[0].model
    assert (m.base_channels, m.res_blocks, m.attn_levels) == want


def test_unet_parts_left_out_keep_the_resumed_runs_shape(run_train, tmp_path):
    store = tmp_path / "store"
    store.mkdir()
    saved = {"base_channels": 16, "res_blocks": 4, "attn_levels": [2, 3], "self_cond": True}
    (store / "flow-8-sc.json").write_text(json.dumps({"config": {"model": saved}}))
    m = run_train("--resume", "--name", "flow-8-sc")[0].model
    assert (m.res_blocks, m.attn_levels, m.self_cond) == (4, (2, 3), True)
    m = run_train("--resume", "--name", "flow-8-sc", "--unet", ":6")[0].model
    assert (m.base_channels, m.res_blocks, m.attn_levels, m.self_cond) == (16, 6, (2, 3), True)


def test_augment_always_relabels(run_train):
    assert run_train("--augment")[0].train.augment is True
    assert run_train("--augment")[0].train.relabel is True
    tc = run_train()[0].train
    assert not tc.augment and not tc.relabel


@pytest.mark.parametrize("flag, density, family, n_eval", [
    (None, (0.3, 0.3), "", 250),
    ("table1", (0.3, 0.3), "", 250),
    ("table1:0.2", (0.2, 0.2), "", 250),
    ("table1:0.2:0.4", (0.2, 0.4), "", 250),
    ("mix", (0.0, 0.0), "mix", 500),
    ("dfs", (0.0, 0.0), "dfs", 500),
])
def test_mazes_on_train(run_train, flag, density, family, n_eval):
    data = run_train(*(["--mazes", flag] if flag else []), "--n-train", "40", "--seed", "3")[0].data
    assert (data.density, data.family, data.n_eval, data.n_train, data.seed, data.size) == \
        (density, family, n_eval, 40, 3, 8)


def test_size_64_is_for_the_maze_families(run_train, capsys):
    data = run_train("--mazes", "mix+table1", size=64)[0].data  # no Table-1 dataset at 64: the families' defaults
    assert (data.size, data.family, data.n_train, data.n_eval, data.min_length) == (64, "mix+table1", 40000, 500, 20)
    assert run_train("--mazes", "dfs", "--n-train", "300", size=64)[0].data.n_train == 300
    assert "no Table-1 dataset for size 64" in refused(capsys, "train", "--model", "flow", "--size", "64")
    assert "invalid choice: 40" in refused(capsys, "train", "--model", "flow", "--size", "40", "--mazes", "mix")
    assert "invalid int value: 'big'" in refused(capsys, "train", "--model", "flow", "--size", "big")
    assert "invalid choice: 40" in refused(capsys, "data", "--size", "40", "--mazes", "mix")


def test_mazes_on_data(monkeypatch, capsys):
    made = []

    def fake_ensure(cfg, data_dir):
        made.append(cfg)
        return {"train": {"walls": [0] * cfg.n_train}, "eval": {"walls": [0] * cfg.n_eval}}

    monkeypatch.setattr(cli, "ensure_dataset", fake_ensure)
    assert cli.main(["data", "--size", "48", "16", "--mazes", "mix", "--n-train", "40000"]) == 0
    assert [(c.size, c.family, c.density, c.n_train, c.n_eval) for c in made] == \
        [(48, "mix", (0.0, 0.0), 40000, 500), (16, "mix", (0.0, 0.0), 40000, 500)]
    made.clear()
    assert cli.main(["data", "--size", "8", "--mazes", "table1:0.1:0.2"]) == 0
    assert [(c.family, c.density, c.n_train) for c in made] == [("", (0.1, 0.2), 5000)]
    assert "8x8: 5000 train / 250 eval" in capsys.readouterr().out


@pytest.mark.parametrize("flags, message", [
    (["--onpolicy", "0.5:l1"], "on-policy loss must be one of velocity, x0"),
    (["--onpolicy", "1.5"], "on-policy fraction must be in [0, 1]"),
    (["--onpolicy", ":x0"], "the fraction F is required"),
    (["--onpolicy", "0.5:x0:2"], "expected F[:LOSS]"),
    (["--onestep", "half"], "one-step fraction: expected a number"),
    (["--onestep", "1:l2"], "one-step loss must be one of"),
    (["--onestep", "1:hinge:0.5"], "one-step fail weight must be >= 1"),
    (["--onestep", "1:hinge:3:4"], "expected F[:LOSS[:W]]"),
    (["--onestep", "0:hinge"], "onestep_loss is the loss of the one-step rows"),  # TrainConfig's own check
    (["--onpolicy", "0.6", "--onestep", "0.6"], "must be at most 1"),
    (["--lr", "1e-3:x"], "warm-up: expected a whole number"),
    (["--lr", "-1"], "lr must be >= 0"),
    (["--every", "0"], "eval every must be >= 1"),
    (["--every", "500:250:5"], "expected EVAL[:CKPT]"),
    (["--unet", "16:0"], "res blocks must be >= 1"),
    (["--unet", "wide"], "U-Net width: expected a whole number"),
    (["--unet", "::2,,3"], "attention levels: expected levels like 2,3"),
    (["--unet", "::4"], "outside the U-Net's levels 0..3"),  # the model config's own check
    (["--unet", "1:2:3:4"], "expected C:B:A"),
    (["--mazes", "table1:0.5:0.2"], "density must be p or lo:hi"),
    (["--mazes", "nope"], "unknown data family 'nope'"),
    (["--mazes", "mix:0.3"], "only table1 takes a density"),
    (["--relabel"], "unrecognized arguments: --relabel"),
    (["--t1-fraction", "0.5"], "unrecognized arguments: --t1-fraction"),
])
def test_bad_values_are_argparse_errors(capsys, flags, message):
    err = refused(capsys, "train", "--model", "flow", "--size", "8", *flags)
    assert message in err


def test_onestep_is_for_flow(capsys):
    assert "one-step rows are for --model flow only" in refused(capsys, "train", "--model", "diff", "--size", "8",
                                                                 "--onestep", "1")


def test_data_refuses_a_bad_maze_spec(capsys):
    assert "argument --mazes" in refused(capsys, "data", "--mazes", "table1:2")


def card_configs(card: Path) -> tuple[TrainConfig, UNetConfig, DataConfig]:
    """A card's config.train / .model / .data (older cards leave some fields at their defaults)."""
    cfg = json.loads(card.read_text())["config"]
    return (TrainConfig.from_dict(cfg["train"]), UNetConfig.from_dict(cfg["model"]),
            DataConfig.from_dict(cfg["data"]))


def card_flags(t: TrainConfig, m: UNetConfig, d: DataConfig) -> list[str]:
    """The train flags (after --model and --size) that give these configs."""
    flags = ["--steps", str(t.steps), "--batch-size", str(t.batch_size), "--lr", f"{t.lr}:{t.warmup}:{t.cooldown}",
             "--ema-decay", str(t.ema_decay), "--precision", t.precision, "--diff-weighting", t.diff_weighting,
             "--length-power", str(t.length_power), "--onpolicy", f"{t.onpolicy_fraction}:{t.onpolicy_loss}",
             "--onestep", f"{t.onestep_fraction}:{t.onestep_loss}:{t.onestep_fail_weight}",
             "--n-train", str(d.n_train), "--conditioning", m.conditioning,
             "--unet", f"{m.base_channels}:{m.res_blocks}:{','.join(map(str, m.attn_levels))}",
             "--every", f"{t.eval_every}:{t.ckpt_every}", "--train-seed", str(t.seed), "--seed", str(d.seed),
             "--self-cond-passes", str(t.self_cond_passes),
             "--mazes", d.family or "table1:{}:{}".format(*d.density)]
    return flags + ["--augment"] * t.augment + ["--self-cond"] * m.self_cond


@pytest.mark.parametrize("card", CARDS, ids=[c.stem for c in CARDS])
def test_every_committed_card_can_be_trained_again_from_the_cli(run_train, card):
    t, m, d = card_configs(card)
    assert t.relabel == t.augment  # what --augment gives
    run = run_train(*card_flags(t, m, d), model=t.kind, size=d.size)[0]
    assert (run.train, run.model, run.data) == (t, m, d)


def test_cards_exist():
    assert len(CARDS) >= 10


def verb_parser(name: str) -> argparse.ArgumentParser:
    ap = cli.build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def help_text(capsys, monkeypatch, verb: str) -> str:
    monkeypatch.setenv("COLUMNS", "80")
    with pytest.raises(SystemExit) as e:
        cli.main([verb, "--help"])
    assert e.value.code == 0
    return capsys.readouterr().out


def test_train_help_lists_at_most_30_options(capsys, monkeypatch):
    assert len(verb_parser("train")._actions) <= 30  # -h/--help included
    text = help_text(capsys, monkeypatch, "train")
    options = text.split("options:\n", 1)[1].splitlines()
    assert len(options) == len(verb_parser("train")._actions)  # one line per option
    assert all(line.startswith("  -") for line in options)
    assert options[0].startswith("  -h, --help")


@pytest.mark.parametrize("verb", ["data", "train", "eval", "export", "soup", "ensemble", "guide", "curves"])
def test_each_verbs_help_fits_one_screen(capsys, monkeypatch, verb):
    lines = help_text(capsys, monkeypatch, verb).splitlines()
    assert len(lines) <= 40 and max(map(len, lines)) <= 80
