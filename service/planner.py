"""The planner: maze in, best-of-K verified plan out.  No HTTP here.

1. choose the model (the smallest of the requested kind that fits) and check
   the step count against the card and the settings;
2. pad the maze with walls (top-left corner) to a square canvas: the model's
   grid, or with ``canvas="fit"`` the maze's longer side rounded up to the
   net's down-sampling multiple (the nets are fully convolutional); ``auto``
   takes the canvas the model's card names (``canvas``), else the model's grid;
   a maze larger than every model (up to ``GENPLANNER_MAX_GRID``) runs on the
   largest convolutional net at its own size rounded up;
3. draw the K initial noises from a generator seeded by the request, so the
   same seed gives the same answer whatever else shares the batch;
4. run the K rows through the :class:`~service.batcher.Batcher`, candidate i
   on symmetry i mod 8 of the padded maze (:mod:`genplanner.symmetry`); with
   ``early_stop``, in waves of 1, 1, 2, 4, ... rows that stop after the first
   wave holding a valid single-path candidate (:mod:`genplanner.early_stop`);
5. map every candidate back and crop it, score it with the shared metrics and
   return the best by :meth:`PlanMetrics.rank_key` (valid, then single-path,
   then short), and every candidate when the request asks for them.
"""
from __future__ import annotations

import asyncio
import secrets
import time
from dataclasses import dataclass

import numpy as np
import torch

from genplanner.early_stop import verified, wave_sizes
from genplanner.maze import Maze
from genplanner.metrics import PlanMetrics, evaluate_plan, path_cells
from genplanner.samplers import initial_noise
from genplanner.symmetry import candidate_symmetry, from_candidates, to_candidates, undo
from genplanner.verifier import best_of

from .batcher import Batcher, DeadlineExceeded, JobResult, Overloaded, ShuttingDown
from .errors import ServiceError, unavailable
from .registry import LoadedModel, Registry

# The batcher drops late rows itself; this margin only covers a step that is
# running when the deadline passes.
DEADLINE_GRACE_S = 0.25


@dataclass(frozen=True)
class PlanJob:
    maze: Maze
    model: LoadedModel
    steps: int
    samples: int
    seed: int
    return_trajectory: bool
    return_candidates: bool = False
    canvas: int = 0  # side of the square grid the net runs on (0: the model's grid)
    early_stop: bool = False  # draw the K candidates in waves, stop at one that verifies (genplanner.early_stop)


@dataclass(frozen=True)
class Candidate:
    mask: np.ndarray  # (H, W) bool: the candidate's path cells P
    metrics: PlanMetrics


@dataclass(frozen=True)
class Plan:
    job: PlanJob
    mask: np.ndarray  # (H, W) bool: the chosen candidate's path cells P (metrics' definition)
    metrics: PlanMetrics
    valid_samples: int
    trajectory: np.ndarray | None  # (steps, H, W) x̂_0 of the chosen candidate
    queue_s: float
    compute_s: float
    chosen: int = 0  # index of the chosen candidate
    candidates: tuple[Candidate, ...] | None = None  # all K in sampling order, when the job asks
    drawn: int = 0  # candidates sampled: K, or fewer when early_stop stopped at a verified one


