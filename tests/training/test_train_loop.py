"""The training loop (training.train): every kind trains, resume is exact,
checkpoints are self-describing."""
from __future__ import annotations

from dataclasses import asdict, replace

import pytest
import torch

from genplanner.nn.unet import UNet
from training.objectives import loss_fn
from training.predict import conditions, targets
from training.train import REMOVED, RunConfig, State, TrainConfig, dihedral, prior_cpu_seconds, step_generator, train
from training.data import ensure_dataset
from tiny_run import TINY_DATA, tiny_run


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    ensure_dataset(TINY_DATA, d, workers=1)
    return d


def fixed_batch_loss(kind, model, data_dir):
    """Loss on the first 16 train mazes with fixed noise."""
    tr = ensure_dataset(TINY_DATA, data_dir, workers=1)["train"]
    x0, cond = targets(tr, slice(0, 16)), conditions(tr, slice(0, 16))
    with torch.no_grad():
        return float(loss_fn(kind, model, x0, cond, torch.Generator().manual_seed(123)))


def state_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("kind", ["flow", "diff", "cnn"])
def test_each_kind_trains_and_loss_decreases(kind, tmp_path, data_dir):
    run = tiny_run(kind, steps=40, warmup=0, lr=3e-3, batch_size=16)
    st = train(run, tmp_path / "run", data_dir, progress=False)
    assert st.step == 40
    untrained = UNet(run.model).eval()  # zero head: the loss of the constant-0 prediction
    trained = st.model.eval()
    before, after = fixed_batch_loss(kind, untrained, data_dir), fixed_batch_loss(kind, trained, data_dir)
    assert torch.isfinite(torch.tensor(after))
    assert after < 0.9 * before, f"{kind}: loss {before:.4f} -> {after:.4f}"
    # the final held-out check ran and was recorded
    assert st.history and st.history[-1]["step"] == 40
    assert 0.0 <= st.history[-1]["validity"] <= 100.0


def test_exact_resume(tmp_path, data_dir):
    run6 = tiny_run("flow", steps=6)
    straight = train(run6, tmp_path / "straight", data_dir, progress=False)
    half = train(replace(run6, train=replace(run6.train, steps=3)), tmp_path / "split", data_dir, progress=False)
    resumed = train(run6, tmp_path / "split", data_dir, resume=True, progress=False)
    assert resumed.step == 6
    assert resumed.cpu_seconds > half.cpu_seconds > 0  # the CPU-time count goes on across the resume
    assert state_equal(straight.model.state_dict(), resumed.model.state_dict())
    assert state_equal(straight.ema.state_dict(), resumed.ema.state_dict())
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "split" / "last.pt", weights_only=True)
    assert a["step"] == b["step"] == 6
    assert state_equal(a["model"], b["model"]) and state_equal(a["ema"], b["ema"])


def test_same_config_gives_same_weights(tmp_path, data_dir):
    run = tiny_run("diff", steps=3)
    a = train(run, tmp_path / "a", data_dir, progress=False)
    b = train(run, tmp_path / "b", data_dir, progress=False)
    assert state_equal(a.model.state_dict(), b.model.state_dict())
    assert state_equal(a.ema.state_dict(), b.ema.state_dict())


def test_resume_at_target_step_does_nothing(tmp_path, data_dir):
    run = tiny_run("cnn", steps=2)
    first = train(run, tmp_path / "r", data_dir, progress=False)
    again = train(run, tmp_path / "r", data_dir, resume=True, progress=False)
    assert again.step == 2
    assert state_equal(first.model.state_dict(), again.model.state_dict())


