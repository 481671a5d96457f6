"""``python -m training guide`` (training.guide): attach a guide to an exported
planner; the eval, the service registry and failure_buckets then sample it guided."""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil

import pytest
import torch

from genplanner.guidance import Guided
from tiny_run import tiny_run
from training.__main__ import main
from training.evaluate import load_model
from training.export import export, refresh_latency
from training.guide import attach, remove
from training.train import train


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """(store with flow-8 and diff-8, a folder with an older flow-8 and diff-8, data dir)."""
    root = tmp_path_factory.mktemp("guide")
    data = root / "data"
    for kind in ("flow", "diff"):
        for steps, where in ((2, "old"), (6, "store")):
            train(tiny_run(kind, steps=steps), root / f"run-{kind}-{steps}", data, progress=False)
            export(root / f"run-{kind}-{steps}" / "last.pt", root / where, data, eval_mazes=4)
    return root / "store", root / "old", data


@pytest.fixture
def store(stores, tmp_path):
    src, old, data = stores
    dst = tmp_path / "store"
    shutil.copytree(src, dst)
    return dst, old, data


def test_attach_copies_the_guide_and_measures_the_guided_planner(store):
    store, old, data = store
    before = json.loads((store / "flow-8.json").read_text())
    rc = main(["guide", "flow-8", "--guide", str(old / "flow-8.pt"), "--weight", "2.5", "--store", str(store),
               "--data-dir", str(data), "--eval-mazes", "4", "--source", "test"])
    assert rc == 0
    card = json.loads((store / "flow-8.json").read_text())
    entry = card["guidance"]
    guide = store / "guides" / "flow-8.pt"
    assert entry["guide"] == "guides/flow-8.pt" and entry["weight"] == 2.5 and entry["guide_source"] == "test"
    assert entry["guide_sha256"] == hashlib.sha256(guide.read_bytes()).hexdigest()
    assert entry["guide_steps"] == 2 and entry["eval"]["n"] == 4 and entry["network_calls_per_step"] == 2
    assert {"batch_1", "batch_64"} <= set(entry["latency_ms_per_call"])
    # the planner itself is untouched
    assert {k: v for k, v in card.items() if k != "guidance"} == before
    assert json.loads(guide.with_suffix(".json").read_text())["training"]["steps"] == 2

    module, loaded_card = load_model(store, "flow-8")
    assert isinstance(module, Guided) and module.weight == 2.5 and "guidance" in loaded_card
    plain, plain_card = load_model(store, "flow-8", guidance=False)
    assert not isinstance(plain, Guided) and "guidance" not in plain_card

    from service.registry import Registry
    reg = Registry.load(store)
    assert isinstance(reg.models["flow-8"].module, Guided)
    assert reg.models["flow-8"].public_card()["guidance"]["weight"] == 2.5
    assert not isinstance(reg.models["diff-8"].module, Guided) and "diff-8-unguided" not in reg.models
    plain = reg.models["flow-8-unguided"]
    assert plain.module is reg.models["flow-8"].module.good and "guidance" not in plain.public_card()
    assert reg.choose("flow", 8, 8).name == "flow-8"  # the guided planner is the default

    lines = refresh_latency(store)
    assert any(line.startswith("flow-8:") and "guided" in line for line in lines)
    others = {p.name: p.read_text() for p in store.glob("*.json") if p.stem != "diff-8"}
    only = refresh_latency(store, ["diff-8"])  # one card re-measured, the rest left as they are
    assert len(only) == 1 and only[0].startswith("diff-8:")
    assert {p.name: p.read_text() for p in store.glob("*.json") if p.stem != "diff-8"} == others
    with pytest.raises(FileNotFoundError, match="flow-99"):
        refresh_latency(store, ["flow-99"])

    assert remove(store, "flow-8") and not guide.exists()
    assert "guidance" not in json.loads((store / "flow-8.json").read_text())
    assert not remove(store, "flow-8")


