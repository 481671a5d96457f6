"""The figure of plans per family (training.family_figure) on the free-cells
oracle of test_family_eval: every free cell +1, so open fields are valid with
branches, and a maze whose free cells are just the route is single-path."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from training import family_figure as FF
from training.family_data import family_eval_split
from training.family_eval import EVAL_SEED

from test_family_eval import store  # noqa: F401  (the oracle store fixture)


def test_the_figure_marks_each_plan_as_it_scored(store, tmp_path):  # noqa: F811
    root, _ = store
    out = tmp_path / "plans.png"
    assert FF.main(["--store", str(root), "--models", "oracle-16", "--families", "open", "dfs",
                    "--size", "11", "--n", "2", "--out", str(out)]) == 0
    fig = np.asarray(Image.open(out).convert("RGB"))
    tile_w, tile_h = 11 * FF.CELL_PX, 11 * FF.CELL_PX + FF.BAR_PX
    assert fig.shape[1] == FF.LABEL_PX + 2 * (tile_w + FF.PAD) + FF.PAD  # A* route + one model
    assert fig.shape[0] == 16 + 4 * (tile_h + FF.PAD) + FF.PAD  # 2 families x 2 mazes
    _, verdicts = FF.family_figure(root, ["oracle-16"], ["open", "dfs"], 11, 2)
    assert verdicts["oracle-16"]["open"] == ["branched", "branched"]
    dfs = family_eval_split("dfs", 11, 11, 2, EVAL_SEED)
    expect = ["single" if (1 - w).sum() == l + 1 else "branched" for w, l in zip(dfs["walls"], dfs["length"])]
    assert verdicts["oracle-16"]["dfs"] == expect
    # the bar under the oracle's first open-field plan has the 'branched' colour
    x, y = FF.LABEL_PX + FF.PAD + tile_w + FF.PAD + 2, 16 + FF.PAD + tile_h - 2
    assert tuple(fig[y, x]) == FF.VERDICT["branched"]


def test_refuses_no_mazes():
    with pytest.raises(SystemExit):
        FF.main(["--n", "0"])


def test_the_figure_keeps_its_command_and_verdicts_beside_it(store, tmp_path):  # noqa: F811
    import json
    root, _ = store
    out = tmp_path / "plans.png"
    FF.main(["--store", str(root), "--models", "oracle-16", "--families", "open", "--size", "9", "--n", "1",
             "--out", str(out)])
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["command"] == (f"python -m training.family_figure --store {root} --models oracle-16 "
                               f"--families open --size 9 --n 1 --out {out}")
    assert side["verdicts"] == {"oracle-16": {"open": ["branched"]}}
