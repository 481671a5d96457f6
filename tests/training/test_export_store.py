"""Export (training.export): TorchScript file + JSON card from a tiny trained
checkpoint."""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, replace

import pytest
import torch

from genplanner import exported, selfcond
from genplanner.nn.unet import UNet
from genplanner.samplers import SAMPLERS
from tiny_run import tiny_run
from training.export import export
from training.train import RunConfig, resumed_model_shape, train

CARD_FIELDS = {"name", "kind", "grid_size", "sampler", "default_steps", "max_steps", "time_convention",
               "conditioning", "parameters", "config", "training", "data_seed", "eval",
               "latency_ms_per_call", "sha256", "torch_version", "exported_at", "weights_storage"}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


def inputs(b, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    cond = (torch.rand(b, 3, n, n, generator=g) < 0.3).float()
    return torch.randn(b, 1, n, n, generator=g), torch.rand(b, generator=g), cond


@pytest.mark.parametrize("kind,conditioning", [("flow", "all"), ("diff", "all"), ("cnn", "walls")])
def test_export_card_hash_and_scripted_equals_eager(kind, conditioning, tmp_path, data_dir):
    run = tiny_run(kind, steps=3)
    run = replace(run, model=replace(run.model, conditioning=conditioning))
    train(run, tmp_path / "run", data_dir, progress=False)
    ckpt = tmp_path / "run" / "last.pt"
    out = export(ckpt, tmp_path / "store", data_dir, eval_mazes=4)

    name = f"{kind}-8" + ("" if conditioning == "all" else f"-{conditioning}")
    assert out == tmp_path / "store" / f"{name}.pt"
    card = json.loads(out.with_suffix(".json").read_text())
    assert CARD_FIELDS <= set(card)
    sampler = SAMPLERS[kind]
    assert card["name"] == name and card["kind"] == kind and card["grid_size"] == 8
    assert card["sampler"] == sampler.name and card["default_steps"] == sampler.default_steps
    assert card["conditioning"] == conditioning
    assert card["config"] == json.loads(json.dumps(asdict(run)))
    assert RunConfig.from_dict(card["config"]) == run  # the model rebuilds from the card
    assert card["training"]["steps"] == 3
    assert card["data_seed"] == run.data.seed
    assert card["eval"]["n"] == 4 and card["eval"]["steps"] == sampler.default_steps
    assert card["torch_version"] == torch.__version__
    assert "t=0" in card["time_convention"] and "t=1" in card["time_convention"]
    assert card["sha256"] == hashlib.sha256(out.read_bytes()).hexdigest()

    assert card["weights_storage"] == "float16"
    assert {p.dtype for p in torch.jit.load(str(out)).parameters()} == {torch.float16}  # on disk

    sd = torch.load(ckpt, weights_only=True)
    eager = UNet(run.model).eval()
    # the file holds the EMA weights rounded to float16; the eager net with the same rounding is the reference
    eager.load_state_dict({k: v.half().float() for k, v in sd["ema"].items()})
    assert card["parameters"] == sum(p.numel() for p in eager.parameters())
    loaded = exported.load(out)
    x, t, c = inputs(3, 8)
    with torch.no_grad():
        expected = eager(x, t, c)
        assert expected.abs().max() > 0  # the head moved off zero: a real comparison
        for _ in range(3):
            assert torch.equal(loaded(x, t, c), expected)
    # the exported module carries the EMA weights, not the raw ones
    scripted_sd = loaded.state_dict()
    assert not all(torch.equal(sd["model"][k], v) for k, v in sd["ema"].items())
    assert all(torch.equal(scripted_sd[k], v.half().float()) for k, v in sd["ema"].items())


def test_export_float32_storage_keeps_the_exact_weights(tmp_path, data_dir):
    run = tiny_run("flow", steps=3)
    train(run, tmp_path / "run", data_dir, progress=False)
    ckpt = tmp_path / "run" / "last.pt"
    half = export(ckpt, tmp_path / "half", data_dir, eval_mazes=4)
    full = export(ckpt, tmp_path / "full", data_dir, eval_mazes=4, storage="float32")
    assert json.loads(full.with_suffix(".json").read_text())["weights_storage"] == "float32"
    sd = torch.load(ckpt, weights_only=True)["ema"]
    loaded = exported.load(full).state_dict()
    assert all(torch.equal(loaded[k], v) for k, v in sd.items())
    # weights are most of the file, so half precision saves a large share of it even for a tiny net
    assert half.stat().st_size < 0.8 * full.stat().st_size


@pytest.mark.parametrize("how", ["resume", "init"])
def test_training_restarts_from_an_exported_model(how, tmp_path, data_dir):
    """A later run continues a committed model: --resume with no runs/ checkpoint
    (warm restart from model_store/) and --init from an exported file both load its weights."""
    run = tiny_run("flow", steps=3)
    train(run, tmp_path / "run", data_dir, progress=False)
    out = export(tmp_path / "run" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    weights = exported.load(out).state_dict()
    longer = replace(run, train=replace(run.train, steps=4, lr=0.0))  # lr 0: the weights stay as loaded
    kw = dict(resume=True, store_file=out) if how == "resume" else dict(init=out)
    st = train(longer, tmp_path / "next", data_dir, progress=False, **kw)
    assert st.step == 4
    assert all(torch.equal(st.model.state_dict()[k], v) for k, v in weights.items() if k != "cond_keep")
    card = json.loads(out.with_suffix(".json").read_text())
    assert st.train_seconds >= card["training"]["seconds"]  # the parent's compute is counted
    # and so is its CPU time: the card's CPU-hours are the parent's share of the new count
    assert st.cpu_seconds > 3600 * card["training"]["cpu_hours"] >= 0


def test_init_grows_a_deeper_net_from_an_exported_model(tmp_path, data_dir):
    """--init with more res blocks (--unet) than the parent's: the new blocks start as the
    identity, so the grown net (lr 0) predicts exactly what the parent does."""
    run = tiny_run("flow", steps=20, warmup=0, lr=3e-3)
    train(run, tmp_path / "run", data_dir, progress=False)
    out = export(tmp_path / "run" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    parent = exported.load(out)
    deeper = replace(run, model=replace(run.model, res_blocks=2), train=replace(run.train, steps=1, lr=0.0))
    st = train(deeper, tmp_path / "deep", data_dir, init=out, progress=False)
    init_rows = [h for h in st.history if "init_from" in h]
    assert len(init_rows) == 1 and init_rows[0]["grown_blocks"] == 6  # 2 encoder + 2 decoder res blocks, 2 attention
    # same kind and size: the parent's learning curve goes on in the grown run's history
    card = json.loads(out.with_suffix(".json").read_text())
    parent_rows = [h for h in card["training"]["history"] if "step" in h]
    assert parent_rows and st.history[:len(parent_rows)] == parent_rows
    assert st.history[len(parent_rows)] is init_rows[0]
    g = torch.Generator().manual_seed(0)
    x, t = torch.randn(4, 1, 8, 8, generator=g), torch.rand(4, generator=g)
    cond = (torch.rand(4, 3, 8, 8, generator=g) < 0.3).float()
    with torch.no_grad():
        want = parent(x, t, cond)
        assert want.abs().mean() > 0.05  # a trained parent, not the zero head
        torch.testing.assert_close(st.ema.eval()(x, t, cond), want, rtol=1e-5, atol=1e-6)


def test_init_from_another_size_or_kind_starts_a_new_curve(tmp_path, data_dir):
    """A curriculum parent of another size or objective measured another task: its
    held-out rows are not carried into the child's history (only the init row)."""
    run = tiny_run("flow", steps=4, warmup=0)
    run = replace(run, train=replace(run.train, eval_every=2))
    train(run, tmp_path / "run", data_dir, progress=False)
    parent = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert any("step" in h for h in parent["history"])
    child = replace(run, train=replace(run.train, kind="diff", steps=1))
    st = train(child, tmp_path / "diff", data_dir, init=tmp_path / "run" / "last.pt", progress=False)
    assert st.history[0]["init_from"].endswith("last.pt")  # nothing of the parent's before it
    assert [h["step"] for h in st.history if "step" in h] == [1]  # only the child's own evaluation


def test_resume_keeps_the_shape_of_a_grown_run(tmp_path, data_dir):
    """`train --resume` without --unet continues the saved net's shape: from
    the runs/ checkpoint when there is one, else from the exported model's card."""
    run = tiny_run("flow", steps=2)
    deep = replace(run, model=replace(run.model, res_blocks=2))
    train(deep, tmp_path / "run", data_dir, progress=False)
    out = export(tmp_path / "run" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    assert resumed_model_shape(tmp_path / "run" / "last.pt")["res_blocks"] == 2
    assert resumed_model_shape(tmp_path / "none.pt", out) == {"base_channels": 8, "res_blocks": 2, "attn_levels": (1,),
                                                          "self_cond": False}
    assert resumed_model_shape(tmp_path / "none.pt", tmp_path / "store" / "missing.pt") == {}


def test_resume_keeps_grown_attention_levels(tmp_path, data_dir):
    """A run grown with more attention levels resumes as itself (a tuple, as the
    config wants, whether read from the checkpoint or from the card)."""
    run = tiny_run("flow", steps=2)
    wide = replace(run, model=replace(run.model, attn_levels=(0, 1)))
    train(wide, tmp_path / "run", data_dir, progress=False)
    out = export(tmp_path / "run" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    assert resumed_model_shape(tmp_path / "run" / "last.pt")["attn_levels"] == (0, 1)
    assert resumed_model_shape(tmp_path / "none.pt", out)["attn_levels"] == (0, 1)


def test_cli_refuses_attention_outside_the_net(tmp_path, capsys):
    from training.__main__ import main
    with pytest.raises(SystemExit) as e:
        main(["train", "--model", "flow", "--size", "8", "--unet", "::4", "--steps", "1",
              "--data-dir", str(tmp_path), "--runs", str(tmp_path / "runs")])
    assert e.value.code == 2
    assert "outside the U-Net's levels 0..3" in capsys.readouterr().err


def test_init_gains_self_conditioning_and_exports_it(tmp_path, data_dir):
    """--init --self-cond from a plain export: the x̂_0 input starts at zero
    weight (lr 0: the parent's function), the run's history says so, and the
    export is a self-conditioned net whose card the sampler scores."""
    run = tiny_run("flow", steps=20, warmup=0, lr=3e-3)
    train(run, tmp_path / "run", data_dir, progress=False)
    out = export(tmp_path / "run" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    parent = exported.load(out)
    sc = replace(run, model=replace(run.model, self_cond=True), train=replace(run.train, steps=1, lr=0.0))
    st = train(sc, tmp_path / "sc", data_dir, init=out, progress=False)
    init_row = [h for h in st.history if "init_from" in h][-1]
    assert init_row.get("gained_self_cond") is True and "grown_blocks" not in init_row
    g = torch.Generator().manual_seed(0)
    x, t = torch.randn(4, 1, 8, 8, generator=g), torch.rand(4, generator=g)
    cond = (torch.rand(4, 3, 8, 8, generator=g) < 0.3).float()
    with torch.no_grad():
        want = parent(x, t, cond)
        got = st.ema.eval()(x, t, selfcond.condition(cond, torch.randn(4, 1, 8, 8, generator=g)))
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    sc_out = export(tmp_path / "sc" / "last.pt", tmp_path / "store", data_dir, eval_mazes=4)
    assert sc_out.name == "flow-8-sc.pt"  # its own default name: never over the plain flow-8
    card = json.loads(sc_out.with_suffix(".json").read_text())
    assert card["config"]["model"]["self_cond"] is True and card["eval"]["n"] == 4
    assert selfcond.wants(exported.load(sc_out))
    assert resumed_model_shape(tmp_path / "sc" / "last.pt")["self_cond"] is True
    # a resume keeps the inputs: the plain run (or its export) cannot go on as a self-conditioned one
    with pytest.raises(ValueError, match="is not self-conditioned.*--init"):
        train(sc, tmp_path / "run", data_dir, resume=True, progress=False)
    with pytest.raises(ValueError, match="is not self-conditioned.*--init"):
        train(sc, tmp_path / "none", data_dir, resume=True, store_file=out, progress=False)


def test_card_names_the_threads_the_run_trained_with_not_the_exporters(tmp_path, data_dir):
    # training.curves turns the oldest history rows' wall seconds into CPU time
    # with the card's training.threads, so an export on more threads must not change it
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        train(tiny_run("flow", steps=2), tmp_path / "run", data_dir, progress=False)
        ckpt = tmp_path / "run" / "last.pt"
        assert torch.load(ckpt, weights_only=True)["threads"] == 1
        torch.set_num_threads(2)
        out = export(ckpt, tmp_path / "store", data_dir, eval_mazes=2)
        card = json.loads(out.with_suffix(".json").read_text())
        assert card["training"]["threads"] == 1
        assert card["latency_ms_per_call"]["threads"] == 2  # latency is the exporter's, and says so
    finally:
        torch.set_num_threads(before)


def test_export_refuses_a_card_scored_on_no_mazes(tmp_path, data_dir, capsys):
    from training.__main__ import main
    train(tiny_run("flow", steps=2), tmp_path / "run", data_dir, progress=False)
    ckpt = tmp_path / "run" / "last.pt"
    with pytest.raises(ValueError, match="must be >= 1"):
        export(ckpt, tmp_path / "store", data_dir, eval_mazes=0)
    with pytest.raises(SystemExit) as e:
        main(["export", str(ckpt), "--store", str(tmp_path / "store"), "--eval-mazes", "0",
              "--data-dir", str(data_dir)])
    assert e.value.code == 2 and "--eval-mazes: must be >= 1, got 0" in capsys.readouterr().err