def test_a_guide_of_another_kind_or_a_weight_below_one_is_refused(store):
    store, old, data = store
    with pytest.raises(ValueError, match="kind"):
        attach(store, "flow-8", old / "diff-8.pt", 2.0, data, eval_mazes=4)
    with pytest.raises(ValueError, match="weight"):
        attach(store, "flow-8", old / "flow-8.pt", 0.5, data, eval_mazes=4)
    with pytest.raises(ValueError, match="must both exist"):
        attach(store, "flow-16", old / "flow-8.pt", 2.0, data, eval_mazes=4)
    # a self-conditioned guide would lack its x̂_0 input beside a plain planner
    sc = store.parent / "sc" / "flow-8.pt"
    sc.parent.mkdir()
    shutil.copyfile(old / "flow-8.pt", sc)
    card = json.loads((old / "flow-8.json").read_text())
    card["config"]["model"]["self_cond"] = True
    sc.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="self-conditioned"):
        attach(store, "flow-8", sc, 2.0, data, eval_mazes=4)
    assert not (store / "guides").exists()


def test_eval_labels_guided_rows_and_no_guidance_writes_its_own_file(store, tmp_path):
    store, old, data = store
    attach(store, "diff-8", old / "diff-8.pt", 2.0, data, eval_mazes=4)
    from training.evaluate import run_eval
    out = tmp_path / "results"
    common = dict(store=store, out=out, tables=["2"], limit=4, sizes=[8], figures=False, seed=0,
                  density=(0.3, 0.3), data_dir=data)
    torch.manual_seed(0)
    guided = run_eval(argparse.Namespace(**common, no_guidance=False))
    plain = run_eval(argparse.Namespace(**common, no_guidance=True))
    md = (out / "tables_2_size8.md").read_text()
    assert "autoguided, w = 2, guide: 2-step net" in md and guided["guidance"] is True
    md_plain = (out / "tables_2_size8_unguided.md").read_text()
    assert "autoguided" not in md_plain and plain["guidance"] is False
    # the flow row has no guide, so both runs sample it the same way
    assert guided["tables"]["2"]["flow-8"]["validity"] == plain["tables"]["2"]["flow-8"]["validity"]


def test_an_interval_is_written_to_the_card_and_followed(store):
    store, old, data = store
    rc = main(["guide", "diff-8", "--guide", str(old / "diff-8.pt"), "--weight", "2", "--interval", "0", "0.5",
               "--store", str(store), "--data-dir", str(data), "--eval-mazes", "4"])
    assert rc == 0
    card = json.loads((store / "diff-8.json").read_text())
    assert card["guidance"]["interval"] == [0.0, 0.5]
    module, _ = load_model(store, "diff-8")
    assert isinstance(module, Guided) and (module.lo, module.hi) == (0.0, 0.5)
    from training.evaluate import guidance_note
    assert "2 network calls per step with t in [0, 0.5], 1 elsewhere" in guidance_note(card)
    # a full-range guide says so too, and a reversed interval is refused before anything is written
    main(["guide", "flow-8", "--guide", str(old / "flow-8.pt"), "--store", str(store), "--data-dir", str(data),
          "--eval-mazes", "4"])
    assert json.loads((store / "flow-8.json").read_text())["guidance"]["interval"] == [0.0, 1.0]
    with pytest.raises(SystemExit):
        main(["guide", "diff-8", "--guide", str(old / "diff-8.pt"), "--interval", "0.9", "0.1",
              "--store", str(store), "--data-dir", str(data), "--eval-mazes", "4"])
    assert json.loads((store / "diff-8.json").read_text())["guidance"]["interval"] == [0.0, 0.5]


def test_min_steps_is_written_measured_at_and_labelled(store):
    store, old, data = store
    main(["guide", "diff-8", "--guide", str(old / "diff-8.pt"), "--min-steps", "20", "--store", str(store),
          "--data-dir", str(data), "--eval-mazes", "4"])
    card = json.loads((store / "diff-8.json").read_text())
    entry = card["guidance"]
    assert entry["min_steps"] == 20 and entry["eval"]["steps"] == 20  # measured on a run it guides
    module, _ = load_model(store, "diff-8")
    assert module.min_steps == 20 and module.for_steps(10) is module.good
    from training.evaluate import guidance_note
    assert guidance_note(card, 10) == ""  # a 10-step row is the plain net, and is not marked
    assert "runs of 20+ steps only" in guidance_note(card, 50)
    with pytest.raises(ValueError, match="max_steps"):
        attach(store, "diff-8", old / "diff-8.pt", 2.0, data, eval_mazes=4, min_steps=card["max_steps"] + 1)
    with pytest.raises(ValueError, match="min-steps"):
        attach(store, "diff-8", old / "diff-8.pt", 2.0, data, eval_mazes=4, min_steps=0)
