"""Runtimes: the exported TorchScript net, or the same net converted for a faster CPU engine.

TorchScript (:mod:`genplanner.exported`) is the export contract and the
reference.  A *runtime* is what runs a loaded planner's network calls:

- ``torchscript``: the module as loaded;
- ``onnxruntime``: each TorchScript net inside the planner exported to ONNX
  (``torch.onnx.export``, the TorchScript exporter, opset 17, batch, height and
  width dynamic) and run by an ONNX Runtime ``InferenceSession`` on the CPU
  (all graph optimisations, ``threads`` intra-op threads, no inter-op
  parallelism).  Measured on a 2-core AVX2 EPYC (docs/benchmarks.md): 1.3-1.9x
  the TorchScript rate at batch 1-32, as fast as eager PyTorch at 64.

The planner is converted whole: a :class:`~genplanner.guidance.Guided` planner
keeps its blend (weight, interval, ``min_steps``) in Python and gets both nets
converted; an ensemble is one TorchScript module and one ONNX graph; the x̂_0
input of a self-conditioned net is the fourth channel of ``cond`` either way.
What the samplers read from a module, ``self_cond``, is copied onto the
converted one.

Every conversion is checked where it is made: on probe inputs at the card's
grid (and half of it, where the TorchScript net runs there) the converted
output must match the TorchScript output within ``ATOL + RTOL * max|ref|``.
A net that fails to convert or to match is served by TorchScript, and the
loader says so (:class:`Converted` ``.runtime`` / ``.fallback``).

Converting flow-48 takes several seconds, so the ONNX file is cached under
``cache_dir`` by the sha256 of the TorchScript file and the versions of torch,
ONNX Runtime and this converter (``python -m genplanner.runtimes STORE`` fills
the cache ahead of time, as the Docker build does).  ONNX Runtime's fp32
kernels are used: this CPU has no AMX (:func:`cpu_features` tells), where
bf16 matmuls would be emulated and slower.
"""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from . import selfcond
from .guidance import Guided

log = logging.getLogger("genplanner.runtimes")

RUNTIMES = ("onnxruntime", "torchscript")
DEFAULT_RUNTIME = "onnxruntime"
CONVERTER_VERSION = 2  # bump when the export settings change: the cache key holds it
OPSET = 17
ATOL, RTOL = 1e-4, 1e-4  # the committed store's nets differ by at most 0.02 of this bound (2026-12-23)
INPUTS = ("x_t", "t", "cond")
CACHE_DIR = ".runtime-cache"  # under the model store, unless the service names another folder


def check_runtime(name) -> str:
    """name if it is a runtime this module serves, else ValueError naming the choices."""
    if name not in RUNTIMES:
        raise ValueError(f"runtime must be one of {list(RUNTIMES)}, got {name!r}")
    return name


def cpu_features() -> dict:
    """What the CPU offers for fp32 / bf16 matmuls (Linux /proc/cpuinfo flags)."""
    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    return {"avx2": "avx2" in flags, "avx512": "avx512f" in flags, "amx_bf16": "amx_bf16" in flags}


class OnnxNet(torch.nn.Module):
    """One network as an ONNX Runtime session, with the signature of every
    sampler's model: ``(x_t (B,1,H,W), t (B,), cond (B,C,H,W)) -> (B,1,H,W)``,
    float32 on the CPU.  Inputs the graph does not read (the CNN's x_t and t)
    are not fed."""

    def __init__(self, session, self_cond: bool):
        super().__init__()
        self.session = session
        self.self_cond = self_cond
        self.inputs = [i.name for i in session.get_inputs()]

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        given = {"x_t": x_t, "t": t, "cond": cond}
        feed = {k: np.ascontiguousarray(given[k].detach().numpy(), dtype=np.float32) for k in self.inputs}
        return torch.from_numpy(self.session.run(None, feed)[0])


@dataclass
class Converted:
    """A planner after conversion: ``module`` runs on ``runtime``; ``fallback``
    says why a requested runtime was not used (None when it was)."""

    module: object
    runtime: str
    fallback: str | None = None
    max_abs_diff: float | None = None  # the conversion check's worst output difference


def cache_key(pt_path: Path, source: str = "twin") -> str:
    """The converted file's name: the TorchScript file's sha256, what was exported
    (``source``: its eager twin or the TorchScript module) and every version the
    export depends on, so a changed net or toolchain never reads a stale file."""
    import onnxruntime

    sha = hashlib.sha256(Path(pt_path).read_bytes()).hexdigest()
    tag = f"{sha}-{source}-torch{torch.__version__}-ort{onnxruntime.__version__}-c{CONVERTER_VERSION}-op{OPSET}"
    return hashlib.sha256(tag.encode()).hexdigest()[:32] + ".onnx"


