"""Output-space ensembles (genplanner.nn.ensemble, training.ensemble): the mean
of several exported nets, exported as one TorchScript model that every reader
samples like a single net."""
from __future__ import annotations

import json
import shutil

import pytest
import torch

from genplanner import exported
from genplanner.guidance import load_planner
from genplanner.nn.ensemble import Ensemble
from genplanner.samplers import sample
from tiny_run import tiny_run
from training.__main__ import main
from training.ensemble import build
from training.export import export
from training.train import load_parent, train


@pytest.fixture(scope="module")
def members(tmp_path_factory):
    """Two exported flow nets: a parent and a child trained on from it, plus an
    unrelated self-conditioned net and a CNN, each in its own store."""
    root = tmp_path_factory.mktemp("ens")
    data_dir = root / "data"
    train(tiny_run("flow", steps=3), root / "a", data_dir, progress=False)
    train(tiny_run("flow", steps=2, seed=5), root / "b", data_dir, init=root / "a" / "last.pt", progress=False)
    run_sc = tiny_run("flow", steps=2)
    from dataclasses import replace
    run_sc = replace(run_sc, model=replace(run_sc.model, self_cond=True))
    train(run_sc, root / "sc", data_dir, progress=False)
    train(tiny_run("cnn", steps=2), root / "cnn", data_dir, progress=False)
    out = {}
    for name in ("a", "b", "sc", "cnn"):
        out[name] = export(root / name / "last.pt", root / f"store_{name}", data_dir, name=f"m-{name}", eval_mazes=4)
    return root, data_dir, out


def test_mean_of_members_and_scripted_file_matches(members, tmp_path):
    root, data_dir, m = members
    path = build([m["a"], m["b"]], tmp_path, "flow-8-ens", data_dir, eval_mazes=4, storage="float32")
    ens = exported.load(path)
    a, b = exported.load(m["a"]), exported.load(m["b"])
    g = torch.Generator().manual_seed(0)
    x, t, c = torch.randn(3, 1, 8, 8, generator=g), torch.rand(3, generator=g), (torch.rand(3, 3, 8, 8, generator=g) > 0.5).float()
    with torch.inference_mode():
        want = (a(x, t, c) + b(x, t, c)) / 2
        assert torch.allclose(ens(x, t, c), want, atol=1e-6)
        assert not torch.allclose(a(x, t, c), b(x, t, c))  # the members differ, so the mean is a new net
    card = json.loads(path.with_suffix(".json").read_text())
    ca, cb = (json.loads(p.with_suffix(".json").read_text()) for p in (m["a"], m["b"]))
    assert card["ensemble"]["calls_per_step"] == 2
    assert [e["sha256"] for e in card["ensemble"]["members"]] == [ca["sha256"], cb["sha256"]]
    assert card["parameters"] == ca["parameters"] + cb["parameters"]
    assert card["kind"] == "flow" and card["grid_size"] == 8 and card["eval"]["n"] == 4
    # b trained on from a: a's compute is paid for once
    sa, sb = (torch.load(root / r / "last.pt", weights_only=True)["cpu_seconds"] for r in ("a", "b"))
    assert sb > sa > 0
    row = card["training"]["history"][-1]
    assert row["ensemble_of"] == [str(m["a"]), str(m["b"])]
    assert row["cpu_seconds"] == pytest.approx(sb, abs=0.2)  # not sa + sb
    assert card["training"]["history"][:-1] == ca["training"]["history"]  # a's rows are b's first rows


def test_sampled_through_load_planner_like_a_net(members, tmp_path):
    root, data_dir, m = members
    path = build([m["a"], m["b"]], tmp_path, "flow-8-ens", data_dir, eval_mazes=2)
    model, card = load_planner(path)
    cond = torch.zeros(2, 3, 8, 8)
    cond[:, 1, 0, 0] = cond[:, 2, 7, 7] = 1
    x, _ = sample("flow", model, cond, 3, torch.Generator().manual_seed(1))
    assert x.shape == (2, 1, 8, 8) and torch.isfinite(x).all()


def test_self_conditioned_members_keep_the_input(members, tmp_path):
    root, data_dir, m = members
    sc2 = tmp_path / "sc2"
    sc2.mkdir()
    for suffix in (".pt", ".json"):  # a second copy of the same net: still a valid (if pointless) pair
        shutil.copy(m["sc"].with_suffix(suffix), sc2 / f"m-sc{suffix}")
    path = build([m["sc"], sc2 / "m-sc.pt"], tmp_path / "store", "flow-8-sc", data_dir, eval_mazes=2)
    ens = exported.load(path)
    assert ens.self_cond is True
    single = exported.load(m["sc"])
    x, t, c = torch.randn(2, 1, 8, 8), torch.rand(2), torch.rand(2, 4, 8, 8)
    with torch.inference_mode():
        assert torch.allclose(ens(x, t, c), single(x, t, c), atol=1e-3)  # float16 storage of both


