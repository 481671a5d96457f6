"""Flow-matching probability path (paper eq. 2, 4).

Convention: data x_0 at t = 0, noise x_1 ~ N(0, I) at t = 1.
    x_t = (1 - t) x_0 + t x_1                      (eq. 2)
    dx_t/dt = x_1 - x_0   (the velocity target)    (eq. 4)
    x̂_0 = x_t - t v(x_t, c, t)                     (eq. 7)
"""
from __future__ import annotations

import torch


def _bcast(t: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    return t.to(x.dtype).reshape(-1, *([1] * (x.dim() - 1)))


def interpolate(x0: torch.Tensor, x1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """x_t for a (B,) vector of times t (eq. 2)."""
    tb = _bcast(t, x0)
    return (1 - tb) * x0 + tb * x1


def velocity_target(x0: torch.Tensor, x1: torch.Tensor) -> torch.Tensor:
    """The regression target x_1 - x_0 (eq. 4)."""
    return x1 - x0


def x0_estimate(x_t: torch.Tensor, v: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """x̂_0 = x_t - t v (eq. 7)."""
    return x_t - _bcast(t, x_t) * v
