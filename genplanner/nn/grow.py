"""Function-preserving depth growth of the U-Net (a "net2deeper" step).

A trained net with ``res_blocks = n`` is loaded into one with more blocks per
level. Each new block is appended at the end of its level, so every weight of
the old net keeps its name and place. A new block is made the identity:
  - a ResBlock adds ``conv2(...)`` to its input (its skip is the identity
    because input and output widths match), so a zero ``conv2`` makes it x -> x;
  - an Attention adds ``out(...)`` to its input, so a zero ``out`` does the same.
The grown net computes exactly what the old one did, and training goes on from
there with more capacity (the zeroed convs get gradients at once).

The same holds for one more input: weights of a net without self-conditioning
(``genplanner.selfcond``) load into one with it, the stem's new last input
channel (the previous x̂_0) starting at zero weight.
"""
from __future__ import annotations

import re

import torch
from torch import nn

from .unet import Attention, ResBlock, UNet

SELF_COND_STEM = "stem (x̂_0 input)"  # the entry load_grown reports for a gained x̂_0 input

# down.I.blocks.J.* / up.I.attn.J.* / mid.blocks.J.*: the block J of a level
_BLOCK = re.compile(r"^((?:down|up)\.\d+|mid)\.(blocks|attn)\.(\d+)\.")


def _new_block_prefixes(new_keys: set[str], old_keys: set[str]) -> set[str]:
    """The module prefixes ('down.0.blocks.1') that only the grown net has."""
    prefixes = set()
    for key in new_keys - old_keys:
        m = _BLOCK.match(key)
        if m is None:
            raise ValueError(f"cannot grow into this net: {key!r} is new and is not part of a level's block")
        prefixes.add(m.group(0)[:-1])
    return prefixes


def _gains_self_cond(model: UNet, weights: dict[str, torch.Tensor]) -> bool:
    """True when ``weights`` are of the same net without the x̂_0 input channel."""
    w, own = weights.get("stem.weight"), model.stem.weight
    return (model.cfg.self_cond and w is not None and w.dim() == 4
            and w.shape[1] + 1 == own.shape[1] and w.shape[0] == own.shape[0])


def load_grown(model: UNet, weights: dict[str, torch.Tensor]) -> list[str]:
    """Load ``weights`` (a state_dict of a U-Net with the same widths and fewer
    blocks per level, or the same net) into ``model``; every block the weights
    lack becomes an identity, and a gained x̂_0 input starts at zero weight.
    Returns the prefixes of the new blocks, then :data:`SELF_COND_STEM` if the
    input was gained ([] when the nets are the same). Raises ValueError when
    the weights do not fit."""
    own = model.state_dict()
    old_keys, new_keys = set(weights), set(own)
    extra = sorted(old_keys - new_keys)
    if extra:
        raise ValueError(f"the weights have {len(extra)} entries this net lacks (e.g. {extra[0]!r}); "
                         "only growing deeper is supported")
    weights = dict(weights)
    gained = _gains_self_cond(model, weights)
    if gained:
        w = weights["stem.weight"]
        weights["stem.weight"] = torch.cat([w, torch.zeros_like(w[:, :1])], dim=1)
    for k in old_keys:
        if weights[k].shape != own[k].shape:
            raise ValueError(f"shape of {k!r} differs: {tuple(weights[k].shape)} vs {tuple(own[k].shape)} "
                             "(only depth can grow, not width)")
    prefixes = _new_block_prefixes(new_keys, old_keys)
    modules = dict(model.named_modules())
    for p in prefixes:
        mod = modules[p]
        if isinstance(mod, ResBlock):
            if not isinstance(mod.skip, nn.Identity):
                raise ValueError(f"new block {p!r} changes the width, so it cannot start as the identity")
            zero = mod.conv2
        elif isinstance(mod, Attention):
            zero = mod.out
        else:
            raise ValueError(f"cannot grow {p!r}: a {type(mod).__name__} has no identity initialisation here")
        if any(q.startswith(p + ".") for q in old_keys):
            raise ValueError(f"block {p!r} is partly in the weights")
        with torch.no_grad():
            zero.weight.zero_()
            zero.bias.zero_()
    merged = {k: (weights[k] if k in weights else v) for k, v in model.state_dict().items()}
    model.load_state_dict(merged)
    return sorted(prefixes) + ([SELF_COND_STEM] if gained else [])