def test_refusals(members, tmp_path):
    root, data_dir, m = members
    with pytest.raises(ValueError, match="at least two"):
        build([m["a"]], tmp_path, "x", data_dir)
    with pytest.raises(ValueError, match="distinct"):
        build([m["a"], m["a"]], tmp_path, "x", data_dir)
    with pytest.raises(ValueError, match="kind"):
        build([m["a"], m["cnn"]], tmp_path, "x", data_dir)
    with pytest.raises(ValueError, match="self_cond"):
        build([m["a"], m["sc"]], tmp_path, "x", data_dir)
    with pytest.raises(ValueError, match="not an exported model"):
        build([m["a"], root / "b" / "last.pt"], tmp_path, "x", data_dir)
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(m["b"].with_suffix(".json"), bad / "m-b.json")
    shutil.copy(m["a"], bad / "m-b.pt")  # the file does not match its card
    with pytest.raises(ValueError, match="sha256"):
        build([m["a"], bad / "m-b.pt"], tmp_path, "x", data_dir)
    ens = build([m["a"], m["b"]], tmp_path / "s", "flow-8-ens", data_dir, eval_mazes=2)
    with pytest.raises(ValueError, match="ensemble itself"):
        build([ens, m["a"]], tmp_path, "x", data_dir)
    with pytest.raises(ValueError, match="ensemble of 2 nets"):  # not a parent to train on from
        load_parent(ens)
    with pytest.raises(ValueError, match="at least two members"):
        Ensemble([torch.nn.Identity()])
    assert not list(tmp_path.glob("x.*"))  # nothing written by a refused build


def test_cli(members, tmp_path, capsys):
    root, data_dir, m = members
    assert main(["ensemble", str(m["a"]), str(m["b"]), "--name", "flow-8-ens", "--store", str(tmp_path),
                 "--data-dir", str(data_dir), "--eval-mazes", "2", "--threads", "1"]) == 0
    assert "mean of 2 nets" in capsys.readouterr().out
    card = json.loads((tmp_path / "flow-8-ens.json").read_text())
    assert [e["source"] for e in card["ensemble"]["members"]] == [str(m["a"]), str(m["b"])]
    assert main(["ensemble", str(m["a"]), str(m["b"]), "--name", "flow-8-ens", "--store", str(tmp_path),
                 "--data-dir", str(data_dir), "--eval-mazes", "2", "--labels", "git X:a.pt", "run b"]) == 0
    card = json.loads((tmp_path / "flow-8-ens.json").read_text())
    assert [e["source"] for e in card["ensemble"]["members"]] == ["git X:a.pt", "run b"]
    assert card["training"]["history"][-1]["ensemble_of"] == ["git X:a.pt", "run b"]
    with pytest.raises(SystemExit):  # one label per source
        main(["ensemble", str(m["a"]), str(m["b"]), "--name", "y", "--store", str(tmp_path),
              "--data-dir", str(data_dir), "--labels", "only one"])
    assert (tmp_path / "flow-8-ens.pt").exists() and (tmp_path / "flow-8-ens.json").exists()
    with pytest.raises(SystemExit):
        main(["ensemble", str(m["a"]), str(m["cnn"]), "--name", "x", "--store", str(tmp_path),
              "--data-dir", str(data_dir)])


def test_guided_ensemble_is_labelled_with_its_calls(members, tmp_path):
    from training.evaluate import guidance_note, load_model
    from training.guide import attach
    root, data_dir, m = members
    build([m["a"], m["b"]], tmp_path, "flow-8", data_dir, eval_mazes=2)
    assert guidance_note(json.loads((tmp_path / "flow-8.json").read_text()), 10) == \
        " (ensemble: mean output of 2 nets, 2 network calls per planner call)"
    attach(tmp_path, "flow-8", m["a"], 2.0, data_dir, eval_mazes=2)
    model, card = load_model(tmp_path, "flow-8")
    note = guidance_note(card, 10)
    assert note.startswith(" (ensemble: mean output of 2 nets") and "3 network calls per step" in note
    x, t, c = torch.randn(2, 1, 8, 8), torch.full((2,), 0.5), torch.rand(2, 3, 8, 8)
    ens, guide = exported.load(tmp_path / "flow-8.pt"), exported.load(m["a"])
    with torch.inference_mode():  # guide + 2 (mean - guide)
        assert torch.allclose(model(x, t, c), torch.lerp(guide(x, t, c), ens(x, t, c), 2.0), atol=1e-5)
    assert card["guidance"]["network_calls_per_step"] == 3


def test_table_note_names_each_member_where_they_differ():
    from training.evaluate import train_data_note
    from training.data import table1_config
    from dataclasses import asdict
    data = asdict(table1_config(8, seed=0))  # Table 1's own data: no note of its own
    a = {"data": data, "train": {"augment": True}}
    b = {"data": data, "train": {}}
    assert train_data_note({"config": a, "ensemble": {"members": [{"config": a}, {"config": b}]}}) == \
        " (member 1: dihedral augmentation; member 2: Table 1 data)"
    assert train_data_note({"config": a, "ensemble": {"members": [{"config": a}, {"config": a}]}}) == \
        " (dihedral augmentation)"
    assert train_data_note({"config": b, "ensemble": {"members": [{"config": b}, {"config": b}]}}) == ""


def test_curves_draw_each_members_curve(members, tmp_path):
    from training.curves import curve_rows, render
    root, data_dir, m = members
    build([m["a"], m["b"]], tmp_path, "flow-8", data_dir, eval_mazes=2)
    card = json.loads((tmp_path / "flow-8.json").read_text())
    text = render(tmp_path)
    assert "an ensemble of 2 nets" in text and f"Member 1 (`{m['a']}`)" in text and f"Member 2 (`{m['b']}`)" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| step")]
    want = sum(len(curve_rows(e)) for e in card["ensemble"]["members"])
    assert want > 0 and len(rows) == want
