"""bench.op_profile: node kinds, FLOPs by kind, the warm-up cut and the shares,
on hand-made events and on a real ONNX Runtime profile of a tiny net."""
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from bench import op_profile as op


class Tiny(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(4, 8, 3, padding=1)
        self.lin = torch.nn.Linear(1, 8)
        self.out = torch.nn.Conv2d(8, 1, 1)

    def forward(self, x_t, t, cond):
        h = self.conv(torch.cat([x_t, cond], 1)) + self.lin(t[:, None])[:, :, None, None]
        return self.out(torch.relu(h))


def test_kinds_of_nodes():
    assert [op.kind_of(k) for k in ("Conv", "FusedConv", "MatMul", "Gemm", "ReorderInput", "Add", "Softmax")] == \
        ["conv", "conv", "matmul", "matmul", "layout", "other", "other"]


def test_flops_by_kind_match_the_counter():
    net, n = Tiny(), 6
    with FlopCounterMode(display=False) as fc:
        net(torch.zeros(1, 1, n, n), torch.ones(1), torch.zeros(1, 3, n, n))
    kinds = op.flop_kinds(fc.get_flop_counts()["Global"])
    assert kinds["conv"] == 2 * n * n * 8 * 4 * 9 + 2 * n * n * 1 * 8
    assert kinds["matmul"] == 2 * 8 * 1
    assert sum(kinds.values()) == fc.get_total_flops()


def _ev(name, ts, dur, op_name=None, cat="Node"):
    e = {"cat": cat, "name": name, "ts": ts, "dur": dur}
    if op_name:
        e["args"] = {"op_name": op_name}
    return e


def test_warmup_runs_are_cut_and_shares_add_up():
    events = [_ev("model_run", 0, 100, cat="Session"), _ev("c_kernel_time", 10, 90, "Conv"),
              _ev("model_run", 200, 100, cat="Session"),
              _ev("c_kernel_time", 210, 60, "Conv"), _ev("m_kernel_time", 270, 10, "MatMul"),
              _ev("a_kernel_time", 280, 20, "Add"), _ev("a_fence_before", 280, 5, "Add")]
    kept = op.after_warmup(events, 1)
    assert [e["ts"] for e in kept] == [200, 210, 270, 280, 280]
    times = op.node_times(kept, calls=1)
    assert times["us_per_call"] == {"conv": 60.0, "matmul": 10.0, "layout": 0.0, "other": 20.0}
    s = op.summarise(times, {"conv": 6_000_000, "matmul": 100_000, "other": 0}, batch=2, matmul_gflops=500.0)
    assert s["time_share"]["conv"] == pytest.approx(60 / 90)
    assert s["gflops_per_s"]["conv"] == pytest.approx(12_000_000 / 60e3)  # FLOPs / ns
    assert s["rate_share"]["all"] == pytest.approx(12_200_000 / 90e3 / 500)
    assert s["gemm_rate_share"] == pytest.approx(12_200_000 / 70e3 / 500)
    assert op.after_warmup(events, 5) == []


def test_a_real_profile_of_a_tiny_net():
    pytest.importorskip("onnxruntime")
    from genplanner.runtimes import export_onnx

    n = 8
    onnx = export_onnx(Tiny().eval(), n)
    feeds = {"x_t": torch.randn(2, 1, n, n).numpy(), "t": torch.rand(2).numpy(),
             "cond": torch.zeros(2, 3, n, n).numpy()}
    events, wall_ms = op.profile_session(onnx, 1, feeds, calls=4, warmup=2)
    assert wall_ms > 0
    assert sum(e.get("name") == "model_run" for e in events) == 4
    times = op.node_times(events, 4)
    assert times["us_per_call"]["conv"] > 0
    table = op.markdown({"threads": 1, "matmul_gflops": 10.0, "models": {"tiny": {"rows": [
        op.summarise(times, {"conv": 1000, "matmul": 16, "other": 0}, 2, 10.0)]}}})
    assert "| tiny | 2 |" in table and "the costliest op types" in table


def test_a_marked_section_is_replaced_and_nothing_else(tmp_path):
    from bench.common import replace_section

    doc = tmp_path / "b.md"
    doc.write_text(f"head\n{op.BEGIN}\nold\n{op.END}\ntail\n")
    assert replace_section(doc, op.BEGIN, op.END, "new table")
    assert doc.read_text() == f"head\n{op.BEGIN}\nnew table\n{op.END}\ntail\n"
    doc.write_text("no markers\n")
    assert not replace_section(doc, op.BEGIN, op.END, "x") and doc.read_text() == "no markers\n"
    assert not replace_section(tmp_path / "missing.md", op.BEGIN, op.END, "x")


def test_a_section_is_printed_saved_and_refused_without_its_markers(tmp_path, capsys, monkeypatch):
    from bench import common

    out = tmp_path / "r.json"
    assert common.emit_section("the table", {"a": 1}, out, False, op.BEGIN, op.END, "op-profile")
    assert capsys.readouterr().out == "the table\n" and out.read_text() == '{\n "a": 1\n}'
    monkeypatch.setattr(common, "ROOT", tmp_path)  # a tree whose docs/benchmarks.md lacks the section
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "benchmarks.md").write_text("no markers\n")
    assert not common.emit_section("t", {}, None, True, op.BEGIN, op.END, "op-profile")
    assert "no op-profile section" in capsys.readouterr().err
