"""Runtimes (genplanner.runtimes): a converted planner computes what its
TorchScript file computes, within the stated tolerance, for every kind of
served module (plain, self-conditioned, CNN, ensemble, guided); a net that
does not convert stays on TorchScript and says why; converted files are
cached by the TorchScript file's hash."""
from __future__ import annotations

from dataclasses import asdict, replace

import pytest
import torch

from genplanner import exported, runtimes, selfcond
from genplanner.guidance import Guided
from genplanner.nn.ensemble import Ensemble
from genplanner.samplers import sample
from test_unet import TINY, inputs, perturbed

pytest.importorskip("onnxruntime")

SELF_COND = replace(TINY, self_cond=True)
CNN = replace(TINY, time_embedding=False, use_x=False)


def scripted(cfg, seed):
    return torch.jit.script(perturbed(cfg, seed))


def cond_for(net, b, n, seed=1):
    _, _, c = inputs(b, n, seed)
    if selfcond.wants(net):
        c = selfcond.condition(c, torch.rand(b, 1, n, n, generator=torch.Generator().manual_seed(seed)) * 2 - 1)
    return c


def assert_within_tolerance(ref, out):
    assert out.shape == ref.shape and out.dtype == torch.float32
    assert float((out - ref).abs().max()) <= runtimes.ATOL + runtimes.RTOL * float(ref.abs().max())


@pytest.mark.parametrize("net", [lambda: scripted(TINY, 1), lambda: scripted(SELF_COND, 2), lambda: scripted(CNN, 3),
                                 lambda: torch.jit.script(Ensemble([perturbed(TINY, 4), perturbed(TINY, 5)]))],
                         ids=["unet", "self-cond", "cnn", "ensemble"])
def test_converted_net_matches_torchscript_at_any_batch_and_grid(net):
    net = net()
    done = runtimes.convert(net, "onnxruntime", 8, threads=1)
    assert done.runtime == "onnxruntime" and done.fallback is None and done.max_abs_diff <= 1.0
    assert isinstance(done.module, runtimes.OnnxNet) and selfcond.wants(done.module) == selfcond.wants(net)
    with torch.inference_mode():
        for b, n in ((1, 8), (5, 8), (2, 16)):  # batch and grid are dynamic in the graph
            x, t, _ = inputs(b, n)
            c = cond_for(net, b, n)
            assert_within_tolerance(net(x, t, c), done.module(x, t, c))


def test_guided_planner_converts_both_nets_and_keeps_its_blend():
    planner = Guided(scripted(SELF_COND, 1), scripted(TINY, 2), 2.5, (0.2, 0.9), min_steps=3).eval()
    done = runtimes.convert(planner, "onnxruntime", 8, threads=1)
    g = done.module
    assert done.runtime == "onnxruntime" and isinstance(g, Guided)
    assert isinstance(g.good, runtimes.OnnxNet) and isinstance(g.guide, runtimes.OnnxNet)
    assert (g.weight, g.lo, g.hi, g.min_steps, g.self_cond) == (2.5, 0.2, 0.9, 3, True)
    x, t, _ = inputs(4, 8)
    t = torch.tensor([0.1, 0.5, 0.8, 1.0])  # two rows inside the interval, two outside
    c = cond_for(planner, 4, 8)
    with torch.inference_mode():
        assert_within_tolerance(planner(x, t, c), g(x, t, c))
        rows = [5, 2, 5, 2]  # a batch mixing guided and unguided runs (the batcher's for_rows)
        assert_within_tolerance(planner.for_rows(rows)(x, t, c), g.for_rows(rows)(x, t, c))


def test_a_whole_euler_run_gives_the_same_plan():
    net = scripted(SELF_COND, 6)
    onnx = runtimes.convert(net, "onnxruntime", 16, threads=1).module
    _, _, c = inputs(6, 16)
    with torch.inference_mode():
        ref, _ = sample("flow", net, c, 5, torch.Generator().manual_seed(0))
        out, _ = sample("flow", onnx, c, 5, torch.Generator().manual_seed(0))
    assert_within_tolerance(ref, out)


def card_of(cfg) -> dict:
    return {"config": {"model": asdict(cfg)}}


@pytest.mark.parametrize("cfg", [TINY, SELF_COND, CNN], ids=["unet", "self-cond", "cnn"])
def test_the_eager_twin_is_exported_where_the_card_describes_it(cfg, tmp_path):
    pt = tmp_path / "net.pt"
    exported.save(scripted(cfg, 1), pt)
    net = exported.load(pt)
    twin = runtimes.eager_twin(net, card_of(cfg))
    x, t, _ = inputs(2, 8)
    c = cond_for(net, 2, 8)
    with torch.inference_mode():
        assert_within_tolerance(net(x, t, c), twin(x, t, c))
    done = runtimes.convert_net(net, "onnxruntime", 8, 1, pt, tmp_path / "cache", card_of(cfg))
    assert done.runtime == "onnxruntime"
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [runtimes.cache_key(pt, "twin")]