def eager_twin(net, card: dict | None):
    """The eager net a TorchScript file was scripted from, rebuilt from its card
    (a :class:`~genplanner.nn.unet.UNet`, or an
    :class:`~genplanner.nn.ensemble.Ensemble` of them) with the file's weights;
    None where the card does not describe it.  Exported by tracing, its graph
    holds none of the scripted code's control flow: the scripted
    ``F.group_norm`` alone puts an ONNX ``Loop`` (a size check) before every
    GroupNorm, which cost flow-16 a quarter of its batch-1 time."""
    from .nn.ensemble import Ensemble
    from .nn.unet import UNet, UNetConfig

    try:
        members = (card.get("ensemble") or {}).get("members")
        if members:
            twin = Ensemble([UNet(UNetConfig.from_dict(m["config"]["model"])) for m in members])
        else:
            twin = UNet(UNetConfig.from_dict(card["config"]["model"]))
        # cond_keep is a non-persistent buffer of the eager net, rebuilt from the config
        twin.load_state_dict({k: v for k, v in net.state_dict().items() if not k.endswith("cond_keep")})
    except (AttributeError, KeyError, TypeError, ValueError, RuntimeError):
        return None
    return twin.eval()


def export_onnx(net: torch.nn.Module, grid: int) -> bytes:
    """The ONNX graph of one TorchScript (or eager) net, batch / H / W dynamic."""
    c = selfcond.COND + (1 if selfcond.wants(net) else 0)
    probe = (torch.randn(2, 1, grid, grid), torch.rand(2), torch.zeros(2, c, grid, grid))
    dims = {0: "batch", 2: "height", 3: "width"}
    buf = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter is deprecated upstream; it reads our format
        torch.onnx.export(net, probe, buf, input_names=list(INPUTS), output_names=["out"], opset_version=OPSET,
                          dynamic_axes={"x_t": dims, "t": {0: "batch"}, "cond": dims, "out": dims}, dynamo=False)
    return buf.getvalue()


_pool_threads: int | None = None  # the size of the process's global ONNX Runtime thread pool (0: none)


def session(onnx: bytes | str, threads: int):
    """An ONNX Runtime CPU session on ``threads`` threads, sequential graph.

    Every session of the process shares one global thread pool, of the first
    session's ``threads`` (ONNX Runtime makes it once per process; a later
    session asking for another count gets the pool as it is, with a warning).  With a pool per session, the two nets of a guided planner each
    kept their own threads spinning after a call, while the other net ran:
    measured on diff-48 at batch 1 (2 threads, one process per setting, 2026-12-24),
    33-42 ms per guided step with a pool per session, 18-19 ms with the shared
    pool; one net alone (flow-48) ran as fast either way (12-15 ms)."""
    global _pool_threads
    import onnxruntime as ort
    from onnxruntime.capi import _pybind_state

    if _pool_threads is None:
        try:
            _pybind_state.set_global_thread_pool_sizes(threads, 1)
            _pool_threads = threads
        except Exception:  # noqa: BLE001 - the process made its environment already: a pool per session
            _pool_threads = 0
    so = ort.SessionOptions()
    if _pool_threads:
        so.use_per_session_threads = False
        if threads != _pool_threads:
            log.warning("ONNX Runtime's thread pool has %d threads, not the %d asked for", _pool_threads, threads)
    else:
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3  # errors only: unused-initializer notes are not news
    return ort.InferenceSession(onnx, so, providers=["CPUExecutionProvider"])


def _onnx_bytes(net, pt_path: Path | None, grid: int, cache_dir: Path | None, source: str) -> bytes:
    path = None if cache_dir is None or pt_path is None else Path(cache_dir) / cache_key(pt_path, source)
    if path is not None and path.exists():
        return path.read_bytes()
    data = export_onnx(net, grid)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(data)
            tmp.replace(path)  # atomic: a concurrent reader sees the whole file or none
        except OSError as e:
            log.warning("could not cache %s (%s); converting again at every start", path, e)
    return data


