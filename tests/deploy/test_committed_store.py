"""The committed model_store/ is what `python -m service` serves (README command 1):
every model loads with the pinned torch, matches its card's sha256, and its card
says what it is."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from genplanner import selfcond
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.samplers import sample
from service.registry import Registry

STORE = Path(__file__).resolve().parents[2] / "model_store"
NAMES = sorted(p.stem for p in STORE.glob("*.pt"))


@pytest.fixture(scope="module")
def registry() -> Registry:
    torch.set_num_threads(1)
    return Registry.load(STORE)  # raises on a sha256 mismatch or a bad card


def test_every_kind_and_size_is_committed(registry):
    for kind in ("flow", "diff", "cnn"):
        for size in (8, 16, 32, 48):
            assert f"{kind}-{size}" in registry.models, f"{kind}-{size} missing from model_store/"
    guided = [n for n in NAMES if json.loads((STORE / f"{n}.json").read_text()).get("guidance")]
    # every .pt has its card; a guided planner is also served without its guide
    assert sorted(registry.models) == sorted(NAMES + [f"{n}-unguided" for n in guided])


def test_the_model_a_kind_gets_is_unambiguous(registry):
    """At each kind and grid, one default model is the one `choose` takes: no two
    defaults tie on (grid, trained on the families)."""
    seen = {}
    for m in registry.models.values():
        if m.is_default:
            key = (m.kind, m.grid_size, m.general)
            assert key not in seen, f"{m.name} and {seen[key]} are both defaults of {key}"
            seen[key] = m.name
    # at 48 the soup keeps full 48x48 mazes (Table 1's), flow-48-all ("serves": "padded") the smaller ones
    assert registry.choose("flow", 48, 48).name == "flow-48-soup"
    assert {registry.choose("flow", *shape).name for shape in ((40, 48), (47, 47), (5, 44))} == {"flow-48-all"}
    assert registry.choose("flow", 4, 60).name == "flow-48-soup"  # larger than every grid: the largest default
    # the 64 net is served by name only (card "default": false): level with the soup at 64x64, measured
    assert registry.choose("flow-64-all", 64, 64).name == "flow-64-all" and not registry.models["flow-64-all"].is_default
    assert registry.choose("flow", 12, 16).name == "flow-16-all" and registry.choose("flow", 8, 8).name == "flow-8-soup"
    # at 32 the net of the families with Table 1's mazes plans every maze; the Table-1 ensemble by name
    assert {registry.choose("flow", *shape).name for shape in ((32, 32), (9, 30), (32, 17), (20, 20))} == {"flow-32-all"}
    assert registry.choose("flow-32", 32, 32).name == "flow-32" and not registry.models["flow-32"].general


@pytest.mark.parametrize("name", NAMES)
def test_card_matches_the_model(name, registry):
    m = registry.models[name]
    card = json.loads((STORE / f"{name}.json").read_text())
    kind, size = name.split("-")[:2]
    assert (m.kind, m.grid_size) == (kind, int(size))
    suffix = name.split("-", 2)[2] if name.count("-") == 2 else None
    if card.get("one_step"):  # a one-step student (training.onestep): KIND-SIZE-1step, one step only
        assert suffix == "1step" and card["conditioning"] == "all" and not m.is_default
        assert card["default_steps"] == card["max_steps"] == m.max_steps == 1 and card["eval"]["steps"] == 1
    elif suffix in ("mix", "all"):  # a planner of a mixture of the maze families (training.family_data)
        from training.family_data import MIX_TAG, TABLE1_MEMBER, mixture
        family = card["config"]["data"]["family"]
        assert family.split("+")[0] == MIX_TAG and card["conditioning"] == "all"
        # -mix: the families' mixture alone; -all: with a term of Table 1's mazes
        assert (TABLE1_MEMBER in mixture(family)) == (suffix == "all")
        assert m.general and m.is_default == (card.get("default", True) is not False)
    elif suffix == "soup":  # a weight soup of a Table-1 net and its fine-tune on the families (training.soup)
        members = card["training"]["soup"]
        families = {m["config"]["data"].get("family", "") for m in members}
        assert len(members) >= 2 and card["conditioning"] == "all"
        assert "" in families and len(families) == 2  # a Table-1 net and one of a mixture
        assert all(f.split("+")[0] == "mix" for f in families - {""})
        assert m.general and all(len(x["sha256"]) == 64 for x in members)
        assert "weight soup" in registry.models[name].public_card()["trained_on"]
    else:
        assert card["conditioning"] == (suffix or "all")
    assert (STORE / f"{name}.pt").stat().st_size < 50 * 2**20
    planner = m.module.good if card.get("guidance") else m.module
    assert card["parameters"] == sum(p.numel() for p in planner.parameters())
    if card.get("ensemble"):  # an output-space ensemble (training.ensemble): one member call per listed member
        members = card["ensemble"]["members"]
        assert planner.n_members == card["ensemble"]["calls_per_step"] == len(members) >= 2
        assert [sum(p.numel() for p in m.parameters()) for _, m in planner.members.named_children()] == [m["parameters"] for m in members]
    # a self-conditioned card is a net that takes x̂_0 (genplanner.selfcond), and only then
    assert selfcond.wants(planner) == bool(card["config"]["model"].get("self_cond", False))
    assert card["training"]["steps"] > 0 and card["eval"]["n"] > 0
    assert {"batch_1", "batch_64"} <= set(card["latency_ms_per_call"])


@pytest.mark.parametrize("name", [n for n in NAMES if json.loads((STORE / f"{n}.json").read_text()).get("guidance")])
def test_a_committed_guide_is_a_weaker_net_of_the_same_model(name, registry):
    """A guided planner's guide is in the store (the registry checked its sha256),
    small, of the same kind, size and conditioning, and less trained."""
    card = json.loads((STORE / f"{name}.json").read_text())
    entry = card["guidance"]
    guide_path = STORE / entry["guide"]
    guide_card = json.loads(guide_path.with_suffix(".json").read_text())
    assert guide_path.stat().st_size < 50 * 2**20
    assert all(guide_card[k] == card[k] for k in ("kind", "grid_size", "conditioning"))
    # less trained: CPU-hours count the whole lineage (steps restart at a --init)
    assert guide_card["training"]["cpu_hours"] < card["training"]["cpu_hours"]
    assert entry["weight"] >= 1 and entry["eval"]["n"] > 0
    assert guide_card["parameters"] == sum(p.numel() for p in registry.models[name].module.guide.parameters())
    plain = registry.models[f"{name}-unguided"]
    assert plain.module is registry.models[name].module.good and not plain.is_default


def test_the_committed_flow_8_plans_table1_mazes(registry, tmp_path):
    """A check of the weights, not a quality measurement: on the first 20 Table-1
    eval mazes, best-of-8 from the committed flow-8 finds a valid plan for most
    (it measured 89% over 300 mazes with the first committed model, ac7fa2b)."""
    from training.data import ensure_dataset, table1_config
    from training.predict import conditions

    ev = ensure_dataset(table1_config(8), tmp_path, workers=1)["eval"]
    m = registry.models["flow-8"]
    found = 0
    for i in range(20):
        maze = Maze.from_masks(ev["walls"][i], ev["start"][i], ev["goal"][i])
        cond = conditions(ev, slice(i, i + 1)).expand(8, -1, -1, -1)
        with torch.inference_mode():
            x, _ = sample("flow", m.module, cond, 10, torch.Generator().manual_seed(i))
        found += any(evaluate_plan(maze, o[0].numpy(), int(ev["length"][i])).validity for o in x)
    assert found >= 14, f"best-of-8 valid on only {found} of 20 mazes"
