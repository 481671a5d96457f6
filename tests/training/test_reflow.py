"""Reflow couplings (training.reflow) and training on them (train --couplings)."""
from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pytest
import torch

from training.augment import canonical_paths
from training.data import ensure_dataset
from training.objectives import loss_fn
from training.predict import conditions, targets
from training.reflow import load_couplings, make_couplings, save_couplings
from training.train import TrainConfig, train
from tiny_run import TINY_DATA, tiny_run


def oracle(x, t, cond):
    """A perfect FlowPlanner: the velocity that reaches the A* plan at t = 0."""
    x0 = canonical_paths(cond)
    return (x - x0) / t.clamp(min=1e-6).reshape(-1, 1, 1, 1)


class FailFirstCalls:
    """Plans nothing (every cell -1) for the first `fails` calls, then the oracle."""

    def __init__(self, fails: int):
        self.fails, self.calls = fails, 0

    def __call__(self, x, t, cond):
        self.calls += 1
        if self.calls <= self.fails:
            return (x + 1) / t.clamp(min=1e-6).reshape(-1, 1, 1, 1)
        return oracle(x, t, cond)


def test_oracle_pairs_are_the_astar_plans_from_their_own_noise(tiny_train_split):
    pairs = make_couplings(oracle, tiny_train_split, steps=3, tries=2, seed=5, batch_size=16, n=40)
    assert pairs["maze_index"].tolist() == list(range(40))  # all verified on the first try
    assert np.all(pairs["tries_used"] == 1)
    want = targets(tiny_train_split, slice(0, 40))[:, 0].numpy()
    assert np.array_equal(pairs["x0"], want.astype(np.int8))
    assert pairs["x1"].shape == want.shape and pairs["x1"].dtype == np.float32
    # the noise is the one the plan was sampled from: deterministic, and not shared across mazes
    again = make_couplings(oracle, tiny_train_split, steps=3, tries=2, seed=5, batch_size=16, n=40)
    assert np.array_equal(pairs["x1"], again["x1"])
    assert not np.allclose(pairs["x1"][0], pairs["x1"][1])
    other = make_couplings(oracle, tiny_train_split, steps=3, tries=2, seed=6, batch_size=16, n=40)
    assert not np.allclose(pairs["x1"], other["x1"])


def test_failed_plans_are_retried_with_new_noise_then_dropped(tiny_train_split):
    # steps=1: one call per try; the first batch of 16 fails its first try only
    pairs = make_couplings(FailFirstCalls(1), tiny_train_split, steps=1, tries=2, seed=0, batch_size=16, n=16)
    assert pairs["maze_index"].tolist() == list(range(16)) and np.all(pairs["tries_used"] == 2)
    first = make_couplings(oracle, tiny_train_split, steps=1, tries=2, seed=0, batch_size=16, n=16)
    assert not np.allclose(pairs["x1"], first["x1"])  # the retry drew another noise
    none = make_couplings(FailFirstCalls(10), tiny_train_split, steps=1, tries=3, seed=0, batch_size=16, n=16)
    assert len(none["maze_index"]) == 0 and none["x1"].shape == (0, 8, 8)
    with pytest.raises(ValueError, match="tries"):
        make_couplings(oracle, tiny_train_split, tries=0, n=4)


def test_save_load_roundtrip_and_bad_files(tmp_path, tiny_train_split):
    pairs = make_couplings(oracle, tiny_train_split, steps=2, tries=1, batch_size=8, n=8)
    meta = {"teacher_sha256": "ab" * 32, "data": asdict(TINY_DATA)}
    save_couplings(tmp_path / "c.npz", pairs, meta)
    back, meta_back = load_couplings(tmp_path / "c.npz")
    assert meta_back == {"teacher_sha256": "ab" * 32, "data": dict(asdict(TINY_DATA), density=[0.3, 0.3])}
    assert all(np.array_equal(back[k], pairs[k]) for k in pairs)
    save_couplings(tmp_path / "d.npz", pairs, {"data": asdict(TINY_DATA)})
    with pytest.raises(ValueError, match="not a couplings file"):
        load_couplings(tmp_path / "d.npz")
    save_couplings(tmp_path / "e.npz", dict(pairs, x0=pairs["x0"][:3]), meta)
    with pytest.raises(ValueError, match="disagree"):
        load_couplings(tmp_path / "e.npz")


def test_coupled_flow_loss_uses_the_given_noise_and_t1_fraction():
    g = torch.Generator().manual_seed(0)
    x0 = torch.randint(0, 2, (6, 1, 8, 8)).float() * 2 - 1
    x1 = torch.randn(6, 1, 8, 8)
    cond = torch.zeros(6, 3, 8, 8)
    seen = []

    def exact(x, t, c):
        seen.append(t.clone())
        return x1 - x0  # the velocity of exactly these pairs

    assert loss_fn("flow", exact, x0, cond, g, x1=x1).item() == pytest.approx(0.0, abs=1e-10)
    assert loss_fn("flow", exact, x0, cond, g).item() > 0.5  # fresh noise: not these pairs
    loss_fn("flow", exact, x0, cond, g, x1=x1, t1_fraction=1.0)
    assert torch.equal(seen[-1], torch.ones(6))
    loss_fn("flow", exact, x0, cond, g, x1=x1)
    assert torch.all(seen[-1] < 1)
    with pytest.raises(ValueError, match="flow objective only"):
        loss_fn("diff", exact, x0, cond, g, x1=x1)


