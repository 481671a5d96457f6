"""bench.common.subset_store: the servers' store holds the chosen models and the guides their cards name."""
from __future__ import annotations

import json
import shutil

from bench.common import subset_store


def test_a_guided_model_brings_its_guide(tmp_path):
    store = tmp_path / "store"
    (store / "guides").mkdir(parents=True)
    for name in ("flow-32", "flow-8", "diff-8"):
        (store / f"{name}.pt").write_bytes(b"pt")
        card = {"name": name}
        if name == "flow-32":
            card["guidance"] = {"guide": "guides/flow-32.pt", "weight": 2.0}
        (store / f"{name}.json").write_text(json.dumps(card))
    (store / "guides" / "flow-32.pt").write_bytes(b"guide")
    (store / "guides" / "flow-32.json").write_text("{}")
    out = subset_store(store, ["flow-32", "flow-8"])
    try:
        assert sorted(p.name for p in out.iterdir()) == ["flow-32.json", "flow-32.pt", "flow-8.json", "flow-8.pt",
                                                         "guides"]
        assert (out / "guides" / "flow-32.pt").read_bytes() == b"guide"
        assert (out / "guides" / "flow-32.json").is_symlink()
    finally:
        shutil.rmtree(out)
    assert (store / "guides" / "flow-32.pt").exists()  # removing the subset leaves the store alone
