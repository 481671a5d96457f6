"""``python -m training shift`` (training.shift): a FlowPlanner's card names an
Euler time shift; the eval, the service registry and failure_buckets then
sample it on the shifted schedule."""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from genplanner.samplers import time_shift
from service.registry import Registry
from tiny_run import tiny_run
from training.__main__ import main
from training.evaluate import guidance_note, load_model
from training.export import export
from training.train import train

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("shift")
    data = root / "data"
    for kind in ("flow", "diff"):
        train(tiny_run(kind, steps=3), root / f"run-{kind}", data, progress=False)
        export(root / f"run-{kind}" / "last.pt", root / "store", data, eval_mazes=4)
    return root / "store", data


@pytest.fixture
def store(built, tmp_path):
    src, data = built
    shutil.copytree(src, tmp_path / "store")
    return tmp_path / "store", data


def test_shift_writes_the_card_and_every_reader_samples_with_it(store):
    store, data = store
    before = json.loads((store / "flow-8.json").read_text())
    assert main(["shift", "flow-8", "--time-shift", "1.5", "--store", str(store), "--data-dir", str(data),
                 "--eval-mazes", "4", "--source", "test"]) == 0
    card = json.loads((store / "flow-8.json").read_text())
    assert card["time_shift"] == 1.5
    ev = card["time_shift_eval"]
    assert ev["n"] == 4 and ev["steps"] == card["default_steps"] and ev["source"] == "test" and not ev["guided"]
    assert {k: v for k, v in card.items() if k not in ("time_shift", "time_shift_eval")} == before
    module, loaded = load_model(store, "flow-8")
    assert time_shift(module) == 1.5 and "time shift s = 1.5" in guidance_note(loaded, 10)
    assert time_shift(Registry.load(store).models["flow-8"].module) == 1.5
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import failure_buckets
        fb_module, _ = failure_buckets.load(str(store / "flow-8.pt"), store)
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    assert time_shift(fb_module) == 1.5

    assert main(["shift", "flow-8", "--remove", "--store", str(store)]) == 0
    assert json.loads((store / "flow-8.json").read_text()) == before
    assert time_shift(load_model(store, "flow-8")[0]) == 1.0


@pytest.mark.parametrize("args,match", [
    (["diff-8", "--time-shift", "2"], "flow models only"),
    (["flow-8", "--time-shift", "0"], "time_shift"),
    (["flow-8", "--time-shift", "nan"], "time_shift"),
    (["flow-8"], "--time-shift S is required"),
    (["flow-99", "--time-shift", "2"], "must both exist"),
])
def test_bad_requests_are_refused(store, args, match, capsys):
    store, data = store
    with pytest.raises(SystemExit):
        main(["shift", *args, "--store", str(store), "--data-dir", str(data)])
    assert match in capsys.readouterr().err


def test_a_guided_shifted_card_serves_both_names_on_the_shifted_times(store, tmp_path):
    """NAME (guided) and NAME-unguided (its own net) both carry the card's shift."""
    store, data = store
    old = tmp_path / "old"
    shutil.copytree(store, old)
    assert main(["guide", "flow-8", "--guide", str(old / "flow-8.pt"), "--store", str(store),
                 "--data-dir", str(data), "--eval-mazes", "2"]) == 0
    assert main(["shift", "flow-8", "--time-shift", "2", "--store", str(store), "--data-dir", str(data),
                 "--eval-mazes", "2"]) == 0
    assert json.loads((store / "flow-8.json").read_text())["time_shift_eval"]["guided"]
    models = Registry.load(store).models
    assert time_shift(models["flow-8"].module) == 2.0
    assert time_shift(models["flow-8-unguided"].module) == 2.0
    assert "time_shift_eval" in models["flow-8"].card and "time_shift_eval" not in models["flow-8-unguided"].card
    # a guide attached after the shift drops the shift's (unguided) score; its own eval is shifted
    assert main(["shift", "flow-8", "--remove", "--store", str(store)]) == 0
    assert main(["guide", "flow-8", "--remove", "--store", str(store)]) == 0
    assert main(["shift", "flow-8", "--time-shift", "2", "--store", str(store), "--data-dir", str(data),
                 "--eval-mazes", "2"]) == 0
    assert main(["guide", "flow-8", "--guide", str(old / "flow-8.pt"), "--store", str(store),
                 "--data-dir", str(data), "--eval-mazes", "2"]) == 0
    card = json.loads((store / "flow-8.json").read_text())
    assert card["time_shift"] == 2.0 and "time_shift_eval" not in card and card["guidance"]["eval"]["n"] == 2


@pytest.mark.parametrize("value", [-1, 0, "1.5", 1e9])
def test_the_registry_refuses_a_card_with_a_bad_shift(store, value):
    store, _ = store
    card = json.loads((store / "flow-8.json").read_text())
    card["time_shift"] = value
    (store / "flow-8.json").write_text(json.dumps(card))
    with pytest.raises(RuntimeError, match="time_shift"):
        Registry.load(store)


def test_the_registry_refuses_a_shift_on_a_diffplanner(store):
    store, _ = store
    card = json.loads((store / "diff-8.json").read_text())
    card["time_shift"] = 1.5
    (store / "diff-8.json").write_text(json.dumps(card))
    with pytest.raises(RuntimeError, match="flow models only"):
        Registry.load(store)
