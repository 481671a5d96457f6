"""The 8 symmetries of the square grid, and best-of-K candidates drawn in them.

A maze turned or mirrored is another maze with the same routes, turned or
mirrored.  Training shows the nets random symmetries (``train --augment``),
but a net is not exactly equivariant: it may choose a route in one orientation
of a maze and fail in another.  So the verifier (:mod:`genplanner.verifier`)
samples candidate i of K on symmetry ``i mod 8`` of the maze, each from its own
noise, and maps every candidate back before it is scored.  Candidate 0 is the
maze as given, so a single sample is unchanged.

Measured (2026-12-18, commit 82311b4, ``flow-48``, 10 steps, validation seeds 13 and 14, 2,000
mazes; best-of-8 on the 74 mazes whose single sample failed, the same 8 noises
for both): 10 mazes had no valid candidate of 8 in one orientation, 4 with one
candidate per symmetry.

Every function acts on the last two axes (rows, columns) of a torch tensor.
"""
from __future__ import annotations

import operator

import torch

ORDER = 8  # rotations by 0, 90, 180, 270 degrees, then each of them mirrored


def _check(x: torch.Tensor, k) -> int:
    """k as an int, after checking it and the grid."""
    try:
        k_int = operator.index(k)
    except TypeError:
        k_int = None
    if isinstance(k, bool) or k_int is None or not 0 <= k_int < ORDER:
        raise ValueError(f"symmetry index must be an integer in 0..{ORDER - 1}, got {k!r}")
    k = k_int
    if x.dim() < 2:
        raise ValueError(f"need at least 2 dimensions (rows, columns), got shape {tuple(x.shape)}")
    if k % 2 and x.shape[-1] != x.shape[-2]:
        raise ValueError(f"a quarter turn needs a square grid, got {x.shape[-2]}x{x.shape[-1]}")
    return k


def dihedral(x: torch.Tensor, k: int) -> torch.Tensor:
    """Symmetry k of the grid: a turn by k % 4 quarter turns (counter-clockwise),
    then, for k >= 4, a mirror of the columns."""
    k = _check(x, k)
    x = torch.rot90(x, k % 4, dims=(-2, -1))
    return x.flip(-1) if k >= 4 else x


def undo(x: torch.Tensor, k: int) -> torch.Tensor:
    """The inverse of :func:`dihedral`: ``undo(dihedral(x, k), k) == x``."""
    k = _check(x, k)
    if k >= 4:
        x = x.flip(-1)
    return torch.rot90(x, -(k % 4), dims=(-2, -1))


def candidate_symmetry(i: int) -> int:
    """The symmetry of best-of-K candidate i (0-based): i mod 8."""
    return i % ORDER


def candidate_symmetries(samples) -> list[int]:
    """The symmetry of each of ``samples`` best-of-K candidates: i mod 8."""
    try:
        n = operator.index(samples)
    except TypeError:
        n = None
    if isinstance(samples, bool) or n is None or n < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    return [candidate_symmetry(i) for i in range(n)]


def to_candidates(cond: torch.Tensor, samples: int) -> torch.Tensor:
    """(K, C, H, W) inputs of K candidates from one maze's (C, H, W) or
    (1, C, H, W) condition: candidate i sees symmetry i mod 8 of it."""
    if cond.dim() == 3:
        cond = cond[None]
    if cond.dim() != 4 or cond.shape[0] != 1:
        raise ValueError(f"cond must be (C, H, W) or (1, C, H, W), got {tuple(cond.shape)}")
    return torch.cat([dihedral(cond, k) for k in candidate_symmetries(samples)])


def from_candidates(x: torch.Tensor) -> torch.Tensor:
    """Candidate outputs (K, ..., H, W), each in the symmetry
    :func:`to_candidates` gave it, mapped back onto the maze as given.  Row j
    must be candidate j (all K of them, in order); for one candidate alone use
    ``undo(x_i, candidate_symmetry(i))``."""
    if x.dim() < 3 or x.shape[0] < 1:
        raise ValueError(f"need (K, ..., H, W) candidates with K >= 1, got shape {tuple(x.shape)}")
    ks = candidate_symmetries(int(x.shape[0]))
    return torch.stack([undo(xi, k) for xi, k in zip(x.unbind(0), ks)])
