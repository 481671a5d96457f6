"""genplanner.canvas: the square grid a maze runs on, the one rule of the service and the evals."""
from __future__ import annotations

import pytest

from genplanner.canvas import canvas_side, multiple_of

UNET48 = {"grid_size": 48, "config": {"model": {"channel_mults": [1, 2, 4, 8]}}}


def test_the_factor_is_the_unets_downsampling_or_the_grid_where_the_card_does_not_say():
    assert multiple_of(UNET48) == 8
    assert multiple_of({"grid_size": 16, "config": {"model": {"channel_mults": [1, 2, 4]}}}) == 4
    assert multiple_of({"grid_size": 32}) == 32
    assert multiple_of({**UNET48, "ensemble": {"members": []}}) == 48


@pytest.mark.parametrize("h, w, mode, side", [
    (5, 44, "model", 48), (5, 44, "fit", 48),  # the longer side rounds up past 40 to 48
    (15, 15, "fit", 16), (8, 3, "fit", 8), (1, 1, "fit", 8), (15, 15, "model", 48),
    (96, 96, "model", 96), (100, 7, "fit", 104), (49, 2, "model", 56),  # larger than the net: its own size
])
def test_canvas_side(h, w, mode, side):
    assert canvas_side(48, 8, h, w, mode) == side


def test_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="canvas mode"):
        canvas_side(48, 8, 4, 4, "auto")