def probe_inputs(net, grid: int, batch: int, seed: int = 0):
    """(x_t, t, cond) like a sampler's: noise, t in [0.05, 1], binary masks (and x̂_0 in [-1, 1])."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, 1, grid, grid, generator=g)
    t = 0.05 + 0.95 * torch.rand(batch, generator=g)
    cond = (torch.rand(batch, selfcond.COND, grid, grid, generator=g) > 0.7).float()
    if selfcond.wants(net):
        cond = selfcond.condition(cond, torch.rand(batch, 1, grid, grid, generator=g) * 2 - 1)
    return x, t, cond


def max_difference(reference, candidate, grid: int) -> float:
    """The worst ``|candidate - reference| / (ATOL + RTOL max|ref|)`` over probe
    batches at ``grid`` and ``grid / 2`` (where the reference runs there);
    <= 1 passes."""
    worst = 0.0
    with torch.inference_mode():
        for batch, side in ((3, grid), (1, grid // 2)):
            inputs = probe_inputs(reference, side, batch)
            try:
                ref = reference(*inputs).float()
            except Exception:  # noqa: BLE001 - a net that only runs at its own grid
                if side == grid:
                    raise
                continue
            out = candidate(*inputs).float()
            if out.shape != ref.shape:
                return float("inf")
            bound = ATOL + RTOL * float(ref.abs().max())
            worst = max(worst, float((out - ref).abs().max()) / bound)
    return worst


def convert_net(net, runtime: str, grid: int, threads: int, pt_path: Path | None = None,
                cache_dir: Path | None = None, card: dict | None = None) -> Converted:
    """One network (no guide) on ``runtime``, checked against itself as given:
    the export of its eager twin (:func:`eager_twin`, where its card describes
    one), else of the TorchScript module itself, else TorchScript."""
    if check_runtime(runtime) == "torchscript":
        return Converted(net, "torchscript")
    twin = eager_twin(net, card) if card else None
    why = []
    for source, exportable in (("twin", twin), ("script", net)):
        if exportable is None:
            continue
        try:
            onnx_net = OnnxNet(session(_onnx_bytes(exportable, pt_path, grid, cache_dir, source), threads),
                               selfcond.wants(net))
            worst = max_difference(net, onnx_net, grid)
        except Exception as e:  # noqa: BLE001 - reported; the next source, or TorchScript, serves instead
            why.append(f"{runtime} conversion ({source}) failed: {type(e).__name__}: {e}"[:300])
            continue
        if worst <= 1.0:
            return Converted(onnx_net, runtime, None, worst)
        why.append(f"{runtime} output ({source}) differs from TorchScript by {worst:.2f}x the tolerance "
                   f"({ATOL:g} + {RTOL:g} max|ref|)")
    return Converted(net, "torchscript", "; ".join(why))


def convert(module, runtime: str, grid: int, threads: int, pt_path: Path | None = None,
            guide_path: Path | None = None, cache_dir: Path | None = None, card: dict | None = None) -> Converted:
    """A loaded planner (``guidance.load_planner``: a net or a :class:`Guided`)
    on ``runtime``: every net in it converted (``card``: the planner's card,
    which describes its eager twin; the guide's is read beside ``guide_path``).
    A guided planner is converted only if both nets are; else it stays whole
    on TorchScript."""
    if check_runtime(runtime) == "torchscript":
        return Converted(module, "torchscript")
    if isinstance(module, Guided):
        good = convert_net(module.good, runtime, grid, threads, pt_path, cache_dir, card)
        guide_card = None
        if guide_path is not None and Path(guide_path).with_suffix(".json").exists():
            guide_card = json.loads(Path(guide_path).with_suffix(".json").read_text())
        guide = convert_net(module.guide, runtime, grid, threads, guide_path, cache_dir, guide_card)
        if good.fallback or guide.fallback:
            return Converted(module, "torchscript", "; ".join(f for f in (good.fallback, guide.fallback) if f))
        out = Guided(good.module, guide.module, module.weight, (module.lo, module.hi), module.min_steps).eval()
        return Converted(out, runtime, None, max(good.max_abs_diff, guide.max_abs_diff))
    return convert_net(module, runtime, grid, threads, pt_path, cache_dir, card)


def fill_cache(store: Path, cache_dir: Path, threads: int = 1) -> dict[str, Converted]:
    """Convert every model (and its guide) of a store into ``cache_dir``."""
    from .guidance import load_planner

    done = {}
    for pt in sorted(Path(store).glob("*.pt")):
        if not pt.with_suffix(".json").exists():
            continue
        module, card = load_planner(pt)
        guide = card.get("guidance")
        c = done[pt.stem] = convert(module, "onnxruntime", int(card["grid_size"]), threads, pt,
                                    pt.parent / guide["guide"] if guide else None, cache_dir, card)
        print(f"{pt.name}: {c.runtime}" + (f" ({c.fallback})" if c.fallback else
                                           f", worst difference {c.max_abs_diff:.3f} of the tolerance"), flush=True)
    return done


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Convert a model store for the onnxruntime runtime (fills the cache).")
    ap.add_argument("store", type=Path, nargs="?", default=Path("model_store"))
    ap.add_argument("--cache", type=Path, help=f"cache folder (default STORE/{CACHE_DIR}, as the service)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    done = fill_cache(args.store, args.cache or args.store / CACHE_DIR)
    return 0 if all(c.fallback is None for c in done.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
