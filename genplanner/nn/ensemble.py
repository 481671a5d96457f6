"""An output-space ensemble: the mean output of K nets of one kind and input.

For a FlowPlanner the mean is the mean velocity, so an Euler step of the
ensemble is the mean of the members' steps from the same x_t; the trajectory
is one trajectory, steered at every step by all the members (not K samples
voted on afterwards).  For a DiffPlanner it is the mean noise estimate, for a
CNN the mean logits.  Nets trained apart (other seeds, other curricula) make
their mistakes on different mazes, and the mean keeps what they agree on.

It is a module with the one signature every sampler calls,
``model(x_t, t, cond) -> (B, 1, H, W)``, and it is exported as one TorchScript
file (``training/ensemble.py``), so the samplers, the guidance, the service
and the eval take it like any single net.  One call costs K member calls; the
card says so (``ensemble.calls_per_step``).

Unlike a weight soup (``training/soup.py``), the members need not share a
basin of the loss, only the input: the same self-conditioning (a
self-conditioned ensemble hands every member the ensemble's previous x̂_0) and
the same output meaning.
"""
from __future__ import annotations

import torch
from torch import nn


class Ensemble(nn.Module):
    """The mean of the members' outputs, computed in float32."""

    def __init__(self, members: list[nn.Module]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least two members, got {len(members)}")
        flags = {bool(getattr(m, "self_cond", False)) for m in members}
        if len(flags) > 1:
            raise ValueError("ensemble members must all take the x̂_0 input (self_cond) or all not take it")
        self.members = nn.ModuleList(members)
        self.self_cond = flags.pop()
        self.n_members = len(members)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        total = torch.zeros(x.shape[0], 1, x.shape[2], x.shape[3], dtype=torch.float32, device=x.device)
        for member in self.members:
            total = total + member(x, t, cond).float()
        return total / self.n_members
