"""bench.serve_bench's issue-67 figures on a hand-made results dict: the preset
options, the batching gain beside the raw gain, the machine targets."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from bench import serve_bench as sb


def test_preset_options_are_typed():
    assert sb.parse_options("model=flow-48-1step samples=16 early_stop=true") == {
        "model": "flow-48-1step", "samples": 16, "early_stop": True}
    assert sb.parse_options("none") is None
    with pytest.raises(SystemExit, match="model"):
        sb.parse_options("samples=16")


def run(batching, clients, plans_s, p50, batch=1.0, **extra):
    return dict(model="flow-48", batching=batching, clients=clients, steps=10, samples=1, window_rows=plans_s * 10,
                window_rows_s=1.0, throughput_rps=plans_s, latency_ms={"p50": p50}, batch_rows={"mean": batch},
                **extra)


def floor(step_ms: dict, flops=1e9):
    rows = {b: int(b) / (ms / 1000) for b, ms in step_ms.items()}
    return {"step_ms": step_ms, "flops_per_row": flops, "plans_per_s": {b: r / 10 for b, r in rows.items()},
            "gflops_per_s": {b: flops * r / 1e9 for b, r in rows.items()}, "runtime_note": None}


def results():
    fl = floor({"1": 10.0, "32": 160.0})  # raw: 100 rows/s at batch 1, 200 at 32
    return {"models": {"flow-48": {"kind": "flow", "grid_size": 48}},
            "load": [run("on", 1, 10.0, 100.0), run("on", 32, 18.0, 900.0, 32.0), run("off", 32, 10.0, 3000.0)],
            "floor": {"flow-48": fl}, "floors": {"onnxruntime": {"flow-48": fl}}, "matmul_gflops": 220.0,
            "runtime_p50": [dict(run("on", 1, 10.0, 100.0), runtime="onnxruntime"),
                            dict(run("on", 1, 5.0, 200.0), runtime="torchscript")],
            "preset": dict(run("on", 1, 40.0, 20.0), options={"model": "flow-48-1step", "samples": 16,
                                                                "early_stop": True}, grid_size=48, drawn_mean=1.5),
            "preset_flops_per_call": 1.5e9}


def test_batching_gain_is_set_beside_the_raw_gain():
    g = sb.batching_gain(results(), "flow-48", 32)
    assert g["batch"] == 32 and g["served"] == pytest.approx(1.8) and g["raw"] == pytest.approx(2.0)
    assert g["ratio"] == pytest.approx(0.9)


def test_machine_targets():
    args = SimpleNamespace(runtimes=["onnxruntime", "torchscript"], clients=[1, 32], steps=10,
                           preset="model=flow-48-1step samples=16 early_stop=true")
    targets = sb.machine_targets(results(), args)

    def target(prefix):
        return next(t for t in targets if t["target"].startswith(prefix))

    assert target("single-client p50")["value"] == "100 / 200 ms = 0.50x"
    assert target("raw batched")["value"] == "200.0 / 220.0 GFLOP/s at batch 32 = 91%"
    assert target("served batching gain")["value"] == "1.80x / 2.00x at batch 32 = 0.90"
    assert target("verified preset: compute")["value"] == "2.25 / 10.00 GFLOP = 0.23x"
    assert target("verified preset: single-client")["value"] == "20 / 100 ms = 0.20x"
    assert {t["verdict"] for t in targets} == {"met"}