def test_an_ensemble_card_rebuilds_its_members():
    net = torch.jit.script(Ensemble([perturbed(TINY, 4), perturbed(TINY, 5)]))
    card = {"ensemble": {"members": [card_of(TINY), card_of(TINY)]}}
    assert isinstance(runtimes.eager_twin(net, card), Ensemble)
    assert runtimes.convert_net(net, "onnxruntime", 8, 1, card=card).runtime == "onnxruntime"


def test_a_card_that_does_not_describe_the_net_falls_back_to_the_scripted_export(tmp_path):
    net = scripted(TINY, 1)
    assert runtimes.eager_twin(net, card_of(replace(TINY, base_channels=16))) is None  # weights do not fit
    assert runtimes.eager_twin(net, {"config": {}}) is None
    walls = card_of(replace(TINY, conditioning="walls"))  # loads, but hides start and goal: computes otherwise
    assert runtimes.eager_twin(net, walls) is not None
    pt = tmp_path / "net.pt"
    exported.save(net, pt)
    done = runtimes.convert_net(exported.load(pt), "onnxruntime", 8, 1, pt, tmp_path / "cache", walls)
    assert done.runtime == "onnxruntime" and done.fallback is None
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == sorted(
        [runtimes.cache_key(pt, "twin"), runtimes.cache_key(pt, "script")])  # the twin was tried and refused


def test_torchscript_runtime_is_the_module_itself():
    net = scripted(TINY, 1)
    done = runtimes.convert(net, "torchscript", 8, threads=1)
    assert done.module is net and done.runtime == "torchscript" and done.fallback is None


def test_unknown_runtime_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"runtime must be one of \['onnxruntime', 'torchscript'\], got 'tvm'"):
        runtimes.convert(scripted(TINY, 1), "tvm", 8, threads=1)


def test_a_net_that_does_not_convert_stays_on_torchscript(monkeypatch):
    def fail(net, grid):
        raise RuntimeError("unsupported operator aten::foo")

    monkeypatch.setattr(runtimes, "export_onnx", fail)
    net = scripted(TINY, 1)
    done = runtimes.convert(net, "onnxruntime", 8, threads=1)
    assert done.module is net and done.runtime == "torchscript"
    assert "conversion (script) failed" in done.fallback and "aten::foo" in done.fallback


def test_a_conversion_outside_the_tolerance_is_refused(monkeypatch):
    monkeypatch.setattr(runtimes.OnnxNet, "forward", lambda self, x, t, c: torch.zeros(x.shape[0], 1, *x.shape[2:]))
    net = scripted(TINY, 1)
    done = runtimes.convert(net, "onnxruntime", 8, threads=1)
    assert done.module is net and done.runtime == "torchscript" and "differs from TorchScript" in done.fallback


def test_a_guided_planner_with_one_bad_net_stays_whole_on_torchscript(monkeypatch):
    real = runtimes.export_onnx
    guide = scripted(TINY, 2)

    def fail_for_guide(net, grid):
        if net is guide:
            raise RuntimeError("no")
        return real(net, grid)

    monkeypatch.setattr(runtimes, "export_onnx", fail_for_guide)
    planner = Guided(scripted(TINY, 1), guide, 2.0).eval()
    done = runtimes.convert(planner, "onnxruntime", 8, threads=1)
    assert done.module is planner and done.runtime == "torchscript" and "no" in done.fallback


def test_converted_files_are_cached_by_the_torchscript_hash(tmp_path, monkeypatch):
    pt = tmp_path / "flow-8.pt"
    exported.save(torch.jit.script(perturbed(TINY, 1)), pt)
    cache = tmp_path / "cache"
    first = runtimes.convert(exported.load(pt), "onnxruntime", 8, 1, pt_path=pt, cache_dir=cache)
    assert first.runtime == "onnxruntime" and [p.name for p in cache.iterdir()] == [runtimes.cache_key(pt, "script")]

    def no_export(net, grid):
        raise AssertionError("exported again although the cache holds the file")

    monkeypatch.setattr(runtimes, "export_onnx", no_export)
    again = runtimes.convert(exported.load(pt), "onnxruntime", 8, 1, pt_path=pt, cache_dir=cache)
    assert again.runtime == "onnxruntime"
    key = runtimes.cache_key(pt, "script")
    exported.save(torch.jit.script(perturbed(TINY, 2)), pt)  # another net under the same name: another key
    assert runtimes.cache_key(pt, "script") != key


def test_cpu_features_reports_amx_and_avx():
    f = runtimes.cpu_features()
    assert set(f) == {"avx2", "avx512", "amx_bf16"} and all(isinstance(v, bool) for v in f.values())
