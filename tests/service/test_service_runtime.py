"""The runtime switch (GENPLANNER_RUNTIME, genplanner.runtimes) through the service:
it picks what runs the nets, says so in the cards, /readyz and /metrics, and
an unknown value stops start-up with a message naming the choices."""
from __future__ import annotations

import pytest
import torch
from pydantic import ValidationError
from svc_helpers import MAZE, running, settings, tiny_unet, write_model

from genplanner import runtimes
from service import Settings

pytestmark = pytest.mark.anyio
pytest.importorskip("onnxruntime")


def test_onnxruntime_is_the_default_and_torchscript_can_be_chosen(monkeypatch):
    monkeypatch.delenv("GENPLANNER_RUNTIME", raising=False)
    assert Settings().runtime == "onnxruntime"
    monkeypatch.setenv("GENPLANNER_RUNTIME", "torchscript")
    assert Settings().runtime == "torchscript"


def test_an_unknown_runtime_is_a_clear_startup_error(monkeypatch):
    monkeypatch.setenv("GENPLANNER_RUNTIME", "tensorrt")
    with pytest.raises(ValidationError, match=r"runtime must be one of \['onnxruntime', 'torchscript'\], "
                                              r"got 'tensorrt'"):
        Settings()


@pytest.mark.parametrize("runtime", ["onnxruntime", "torchscript"])
async def test_the_switch_picks_the_runtime_and_says_so(store, runtime):
    async with running(store, runtime=runtime) as (app, client):
        cards = (await client.get("/models")).json()["models"]
        ready = (await client.get("/readyz")).json()
        metrics = (await client.get("/metrics")).text
        modules = {m.name: m.module for m in app.state.registry.models.values()}
    assert {c["runtime"] for c in cards} == {runtime} and not any("runtime_note" in c for c in cards)
    assert set(ready["runtimes"].values()) == {runtime}
    assert f'genplanner_model_runtime{{model="flow-8",runtime="{runtime}"}} 1.0' in metrics
    want = runtimes.OnnxNet if runtime == "onnxruntime" else torch.jit.ScriptModule
    assert all(isinstance(m, want) for m in modules.values())
    if runtime == "onnxruntime":  # converted nets are cached beside the store's files, by their hash
        assert any((store / runtimes.CACHE_DIR).glob("*.onnx"))


async def test_both_runtimes_give_the_same_plans(store):
    bodies = [{"maze": {"grid": MAZE}, "model": model, "seed": seed, "samples": 3, "return_trajectory": True}
              for model in ("flow-8", "diff-16", "cnn-8") for seed in (1, 2)]
    answers = {}
    for runtime in ("torchscript", "onnxruntime"):
        async with running(store, runtime=runtime) as (_, client):
            answers[runtime] = [(await client.post("/plan", json=b)).json() for b in bodies]
    for ts, ort in zip(answers["torchscript"], answers["onnxruntime"]):
        assert ts["path_mask"] == ort["path_mask"] and ts["validity"] == ort["validity"]
        if ts.get("trajectory"):
            torch.testing.assert_close(torch.tensor(ort["trajectory"]), torch.tensor(ts["trajectory"]),
                                       atol=1e-4, rtol=1e-4)


async def test_a_model_that_does_not_convert_is_served_by_torchscript(tmp_path, monkeypatch):
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(tiny_unet("flow", 1)))
    monkeypatch.setattr(runtimes, "export_onnx", lambda net, grid: (_ for _ in ()).throw(RuntimeError("no op")))
    async with running(tmp_path) as (app, client):
        card = (await client.get("/models")).json()["models"][0]
        answer = await client.post("/plan", json={"maze": {"grid": MAZE}, "seed": 1})
    assert card["runtime"] == "torchscript" and "no op" in card["runtime_note"]
    assert answer.status_code == 200
