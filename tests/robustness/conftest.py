"""Fixtures of the robustness tests.

They reuse the helpers of the neighbouring suites instead of copying them:
``tests/service/svc_helpers.py`` (tiny never-trained TorchScript U-Nets, oracle
models, the gate) and ``tests/core/maze_oracles.py`` (brute-force BFS), and the
hostile-input cases of ``bench/hostile_inputs.py``, so the CI test and the
benchmark table send the same bytes.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
for p in (HERE.parent / "service", HERE.parent / "core", HERE.parent.parent):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import torch  # noqa: E402
from svc_helpers import CnnOracle, FlowOracle, tiny_unet, write_model  # noqa: E402


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory) -> Path:
    """flow and diff at 8 and 16, cnn at 8: random tiny nets (answers are noise, shapes are real)."""
    root = tmp_path_factory.mktemp("robust_store")
    for kind, seed in (("flow", 1), ("diff", 2), ("cnn", 3)):
        scripted = torch.jit.script(tiny_unet(kind, seed))
        write_model(root, f"{kind}-8", kind, 8, scripted)
        if kind != "cnn":
            write_model(root, f"{kind}-16", kind, 16, scripted)
    return root


@pytest.fixture(scope="session")
def exact_store(tmp_path_factory) -> Path:
    """Oracle models with a known answer: P = every free cell, so a plan is
    valid exactly when the maze is solvable."""
    root = tmp_path_factory.mktemp("robust_oracle_store")
    write_model(root, "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    write_model(root, "flow-16", "flow", 16, torch.jit.script(FlowOracle()))
    write_model(root, "cnn-8", "cnn", 8, torch.jit.script(CnnOracle()))
    return root