def is_primitive(obj) -> bool:
    if isinstance(obj, dict):
        return all(isinstance(k, str) and is_primitive(v) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return all(is_primitive(v) for v in obj)
    return obj is None or isinstance(obj, (bool, int, float, str))


def test_checkpoint_is_weights_only_and_self_describing(tmp_path, data_dir):
    run = tiny_run("diff", steps=2, augment=True)
    train(run, tmp_path / "ck", data_dir, progress=False)
    sd = torch.load(tmp_path / "ck" / "last.pt", weights_only=True)
    assert {"config", "model", "ema", "opt", "step", "train_seconds", "cpu_seconds", "history"} <= set(sd)
    # history rows hold the count rounded to 0.1 s, so compare at that precision
    assert sd["cpu_seconds"] > 0 and all(0 <= h["cpu_seconds"] <= round(sd["cpu_seconds"], 1) for h in sd["history"])
    assert sd["step"] == 2
    assert is_primitive(sd["config"]) and is_primitive(sd["history"])
    assert sd["config"] == asdict(run)
    assert RunConfig.from_dict(sd["config"]) == run
    # the model rebuilds from the file alone
    net = UNet(RunConfig.from_dict(sd["config"]).model)
    net.load_state_dict(sd["ema"])


def test_checkpoint_every(tmp_path, data_dir):
    run = tiny_run("flow", steps=4, ckpt_every=2, eval_every=2)
    st = train(run, tmp_path / "ck", data_dir, progress=False)
    assert [h["step"] for h in st.history] == [2, 4]
    assert torch.load(tmp_path / "ck" / "last.pt", weights_only=True)["step"] == 4


def test_bad_kind_and_size(tmp_path, data_dir):
    run = tiny_run("flow")
    with pytest.raises(ValueError, match="kind"):
        train(replace(run, train=replace(run.train, kind="gan")), tmp_path, data_dir, progress=False)
    with pytest.raises(ValueError, match="divisible"):
        train(replace(run, data=replace(run.data, size=9)), tmp_path, data_dir, progress=False)


def test_step_generator_depends_on_seed_step_rank():
    draw = lambda *a: torch.rand(4, generator=step_generator(*a))  # noqa: E731
    assert torch.equal(draw(0, 5, 0), draw(0, 5, 0))
    assert not torch.equal(draw(0, 5, 0), draw(0, 6, 0))
    assert not torch.equal(draw(0, 5, 0), draw(0, 5, 1))
    assert not torch.equal(draw(0, 5, 0), draw(1, 5, 0))


def test_dihedral_group():
    x = torch.arange(2 * 3 * 4 * 4).reshape(2, 3, 4, 4)
    images = [dihedral(x, k) for k in range(8)]
    assert torch.equal(images[0], x)
    assert len({tuple(im.flatten().tolist()) for im in images}) == 8  # eight distinct symmetries
    for im in images:  # each is a permutation of the cells, the same for every channel
        assert sorted(im.flatten().tolist()) == sorted(x.flatten().tolist())


def test_lr_schedule_warmup_stable_cooldown():
    from training.train import lr_at
    tc = tiny_run("flow", steps=100, warmup=10, cooldown=20, lr=1.0).train
    assert lr_at(tc, 0) == pytest.approx(0.1)
    assert lr_at(tc, 9) == pytest.approx(1.0)
    assert lr_at(tc, 50) == 1.0
    assert lr_at(tc, 90) == pytest.approx(0.5)
    assert lr_at(tc, 99) == pytest.approx(0.05)
    assert lr_at(tc, 100) == 0.0
    # a warm restart warms up again from its own start, and cooldown=0 means none
    assert lr_at(tc, 60, warmup_from=60) == pytest.approx(0.1)
    assert lr_at(replace(tc, cooldown=0), 99) == 1.0


def test_exact_resume_rewarms_only_when_the_schedule_raises_the_lr():
    from training.train import resume_warmup_from
    saved = tiny_run("flow", steps=100, warmup=10, cooldown=20, lr=1.0).train
    # the same schedule (an interrupted run picked up again): no new warm-up
    assert resume_warmup_from(saved, saved, 50) == 0
    assert resume_warmup_from(saved, saved, 100) == 0
    # more steps during the stable phase: the lr is unchanged, no new warm-up
    assert resume_warmup_from(replace(saved, steps=200), saved, 50) == 0
    # a finished, cooled-down run extended: lr would jump from 0 to the peak
    assert resume_warmup_from(replace(saved, steps=300), saved, 100) == 100


def test_prior_cpu_seconds_of_cards_and_checkpoints():
    """The CPU time a run starts from: a card's CPU-hours, a checkpoint's count, or
    (checkpoints from before the count) one thread per wall second."""
    assert prior_cpu_seconds({"training": {"seconds": 10.0, "cpu_hours": 0.5}}) == 1800.0
    assert prior_cpu_seconds({"training": {"seconds": 10.0}}) == 10.0
    assert prior_cpu_seconds({"train_seconds": 10.0, "cpu_seconds": 25.0}) == 25.0
    assert prior_cpu_seconds({"train_seconds": 10.0}) == 10.0


def test_a_removed_lever_loads_at_its_old_default_and_is_refused_otherwise():
    saved = {**asdict(TrainConfig(kind="flow", steps=7)), **REMOVED}  # a config written before the removal
    assert TrainConfig.from_dict(saved) == TrainConfig(kind="flow", steps=7)
    for key, value in (("couplings", "pairs.npz"), ("onestep_lean", 2), ("onestep_tie_right", 0.1),
                       ("onpolicy_steps", 4)):
        with pytest.raises(ValueError, match=key):
            TrainConfig.from_dict({**saved, key: value})
    with pytest.raises(TypeError):  # a key that never existed is not silently dropped
        TrainConfig.from_dict({**saved, "bogus": 1})