class Planner:
    def __init__(self, registry: Registry, batcher: Batcher, max_steps: int, max_samples: int,
                 canvas: str = "auto", max_grid: int | None = None):
        if canvas not in ("auto", "model", "fit"):
            raise ValueError(f"canvas must be 'auto', 'model' or 'fit', got {canvas!r}")
        self.registry, self.batcher = registry, batcher
        self.max_steps, self.max_samples, self.canvas = max_steps, max_samples, canvas
        self.max_grid = max_grid  # largest maze side (None: the largest model's grid, or its convolutional reach)

    @property
    def largest_side(self) -> int:
        """The largest maze side planned: GENPLANNER_MAX_GRID, else the largest model's grid."""
        return self.max_grid or max((m.grid_size for m in self.registry.models.values()), default=0)

    def prepare(self, maze: Maze, model: str = "flow", steps: int | None = None, samples: int = 1,
                seed: int | None = None, return_trajectory: bool = False,
                return_candidates: bool = False, early_stop: bool = False) -> PlanJob:
        """Choose the model and check the options (ServiceError 422 if they do not fit)."""
        m = self.registry.choose(model, *maze.shape, self.max_grid)
        limit = min(m.max_steps, self.max_steps)
        steps = int(m.card["default_steps"]) if steps is None else steps
        if m.kind == "cnn" and steps != 1:
            raise ServiceError(422, "invalid_request", f"steps: {m.name} is one-shot; steps must be 1, got {steps}",
                               "steps")
        if not 1 <= steps <= limit:
            raise ServiceError(422, "invalid_request", f"steps: must be in 1..{limit} for {m.name}, got {steps}",
                               "steps")
        if not 1 <= samples <= self.max_samples:
            raise ServiceError(422, "invalid_request", f"samples: must be in 1..{self.max_samples}, got {samples}",
                               "samples")
        seed = secrets.randbits(63) if seed is None else seed
        return PlanJob(maze, m, steps, samples, seed, return_trajectory, return_candidates,
                       m.canvas(*maze.shape, self.canvas), early_stop)

    async def run(self, job: PlanJob, deadline: float | None = None,
                  client_gone: asyncio.Future | None = None) -> Plan:
        """Sample, verify and select.  deadline: time.monotonic() seconds.
        Raises ServiceError 503 (queue full / shutting down), 504 (deadline),
        499 (client_gone resolved first)."""
        n = job.canvas or job.model.grid_size
        cond = to_candidates(torch.from_numpy(job.maze.padded(n, n).condition()), job.samples)
        x = initial_noise(job.samples, n, n, torch.Generator().manual_seed(job.seed))
        if not job.early_stop:
            result = await self._sample(job, cond, x, deadline, client_gone)
            return await asyncio.to_thread(self.select, job, result)
        waves = []  # candidates i0..i1-1 of the K, as best-of-K draws them (genplanner.early_stop)
        for size in wave_sizes(job.samples):
            i0 = sum(len(r.outputs) for r in waves)
            waves.append(await self._sample(job, cond[i0:i0 + size], x[i0:i0 + size], deadline, client_gone))
            if await asyncio.to_thread(self._verifies, job, i0, waves[-1].outputs):
                break
        return await asyncio.to_thread(self.select, job, _joined(waves))

    def _verifies(self, job: PlanJob, i0: int, outputs: np.ndarray) -> bool:
        """Whether one of a wave's candidates (i0, i0 + 1, ...) is valid and single-path."""
        h, w = job.maze.shape
        shortest = evaluate_plan(job.maze, np.zeros((h, w))).shortest_length
        return any(verified(evaluate_plan(job.maze, undo(torch.from_numpy(out), candidate_symmetry(i0 + j))
                                          .numpy()[:h, :w], shortest)) for j, out in enumerate(outputs))

    async def _sample(self, job: PlanJob, cond: torch.Tensor, x: torch.Tensor, deadline: float | None,
                      client_gone: asyncio.Future | None) -> JobResult:
        """Rows (K', 1, n, n) of noise x on conditions cond through the batcher."""
        try:
            batch_job = self.batcher.submit(job.model, cond, x, job.steps, deadline, job.return_trajectory)
        except Overloaded as exc:
            raise unavailable(f"overloaded: {exc}") from None
        except ShuttingDown as exc:
            raise unavailable(str(exc)) from None
        fut = asyncio.wrap_future(batch_job.future)
        waiters = {fut} if client_gone is None else {fut, client_gone}
        timeout = None if deadline is None else max(0.0, deadline - time.monotonic()) + DEADLINE_GRACE_S
        await asyncio.wait(waiters, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
        if not fut.done():
            batch_job.cancel()
            fut.cancel()
            if client_gone is not None and client_gone.done():
                raise ServiceError(499, "client_closed_request", "the client closed the connection")
            raise _timeout()
        try:
            result = fut.result()
        except DeadlineExceeded:
            raise _timeout() from None
        except ShuttingDown as exc:
            raise unavailable(str(exc)) from None
        return result

    def select(self, job: PlanJob, result) -> Plan:
        """Map every candidate back from its symmetry, crop it to the maze,
        score it, keep the best (and all of them if the job asks)."""
        maze = job.maze
        h, w = maze.shape
        outputs = from_candidates(torch.from_numpy(result.outputs)).numpy()[:, :h, :w]
        best, metrics, n_valid = best_of(maze, outputs)  # the shared verifier; first of equals
        traj = None
        if result.trajectory is not None:  # the chosen candidate's only
            traj = undo(torch.from_numpy(result.trajectory[best]), candidate_symmetry(best)).numpy()[:, :h, :w]
        candidates = None
        if job.return_candidates:  # scored again: best_of keeps the best's metrics only
            candidates = tuple(Candidate(path_cells(maze, out), evaluate_plan(maze, out, metrics.shortest_length))
                               for out in outputs)
        return Plan(job, path_cells(maze, outputs[best]), metrics, n_valid,
                    traj, result.queue_s, result.compute_s, best, candidates, len(outputs))


def _joined(waves: list[JobResult]) -> JobResult:
    """The waves of one request as one result: candidates in order; queue time
    the first wave's, compute time from its first model call to the last wave's end."""
    traj = None if waves[0].trajectory is None else np.concatenate([r.trajectory for r in waves])
    compute = sum(r.compute_s for r in waves) + sum(r.queue_s for r in waves[1:])
    return JobResult(np.concatenate([r.outputs for r in waves]), traj, waves[0].queue_s, compute)


def _timeout() -> ServiceError:
    return ServiceError(504, "deadline_exceeded", "the request's deadline passed before planning finished")
