"""The square grid (canvas) an H x W maze runs on: one rule for the service and the evals.

A maze is padded with walls in the top-left corner of a square canvas:
``model`` pads it to the net's own grid, ``fit`` to its longer side rounded up
to the net's down-sampling factor (the U-Nets are fully convolutional, so a
smaller canvas costs less).  A maze larger than the net's grid runs at its own
size rounded up in either mode, on a net whose factor is known.
"""
from __future__ import annotations

MODES = ("model", "fit")


def multiple_of(card: dict) -> int:
    """The factor a net's grid sides must be multiples of: 2^(levels - 1) of its
    U-Net (``config.model.channel_mults``); the model's own grid where the card
    does not say (an ensemble, or a card without its config), so it runs there only."""
    grid = int(card["grid_size"])
    mults = ((card.get("config") or {}).get("model") or {}).get("channel_mults")
    if not mults or card.get("ensemble"):
        return grid
    return 2 ** (len(mults) - 1)


def round_up(side: int, multiple: int) -> int:
    return -(-side // multiple) * multiple


def canvas_side(grid: int, multiple: int, height: int, width: int, mode: str) -> int:
    """Side of the square canvas of an H x W maze on a net of grid ``grid`` and factor ``multiple``."""
    if mode not in MODES:
        raise ValueError(f"canvas mode must be one of {MODES}, got {mode!r}")
    side = max(height, width)
    if side > grid:
        return round_up(side, multiple)
    return grid if mode == "model" else min(grid, round_up(side, multiple))
