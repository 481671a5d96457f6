"""Weight soups (training.soup): the mean of sibling nets, their compute counted
once, exported and trained on like any run checkpoint."""
from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch

from tiny_run import tiny_run
from training.__main__ import main
from training.export import export
from training.soup import _fingerprint, _members, soup, write_soup
from training.train import load_parent, train


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """A parent and two children fine-tuned from it with different seeds."""
    root = tmp_path_factory.mktemp("soup")
    data_dir = root / "data"
    train(tiny_run("flow", steps=3), root / "parent", data_dir, progress=False)
    parent = root / "parent" / "last.pt"
    kids = []
    for seed in (1, 2):
        train(tiny_run("flow", steps=2, seed=seed), root / f"kid{seed}", data_dir, init=parent, progress=False)
        kids.append(root / f"kid{seed}" / "last.pt")
    return root, data_dir, parent, kids


def _load(p):
    return torch.load(p, map_location="cpu", weights_only=True)


def test_soup_is_the_mean_and_counts_shared_compute_once(family):
    _, _, parent, kids = family
    sd = soup([parent, *kids])
    srcs = [_load(p) for p in (parent, *kids)]
    for k, v in sd["ema"].items():
        if v.is_floating_point():
            want = sum(s["ema"][k].double() for s in srcs) / 3
            assert torch.allclose(v.double(), want, atol=1e-6), k
    assert not torch.equal(srcs[1]["ema"]["stem.weight"], srcs[2]["ema"]["stem.weight"])  # the kids differ
    p, a, b = (s["cpu_seconds"] for s in srcs)
    assert a > p and b > p
    assert sd["cpu_seconds"] == pytest.approx(a + b - p, rel=1e-6)  # the parent is paid for once
    assert sd["history"][-1]["soup_of"] == [str(x) for x in (parent, *kids)]
    assert [m["source"] for m in sd["soup"]] == [str(x) for x in (parent, *kids)]
    assert "opt" not in sd


def test_members_are_recorded_as_data_and_a_repeated_source_weighs_more(family):
    import hashlib
    _, _, parent, kids = family
    sd = soup([kids[0], kids[0], kids[1]])
    a, b = _load(kids[0])["ema"]["stem.weight"].double(), _load(kids[1])["ema"]["stem.weight"].double()
    assert torch.allclose(sd["ema"]["stem.weight"].double(), (2 * a + b) / 3, atol=1e-6)
    m = sd["soup"][0]
    assert m["sha256"] == hashlib.sha256(kids[0].read_bytes()).hexdigest()
    assert m["config"]["data"] == _load(kids[0])["config"]["data"] and m["config"]["train"]["seed"] == 1
    assert sd["soup"][2]["config"]["train"]["seed"] == 2


def test_soup_exports_with_its_sources_on_the_card_and_trains_on(family, tmp_path):
    root, data_dir, parent, kids = family
    out = tmp_path / "soup" / "last.pt"
    assert main(["soup", str(kids[0]), str(kids[1]), "--out", str(out)]) == 0
    store = export(out, tmp_path / "store", data_dir, name="flow-8-soup", eval_mazes=4)
    card = json.loads(store.with_suffix(".json").read_text())
    assert [m["source"] for m in card["training"]["soup"]] == [str(k) for k in kids]
    a, b, p = (_load(x)["cpu_seconds"] for x in (*kids, parent))
    assert card["training"]["cpu_hours"] == pytest.approx((a + b - p) / 3600, abs=1e-3)
    # an exported soup is a source too, and a parent for more training
    again = soup([store, kids[0]])
    assert set(again["ema"]) == set(_load(out)["ema"])
    st = train(tiny_run("flow", steps=1, seed=3), tmp_path / "child", data_dir, init=out, progress=False)
    hist = _load(tmp_path / "child" / "last.pt")["history"]
    rows = [r for r in hist if "soup_of" in r or "init_from" in r]
    assert "soup_of" in rows[-2] and rows[-1]["init_from"] == str(out)
    assert st.cpu_seconds > card["training"]["cpu_hours"] * 3600  # the soup's compute carries on


def test_soup_refuses_other_architectures_and_single_sources(family, tmp_path):
    root, data_dir, parent, kids = family
    with pytest.raises(ValueError, match="at least two"):
        soup([kids[0]])
    other = tiny_run("flow", steps=1)
    other = replace(other, model=replace(other.model, base_channels=4))
    train(other, tmp_path / "other", data_dir, progress=False)
    with pytest.raises(ValueError, match="model config differs"):
        soup([kids[0], tmp_path / "other" / "last.pt"])
    junk = tmp_path / "junk.pt"
    torch.save({"x": 1}, junk)
    with pytest.raises(ValueError, match="neither a run checkpoint"):
        soup([kids[0], junk])
    with pytest.raises(SystemExit):  # the CLI turns it into a usage error
        main(["soup", str(kids[0]), str(junk), "--out", str(tmp_path / "s.pt")])
    assert write_soup([kids[0], kids[1]], tmp_path / "w" / "last.pt")["step"] >= 1


