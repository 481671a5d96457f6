"""Fixtures shared by the training tests: the tiny dataset of ``tiny_run``."""
from __future__ import annotations

import pytest

from training.data import ensure_dataset
from tiny_run import TINY_DATA


@pytest.fixture(scope="session")
def tiny_data_dir(tmp_path_factory):
    """A data folder holding the TINY_DATA splits (generated once per test session)."""
    d = tmp_path_factory.mktemp("tiny_data")
    ensure_dataset(TINY_DATA, d, workers=1)
    return d


@pytest.fixture(scope="session")
def tiny_train_split(tiny_data_dir):
    """TINY_DATA's train split (arrays keyed walls, start, goal, path, length)."""
    return ensure_dataset(TINY_DATA, tiny_data_dir, workers=1)["train"]
