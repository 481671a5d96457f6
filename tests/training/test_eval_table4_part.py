"""``eval --tables 4 --kinds K --steps N``: a part of Table 4 in its own file
(e.g. the 50-step DiffPlanner row on the whole eval split), the rest untouched."""
from __future__ import annotations

import argparse
import json
from dataclasses import replace

import pytest

from tiny_run import tiny_run
from training import evaluate
from training.__main__ import main
from training.data import generate_split
from training.export import export
from training.train import train


def _tiny_store(root, kind: str):
    """A store holding one tiny net of this kind as KIND-48 (the nets are fully convolutional)."""
    train(tiny_run(kind, steps=2), root / "run", root / "data", progress=False)
    export(root / "run" / "last.pt", root / "store", root / "data", name=f"{kind}-48", eval_mazes=2)
    return root / "store"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A tiny DDPM net stored as diff-48."""
    return _tiny_store(tmp_path_factory.mktemp("t4"), "diff")


@pytest.fixture
def small_48(monkeypatch):
    """Three 48x48 eval mazes instead of the Table 1 split."""
    def fake(cfg, data_dir, workers=None):
        return {"eval": generate_split(replace(cfg, n_train=0, n_eval=3, min_length=1), "eval", workers=1)}
    monkeypatch.setattr(evaluate, "ensure_dataset", fake)


def _args(store, out, **kw):
    base = dict(store=store, out=out, tables=["4"], limit=None, sizes=[48], figures=False, seed=0,
                density=(0.3, 0.3), data_dir=out / "data", no_guidance=False, kinds=None, steps=None)
    base.update(kw)
    return argparse.Namespace(**base)


def test_only_the_chosen_rows_are_sampled_into_their_own_file(store, small_48, tmp_path):
    res = evaluate.run_eval(_args(store, tmp_path, kinds=["diff"], steps=[50, 1]))
    assert set(res["tables"]["4"]) == {"diff-50", "diff-1"}
    assert res["tables"]["4"]["diff-50"]["n"] == 3 and res["tables"]["4"]["diff-50"]["steps"] == 50
    md = (tmp_path / "tables_4_size48_diff_steps50-1.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("| diff")]
    assert [line.split("|")[2].strip() for line in rows] == ["50", "1"]
    assert json.loads((tmp_path / "tables_4_size48_diff_steps50-1.json").read_text())["tables"]["4"].keys() == \
        {"diff-50", "diff-1"}
    assert not (tmp_path / "tables_4_size48.md").exists()  # the full table's file is not overwritten


def test_the_whole_table_keeps_its_name_and_every_row(store, small_48, tmp_path):
    res = evaluate.run_eval(_args(store, tmp_path, limit=1))
    assert set(res["tables"]["4"]) == {f"{k}-{s}" for k in ("flow", "diff") for s in (50, 30, 20, 10, 5, 1)}
    assert res["tables"]["4"]["flow-10"] is None  # no flow-48 in this store: an empty row, not an error
    assert (tmp_path / "tables_4_size48.md").exists()


def test_kinds_and_steps_outside_table_4_are_refused(store, tmp_path):
    with pytest.raises(ValueError, match="step counts"):
        evaluate.run_eval(_args(store, tmp_path, steps=[7]))
    with pytest.raises(ValueError, match="kinds"):
        evaluate.run_eval(_args(store, tmp_path, kinds=["cnn"]))
    for bad in (["--steps", "7"], ["--kinds", "cnn"]):
        with pytest.raises(SystemExit):
            main(["eval", "--tables", "4", "--store", str(store), "--out", str(tmp_path), *bad])
    assert not list(tmp_path.glob("tables_*"))


def test_a_one_step_student_gets_its_own_1_step_row(tmp_path, small_48):
    root = tmp_path
    train(tiny_run("flow", steps=2, onestep_fraction=1.0), root / "run", root / "data", progress=False)
    export(root / "run" / "last.pt", root / "store", root / "data", name="flow-48-1step", eval_mazes=2)
    res = evaluate.run_eval(_args(root / "store", tmp_path, kinds=["flow"], steps=[10, 1]))
    assert res["tables"]["4"]["flow-1step-1"]["n"] == 3 and res["tables"]["4"]["flow-1step-1"]["steps"] == 1
    assert res["tables"]["4"]["flow-10"] is None  # no flow-48 here: the student is not used for it
    md = (tmp_path / "tables_4_size48_flow_steps10-1.md").read_text()
    assert "one-step student `flow-48-1step`" in md and "one-step, self-consistent targets" in md
    res = evaluate.run_eval(_args(root / "store", tmp_path, kinds=["flow"], steps=[10]))
    assert "flow-1step-1" not in res["tables"]["4"]  # only where the 1-step row is asked for


@pytest.fixture(scope="module")
def flow_store(tmp_path_factory):
    """A tiny flow net stored as flow-48, for the generalisation report."""
    return _tiny_store(tmp_path_factory.mktemp("gen"), "flow")


def test_the_generalisation_report_has_a_row_per_distribution_of_the_limit(flow_store, small_48, tmp_path):
    from training.generalisation import SPLITS

    res = evaluate.run_eval(_args(flow_store, tmp_path, tables=["generalisation"], limit=2))
    rows = res["tables"]["generalisation"]
    assert list(rows) == list(SPLITS) and all(r["n"] == 2 for r in rows.values())
    md = (tmp_path / "tables_generalisation_size48.md").read_text()
    assert "| DFS corridor mazes |" in md and "| random, density 0.4 |" in md
