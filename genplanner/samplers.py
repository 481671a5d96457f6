"""Samplers (paper §4.3): plain functions of (model, condition, steps, generator).

Every sampler is a pair of pure functions:
  schedule(steps) -> (steps + 1,) float tensor of times, first = noise end
  step(model, x, cond, t, t_next) -> (x_next, x̂_0), with t, t_next of shape (B,)
Because t is per row, one model call can advance rows that are at different
steps of different requests (the service's step-level batching relies on it).

- euler (FlowPlanner): t from 1 to 0 in uniform steps, x <- x + (t_next - t) v  (eq. 6);
- heun (FlowPlanner, second order): the same times; each step's Euler move is
  corrected by the velocity at its end, x <- x + (t_next - t) (v + v') / 2,
  except the last step (t_next = 0), which stays Euler (as in Karras et al.'s
  EDM sampler): S steps cost 2 S - 1 network calls (:func:`calls_per_run`).
  A flow card's ``sampler`` field ("euler" or "heun") picks one; the model
  then carries it (``flow_sampler``, set by ``genplanner.guidance.with_sampling``)
  and :func:`sampler_for` hands it out;
  a model may carry a ``time_shift`` s (its card's, set by ``load_planner``):
  the times are then warped to t' = s t / (1 + (s - 1) t), which keeps both
  ends and, for s > 1, spends more of the steps near the noise end
  (:func:`schedule_for`; the shift of rectified-flow samplers at high resolution)
- ddim (DiffPlanner): deterministic DDIM over an evenly spaced ("trailing")
  sub-sequence of the T = 1000 DDPM steps, any count from 1 to 1000 (eq. 8, 9)
- one_shot (CNN baseline): a single call, the output is the path logits.

``model`` is any callable ``model(x_t, t, cond) -> (B, 1, H, W)``: an eager
:class:`~genplanner.nn.unet.UNet` or the exported TorchScript module.  A
self-conditioned model (``genplanner.selfcond``) is handed the previous step's
x̂_0 as a fourth channel of ``cond`` by whoever runs the steps (:func:`sample`,
the service's batcher); the step functions themselves do not change.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from . import diffusion, flow, selfcond

Model = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def euler_schedule(steps: int) -> torch.Tensor:
    if steps < 1:
        raise ValueError(f"Euler steps must be >= 1, got {steps}")
    return torch.linspace(1.0, 0.0, steps + 1)


MAX_TIME_SHIFT = 1e3  # s and 1/s; beyond it every inner time sits within 1e-3 of an end


def check_time_shift(shift) -> float:
    """shift as a float if it is a number in [1/MAX_TIME_SHIFT, MAX_TIME_SHIFT], else ValueError."""
    if isinstance(shift, bool) or not isinstance(shift, (int, float)):
        raise ValueError(f"time_shift must be a number > 0, got {shift!r}")
    try:
        s = float(shift)
    except OverflowError:  # an int too large for a float
        raise ValueError(f"time_shift must be at most {MAX_TIME_SHIFT:g}, got {shift!r}") from None
    if not 1.0 / MAX_TIME_SHIFT <= s <= MAX_TIME_SHIFT:  # also rejects NaN
        raise ValueError(f"time_shift must be in [{1.0 / MAX_TIME_SHIFT:g}, {MAX_TIME_SHIFT:g}], got {shift!r}")
    return s


def shift_times(t: torch.Tensor, shift: float) -> torch.Tensor:
    """t' = s t / (1 + (s - 1) t): a monotone map of [0, 1] onto itself (0 -> 0,
    1 -> 1); s = 1 is the identity, s > 1 moves every time toward the noise end."""
    s = check_time_shift(shift)
    if s == 1.0:
        return t
    t64 = t.double()
    st = s * t64
    return (st / (st + (1 - t64))).to(t.dtype)  # = s t / (1 + (s - 1) t), exact at both ends


def time_shift(model) -> float:
    """The time shift a model is sampled with (1: the uniform schedule)."""
    return check_time_shift(getattr(model, "time_shift", 1.0))


def euler_step(model: Model, x, cond, t, t_next):
    v = model(x, t, cond).float()
    x0_hat = flow.x0_estimate(x, v, t)  # eq. 7
    x_next = x + (t_next - t).to(x.dtype).reshape(-1, 1, 1, 1) * v  # eq. 6, Δt < 0
    return x_next, x0_hat


def heun_step(model: Model, x, cond, t, t_next):
    """One Heun step (module docstring).  Rows whose t_next is 0 take the Euler
    step alone; when any row has a corrector, the net's second call, at the
    Euler end point, covers the whole batch (a per-row model, such as a
    partly guided batch of the service, is a function of the batch it was
    made for) and the last-step rows keep their Euler result.  A
    self-conditioned net's second call is shown the first call's x̂_0 (cond
    then has the x̂_0 channel after the condition: ``genplanner.selfcond``).
    Returns (x_next, x̂_0), x̂_0 from the last call that counts for each row."""
    v = model(x, t, cond).float()
    x0_hat = flow.x0_estimate(x, v, t)
    dt = (t_next - t).to(x.dtype).reshape(-1, 1, 1, 1)
    x_euler = x + dt * v
    more = (t_next > 0).reshape(-1, 1, 1, 1)
    if not bool(more.any()):
        return x_euler, x0_hat
    if cond.shape[1] > selfcond.COND:  # the x̂_0 input: this step's first estimate
        cond = selfcond.condition(selfcond.strip(cond), x0_hat)
    v2 = model(x_euler, t_next, cond).float()
    x_next = torch.where(more, x + dt * 0.5 * (v + v2), x_euler)
    return x_next, torch.where(more, flow.x0_estimate(x_euler, v2, t_next), x0_hat)


def ddim_schedule(steps: int) -> torch.Tensor:
    """Integer DDPM steps (as floats) T-1 > ... > 0-ish, then -1 (clean data).

    Trailing spacing i_k = round(T - k T / S) - 1 always starts at the last
    training step T-1, so even 1 step starts from pure noise.
    """
    if not 1 <= steps <= diffusion.T:
        raise ValueError(f"DDIM steps must be in 1..{diffusion.T}, got {steps}")
    k = torch.arange(steps, dtype=torch.float64)
    idx = torch.round(diffusion.T - k * diffusion.T / steps) - 1
    return torch.cat([idx, torch.tensor([-1.0], dtype=torch.float64)]).float()


def ddim_step(model: Model, x, cond, t, t_next):
    eps = model(x, diffusion.model_time(t), cond).float()
    return diffusion.ddim_step(x, eps, t.long(), t_next.long())


def one_shot_schedule(steps: int) -> torch.Tensor:
    return torch.zeros(2)


def one_shot_step(model: Model, x, cond, t, t_next):
    logits = model(x, t, cond).float()
    return logits, logits


@dataclass(frozen=True)
class Sampler:
    name: str
    schedule: Callable[[int], torch.Tensor]
    step: Callable
    default_steps: int
    max_steps: int


SAMPLERS: dict[str, Sampler] = {  # each kind's default sampler
    "flow": Sampler("euler", euler_schedule, euler_step, 10, 1000),
    "diff": Sampler("ddim", ddim_schedule, ddim_step, 10, diffusion.T),
    "cnn": Sampler("one_shot", one_shot_schedule, one_shot_step, 1, 1),
}
# the samplers a flow model may name (its card's "sampler"); both walk the same times
FLOW_SAMPLERS: dict[str, Sampler] = {
    "euler": SAMPLERS["flow"],
    "heun": Sampler("heun", euler_schedule, heun_step, 6, 1000),
}


def check_sampler(kind: str, name) -> str:
    """name if ``kind`` may be sampled with it, else ValueError."""
    allowed = sorted(FLOW_SAMPLERS) if kind == "flow" else [SAMPLERS[kind].name] if kind in SAMPLERS else []
    if not allowed:
        raise ValueError(f"model kind must be one of {sorted(SAMPLERS)}, got {kind!r}")
    if name not in allowed:
        raise ValueError(f"a {kind} model is sampled with {' or '.join(allowed)}, not {name!r}")
    return name


def sampler_for(kind: str, model) -> Sampler:
    """The sampler ``model`` runs with: its ``flow_sampler`` for a flow model
    (default euler), else the kind's own."""
    if kind != "flow":
        return SAMPLERS[kind]
    return FLOW_SAMPLERS[check_sampler(kind, getattr(model, "flow_sampler", "euler"))]