def test_a_member_of_another_source_is_not_paid_for_twice(family, tmp_path):
    """A soup of a soup, its members and a net trained on from it pays each run once."""
    root, data_dir, parent, kids = family
    first = tmp_path / "s1" / "last.pt"
    write_soup([parent, *kids], first)
    # 4 steps: no member of s1 (3 and 2 steps) can share grand's fingerprint (tiny runs' CPU counts collide at 0.1 s)
    train(tiny_run("flow", steps=4, seed=4), tmp_path / "grand", data_dir, init=first, progress=False)
    grand = tmp_path / "grand" / "last.pt"
    s1, g = (_load(x)["cpu_seconds"] for x in (first, grand))
    assert g > s1
    again = soup([first, kids[0], kids[1], grand])
    assert again["cpu_seconds"] == pytest.approx(g, rel=1e-6)  # the kids are inside s1, s1 inside grand's count
    assert soup([first, kids[1]])["cpu_seconds"] == pytest.approx(s1, rel=1e-6)
    # an exported soup's card names its members too (its CPU-hours are rounded, so compare the names)
    store = export(first, tmp_path / "store", data_dir, name="flow-8-s1", eval_mazes=4)
    assert _fingerprint(_load(kids[0])["step"], _load(kids[0])["cpu_seconds"]) in _members(load_parent(store))
    assert _fingerprint(_load(grand)["step"], _load(grand)["cpu_seconds"]) not in _members(load_parent(store))
    # the members are named in the soup's history row, for soups made later
    assert again["history"][-1]["members"][1] == {"step": _load(kids[0])["step"],
                                                  "cpu_seconds": round(_load(kids[0])["cpu_seconds"], 1)}
    # siblings that share no member are still each paid for
    a, b, p = (_load(x)["cpu_seconds"] for x in (*kids, parent))
    assert soup([kids[0], kids[1]])["cpu_seconds"] == pytest.approx(a + b - p, abs=0.1)  # rows are rounded to 0.1 s


def test_a_lineage_shared_by_some_sources_only_is_paid_once(family, tmp_path):
    """parent -> kid1, kid2; kid1 -> two grandkids: a soup of kid2 and both
    grandkids pays for parent and kid1 once each."""
    root, data_dir, parent, kids = family
    grand = []
    for seed in (5, 6):
        train(tiny_run("flow", steps=2, seed=seed), tmp_path / f"g{seed}", data_dir, init=kids[0], progress=False)
        grand.append(tmp_path / f"g{seed}" / "last.pt")
    p, k1, k2, g1, g2 = (_load(x)["cpu_seconds"] for x in (parent, *kids, *grand))
    want = p + (k1 - p) + (k2 - p) + (g1 - k1) + (g2 - k1)
    assert soup([kids[1], *grand])["cpu_seconds"] == pytest.approx(want, abs=0.1)  # rows are rounded to 0.1 s
    assert soup([kids[0], *grand])["cpu_seconds"] == pytest.approx(g1 + g2 - k1, rel=1e-6)  # kid1 is their ancestor


def test_a_run_trained_on_from_a_soup_is_paid_even_if_its_fingerprint_matches_a_member(family, tmp_path):
    """A soup's member list cannot contain a run trained on from that soup, so
    a fingerprint that happens to match (same step, same CPU count to 0.1 s)
    does not make the soup swallow that run's cost."""
    root, data_dir, parent, kids = family
    first = tmp_path / "s1" / "last.pt"
    write_soup([parent, *kids], first)
    train(tiny_run("flow", steps=2, seed=7), tmp_path / "grand", data_dir, init=first, progress=False)
    grand = tmp_path / "grand" / "last.pt"
    g = _load(grand)
    s1 = torch.load(first, map_location="cpu", weights_only=False)
    s1["soup"] = s1["soup"] + [{"source": "elsewhere", "step": g["step"], "cpu_seconds": round(g["cpu_seconds"], 1)}]
    torch.save(s1, first)  # s1 now names a member with grand's fingerprint; its history is untouched
    assert _fingerprint(g["step"], g["cpu_seconds"]) in _members(load_parent(first))
    assert soup([first, grand])["cpu_seconds"] == pytest.approx(g["cpu_seconds"], rel=1e-6)
    assert soup([grand, first])["cpu_seconds"] == pytest.approx(g["cpu_seconds"], rel=1e-6)
