"""Fixtures of the service tests: a tiny model store built here (never trained).

``store``: TorchScript U-Nets small enough for one CPU thread
(base 8 channels, one down-sampling), flow and diff at 8 and 16, cnn at 8, and
an ablation model flow-8-walls.  The U-Net is fully convolutional, so one
scripted net serves both grid sizes; only the card differs.

``oracle_store``: scripted modules whose exact answer is known: the flow oracle
is the velocity of the straight path to x_0 = +1 on free cells, -1 on walls,
so Euler lands on x_0 exactly and P is every free cell; the cnn oracle outputs
those logits directly.  With them a plan's validity and length are known.
"""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
from svc_helpers import CnnOracle, FlowOracle, tiny_unet, write_model


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture(scope="session")
def store(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("model_store")
    for kind, seed in (("flow", 1), ("diff", 2), ("cnn", 3)):
        scripted = torch.jit.script(tiny_unet(kind, seed))
        write_model(root, f"{kind}-8", kind, 8, scripted)
        if kind != "cnn":
            write_model(root, f"{kind}-16", kind, 16, scripted)
    write_model(root, "flow-8-walls", "flow", 8, torch.jit.script(tiny_unet("flow", 4, "walls")), "walls")
    return root


@pytest.fixture(scope="session")
def oracle_store(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("oracle_store")
    write_model(root, "flow-8", "flow", 8, torch.jit.script(FlowOracle()))
    write_model(root, "flow-16", "flow", 16, torch.jit.script(FlowOracle()))
    write_model(root, "cnn-8", "cnn", 8, torch.jit.script(CnnOracle()))
    return root