def calls_per_run(kind: str, model, steps: int) -> int:
    """Network calls of one run of ``steps`` steps (a guided planner's guide not
    counted): 2 steps - 1 for heun, steps for the others (1 for the CNN)."""
    name = sampler_for(kind, model).name
    if name == "heun":
        return 2 * steps - 1
    return 1 if name == "one_shot" else steps


def schedule_for(kind: str, model, steps: int) -> torch.Tensor:
    """The times of a run of ``steps`` steps of ``model``: the sampler's
    schedule, warped by the model's :func:`time_shift` (flow only; a shift on
    any other kind is refused: its schedule is not a time in [0, 1])."""
    sched = sampler_for(kind, model).schedule(steps)
    shift = time_shift(model)
    if shift == 1.0:
        return sched
    if kind != "flow":
        raise ValueError(f"time_shift applies to flow models only, not {kind!r}")
    return shift_times(sched, shift)


def initial_noise(batch: int, height: int, width: int, generator: torch.Generator | None) -> torch.Tensor:
    """x at the noise end, (B, 1, H, W) standard normal, float32 on the CPU."""
    return torch.randn(batch, 1, height, width, generator=generator)


def sample(kind: str, model: Model, cond: torch.Tensor, steps: int,
           generator: torch.Generator | None = None, x: torch.Tensor | None = None,
           return_trajectory: bool = False):
    """Run a whole sampler.  cond: (B, 3, H, W).  Returns (x_final, trajectory)
    where trajectory is a list of per-step x̂_0 (B, 1, H, W) or None.
    Path cells are ``x_final > 0``."""
    sampler = sampler_for(kind, model)
    sched = schedule_for(kind, model, steps).to(cond.device)
    if hasattr(model, "for_steps"):  # a guided planner may guide only runs of enough steps
        model = model.for_steps(steps)
    b, _, h, w = cond.shape
    if x is None:
        x = initial_noise(b, h, w, generator).to(cond.device)
    traj = [] if return_trajectory else None
    x0_hat = None
    for k in range(len(sched) - 1):
        t = sched[k].expand(b)
        t_next = sched[k + 1].expand(b)
        step_cond = selfcond.input_for(model, cond, x0_hat)
        x, x0_hat = sampler.step(model, x, step_cond, t, t_next)
        if traj is not None:
            traj.append(x0_hat)
    return x, traj