def test_config_refuses_couplings_outside_flow():
    with pytest.raises(ValueError, match="flow only"):
        TrainConfig(kind="diff", couplings="c.npz")
    with pytest.raises(ValueError, match="flow only"):
        TrainConfig(kind="cnn", t1_fraction=0.5)
    with pytest.raises(ValueError, match="relabel"):
        TrainConfig(kind="flow", couplings="c.npz", augment=True, relabel=True)
    with pytest.raises(ValueError, match="t1_fraction"):
        TrainConfig(kind="flow", t1_fraction=1.5)


def test_training_on_couplings_fits_them_and_checks_their_source(tmp_path, tiny_data_dir, tiny_train_split):
    pairs = make_couplings(oracle, tiny_train_split, steps=2, tries=1, batch_size=32)
    path = tmp_path / "c.npz"
    save_couplings(path, pairs, {"teacher_sha256": "cd" * 32, "data": asdict(TINY_DATA)})
    run = tiny_run("flow", steps=40, warmup=0, lr=3e-3, batch_size=16, couplings=str(path),
                   couplings_teacher="cd" * 32, t1_fraction=0.5, augment=True)
    st = train(run, tmp_path / "run", tiny_data_dir, progress=False)
    assert st.step == 40
    # one Euler step from a pair's own noise should now land nearer its plan than the untrained net does
    x0 = torch.from_numpy(pairs["x0"][:16, None].astype(np.float32))
    x1 = torch.from_numpy(pairs["x1"][:16, None])
    cond = conditions(tiny_train_split, pairs["maze_index"][:16])
    with torch.no_grad():
        err = (x1 - st.ema.eval()(x1, torch.ones(16), cond) - x0).pow(2).mean().item()
    assert err < (x1 - x0).pow(2).mean().item() * 0.9  # a zero net's one step leaves x1 where it is
    # the couplings must match the run's teacher and dataset
    wrong_teacher = replace(run, train=replace(run.train, couplings_teacher="ef" * 32))
    with pytest.raises(ValueError, match="regenerate"):
        train(wrong_teacher, tmp_path / "run2", tiny_data_dir, progress=False)
    save_couplings(tmp_path / "other.npz", pairs, {"teacher_sha256": "cd" * 32,
                                                  "data": asdict(replace(TINY_DATA, seed=9))})
    wrong_data = replace(run, train=replace(run.train, couplings=str(tmp_path / "other.npz")))
    with pytest.raises(ValueError, match="another dataset"):
        train(wrong_data, tmp_path / "run3", tiny_data_dir, progress=False)


def test_cli_makes_couplings_from_an_exported_teacher_and_trains_on_them(tmp_path, capsys):
    import json

    from training.__main__ import main
    from training.export import export, sha256
    d = tmp_path / "data"
    teacher_run = replace(tiny_run("flow", steps=2), data=replace(TINY_DATA, n_train=5000, n_eval=250))
    train(teacher_run, tmp_path / "teacher", d, progress=False)
    teacher = export(tmp_path / "teacher" / "last.pt", tmp_path / "store", d, eval_mazes=4)
    out = tmp_path / "c.npz"
    # an untrained teacher seldom plans anything: many tries, few pairs; the count is what it is
    assert main(["reflow", "--teacher", str(teacher), "--out", str(out), "--limit", "24", "--tries", "2",
                 "--steps", "2", "--data-dir", str(d), "--threads", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    pairs, meta = load_couplings(out)
    assert report["pairs"] == len(pairs["maze_index"]) and report["mazes"] == 24
    assert meta["teacher_sha256"] == sha256(teacher) and meta["steps"] == 2 and meta["tries"] == 2
    assert meta["data"]["size"] == 8 and meta["data"]["n_train"] == 5000
    # a couplings file with pairs trains; its teacher is written into the run's config
    oracle_pairs = make_couplings(oracle, ensure_dataset(teacher_run.data, d)["train"], steps=2, tries=1, n=32)
    save_couplings(out, oracle_pairs, meta)
    assert main(["train", "--model", "flow", "--size", "8", "--steps", "2", "--couplings", str(out),
                 "--t1-fraction", "0.5", "--base-channels", "8", "--runs", str(tmp_path / "runs"),
                 "--data-dir", str(d), "--no-progress", "--threads", "1", "--eval-every", "1000"]) == 0
    cfg = torch.load(tmp_path / "runs" / "flow-8" / "last.pt", weights_only=True)["config"]["train"]
    assert cfg["couplings"] == str(out) and cfg["couplings_teacher"] == sha256(teacher)
    assert cfg["t1_fraction"] == 0.5


def test_cli_refuses_bad_teachers_and_couplings(tmp_path, capsys):
    from training.__main__ import main
    with pytest.raises(SystemExit) as e:
        main(["reflow", "--teacher", str(tmp_path / "none.pt"), "--out", str(tmp_path / "c.npz")])
    assert e.value.code == 2 and "must both exist" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(SystemExit) as e:
        main(["train", "--model", "flow", "--size", "8", "--couplings", str(tmp_path / "junk.npz")])
    assert e.value.code == 2 and "--couplings" in capsys.readouterr().err
