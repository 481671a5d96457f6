"""Step-level batching: one model call advances every active row of a model.

Iterative samplers need 1-50 network calls per request, so batching whole
requests would make a 2-step request wait for a 50-step one.  Instead the unit
is the *row* (one sample of one request) and the unit of work is one sampler
step: each call of model m takes all of m's active rows, each at its own t
(``SAMPLERS[kind].step`` takes per-row ``t`` and ``t_next``), as continuous
batching does for LLM decoding and Triton for iterative sequences.

- A request's K rows wait in a bounded FIFO queue (``max_queue_rows``; full ->
  :class:`Overloaded`) and join their model's batch at the next step, as long
  as the batch has fewer than ``max_batch_rows`` rows.
- A row leaves the batch as soon as its last step is done; a request resolves
  when all its rows have.
- A batch whose rows are all fresh waits up to ``max_wait_ms`` (from the first
  request's arrival) for company before its first step; running batches never
  wait, newcomers simply join at the next step.
- Before every step, rows of requests that are cancelled (client gone) or past
  their deadline are dropped.
- A self-conditioned model's rows (``genplanner.selfcond``) each carry their
  last x̂_0, which joins the condition of their next step.
- Models are served round-robin; the worker is one thread running under
  ``torch.inference_mode()`` (thread-local, so it is entered there).
- Every torch op with OpenMP work runs on that one thread, the warm-up
  included (``start(warm_up)``): each thread that runs a parallel op gets its
  own OpenMP team, and while another team exists the worker's parallel regions
  cost ~20 µs more each (measured with libgomp: 27 -> 43 µs per 200k-element
  add; a 16x16 step at batch 7 took 13.6 ms on a lone thread, 17.4 ms beside
  another team).

Samplers are deterministic after the initial noise, which the caller draws
(from its own seeded generator), so a row's answer does not depend on which
other rows shared its model calls.
"""
from __future__ import annotations

import concurrent.futures
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from genplanner import selfcond

from .threads import pin_torch_threads

log = logging.getLogger("genplanner.service")


class Overloaded(Exception):
    """The queue is full; try again later."""


class ShuttingDown(Exception):
    """The batcher is closing and takes no new work."""


class DeadlineExceeded(Exception):
    """The request's deadline passed before its rows finished."""


@dataclass
class JobResult:
    outputs: np.ndarray  # (K, H, W) final raw outputs
    trajectory: np.ndarray | None  # (K, steps, H, W) x̂_0 per step, if asked
    queue_s: float  # submit -> first model call
    compute_s: float  # first model call -> last


@dataclass(eq=False)
class Job:
    """One request: K rows of one maze (each row may see its own symmetry of
    it, ``genplanner.symmetry``), one model and one schedule."""

    model: object  # a registry.LoadedModel (name, kind, sampler, module)
    cond: torch.Tensor  # as submitted: (1, 3, H, W), shared by the rows, or (K, 3, H, W); the worker reads Row.cond
    sched: list[float]  # (steps + 1) sampler times, as Python floats (no tensor op per row per step)
    rows: int
    deadline: float | None  # time.monotonic() seconds
    trajectory: bool
    future: concurrent.futures.Future = field(default_factory=concurrent.futures.Future)
    submitted: float = field(default_factory=time.monotonic)
    started: float | None = None
    outputs: list = field(default_factory=list)
    trajs: list = field(default_factory=list)
    remaining: int = 0
    dropped: str | None = None  # why its rows leave early: cancelled, deadline, error

    @property
    def steps(self) -> int:
        return len(self.sched) - 1

    @property
    def key(self) -> tuple:
        """Rows batch together when they share the model and the grid shape."""
        return (self.model.name, *self.cond.shape[-2:])

    def cancel(self) -> None:
        """Drop this job's rows at the next step (the client went away)."""
        self.future.cancel()


@dataclass(eq=False)
class Row:
    job: Job
    index: int
    x: torch.Tensor  # (1, H, W) current sampler state
    cond: torch.Tensor  # (1, 3, H, W) this row's condition
    k: int = 0  # steps done
    x0: torch.Tensor | None = None  # (1, H, W) x̂_0 of the last step, for a self-conditioned model


def _resolve(job: Job, result=None, exc: BaseException | None = None) -> None:
    try:
        if exc is not None:
            job.future.set_exception(exc)
        else:
            job.future.set_result(result)
    except concurrent.futures.InvalidStateError:  # cancelled meanwhile
        pass


class Batcher:
    def __init__(self, max_batch_rows: int = 64, max_wait_ms: float = 2.0, max_queue_rows: int = 512,
                 threads: int | None = None,
                 on_step: Callable[[str, int, float], None] | None = None,
                 on_drop: Callable[[str, int, str], None] | None = None):
        self.max_batch_rows, self.max_queue_rows = max_batch_rows, max_queue_rows
        self.max_wait_s = max_wait_ms / 1000.0
        self.threads = threads
        self.on_step, self.on_drop = on_step, on_drop
        self._cv = threading.Condition()
        self._pending: deque[Row] = deque()
        self._active: dict[tuple, list[Row]] = {}  # by Job.key; touched by the worker thread only
        self._models: dict[tuple, object] = {}
        self._closing = self._stop = False
        self._turn = 0
        self._thread: threading.Thread | None = None
        self._warm_up: Callable[[], None] | None = None
        self.ready: concurrent.futures.Future = concurrent.futures.Future()

    # --- caller side (any thread) ------------------------------------------

    def start(self, warm_up: Callable[[], None] | None = None) -> concurrent.futures.Future:
        """Start the worker thread; it runs ``warm_up()`` first, on itself (see the
        module notes on OpenMP teams).  Returns :attr:`ready`, which resolves when
        the warm-up is done, or fails with its exception (the worker then stops: a model
        that cannot run one step is not served)."""
        self._warm_up = warm_up
        self._thread = threading.Thread(target=self._run, name="genplanner-batcher", daemon=True)
        self._thread.start()
        return self.ready

    @property
    def queued_rows(self) -> int:
        return len(self._pending)

    @property
    def active_rows(self) -> int:
        return sum(len(rows) for rows in list(self._active.values()))

    def submit(self, model, cond: torch.Tensor, x: torch.Tensor, steps: int,
               deadline: float | None = None, trajectory: bool = False) -> Job:
        """Queue K rows.  cond: (3, H, W) or (1, 3, H, W) for all rows, or
        (K, 3, H, W), one per row; x: (K, 1, H, W) initial noise.
        Returns the job; ``job.future`` resolves to a :class:`JobResult`."""
        if cond.dim() == 3:
            cond = cond[None]
        cond = cond.float()
        if cond.dim() != 4 or cond.shape[1] != 3:
            raise ValueError(f"cond must be (3, H, W), (1, 3, H, W) or (K, 3, H, W), got {tuple(cond.shape)}")
        if x.dim() != 4 or x.shape[1] != 1 or x.shape[2:] != cond.shape[2:]:
            raise ValueError(f"x must be (K, 1, {cond.shape[2]}, {cond.shape[3]}), got {tuple(x.shape)}")
        if cond.shape[0] not in (1, x.shape[0]):
            raise ValueError(f"cond must be (3, H, W), (1, 3, H, W) or one per row ({x.shape[0]}, 3, H, W), "
                             f"got {tuple(cond.shape)}")
        job = Job(model, cond, model.sampler.schedule(steps).tolist(), int(x.shape[0]), deadline, trajectory)
        job.outputs, job.trajs, job.remaining = [None] * job.rows, [[] for _ in range(job.rows)], job.rows
        with self._cv:
            if self._closing:
                raise ShuttingDown("the service is shutting down")
            if len(self._pending) + job.rows > self.max_queue_rows:
                raise Overloaded(f"{len(self._pending)} rows are queued; {job.rows} more would pass "
                                 f"the limit of {self.max_queue_rows}")
            per_row = cond.shape[0] > 1
            self._pending.extend(Row(job, i, xi, cond[i:i + 1] if per_row else cond)
                                 for i, xi in enumerate(x.float().unbind(0)))
            self._cv.notify_all()
        return job

    def close(self, timeout_s: float = 30.0) -> None:
        """Refuse new work, let queued and active rows finish (up to timeout_s),
        then fail what is left with :class:`ShuttingDown` and stop the worker."""
        end = time.monotonic() + timeout_s
        with self._cv:
            self._closing = True
            while (self._pending or self.active_rows) and time.monotonic() < end:
                self._cv.wait(timeout=max(0.0, end - time.monotonic()))
            self._stop = True
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=max(1.0, end - time.monotonic()))

    # --- worker thread -------------------------------------------------------

    def _run(self) -> None:
        if self.threads:
            pin_torch_threads(self.threads)
        with torch.inference_mode():
            try:
                if self._warm_up is not None:
                    self._warm_up()
            except BaseException as exc:  # noqa: BLE001 - reported through `ready`
                self.ready.set_exception(exc)
                with self._cv:
                    self._closing = self._stop = True
                    self._drop_all()
                return
            else:
                self.ready.set_result(None)
            while True:
                with self._cv:
                    batch = self._next_batch()
                if batch is None:
                    return
                self._step(*batch)

    def _next_batch(self):
        """(model, rows) for the next step, waiting as needed; None to stop. Lock held."""
        while True:
            now = time.monotonic()
            self._expire(now)
            if self._stop:
                self._drop_all()
                return None
            self._admit()
            wake = None
            keys = [n for n, rows in self._active.items() if rows]
            for j in range(len(keys)):
                key = keys[(self._turn + j) % len(keys)]
                rows = self._active[key]
                go_at = min(r.job.submitted for r in rows) + self.max_wait_s
                if (any(r.k for r in rows) or len(rows) >= self.max_batch_rows
                        or now >= go_at or self._closing):
                    self._turn = (self._turn + j + 1) % max(1, len(keys))
                    return self._models[key], list(rows)
                wake = go_at if wake is None else min(wake, go_at)
            self._cv.wait(timeout=None if wake is None else max(0.0, wake - now))

    def _admit(self) -> None:
        """Move queued rows (FIFO) into their model's batch while it has room."""
        kept: deque[Row] = deque()
        while self._pending:
            row = self._pending.popleft()
            rows = self._active.setdefault(row.job.key, [])
            if len(rows) < self.max_batch_rows:
                rows.append(row)
                self._models[row.job.key] = row.job.model
            else:
                kept.append(row)
        self._pending = kept

    def _expire(self, now: float) -> None:
        """Drop rows whose request was cancelled or ran out of time."""
        def alive(row: Row) -> bool:
            job = row.job
            if job.dropped is None:
                if job.future.done():  # cancelled by the caller
                    job.dropped = "cancelled"
                elif job.deadline is not None and now > job.deadline:
                    _resolve(job, exc=DeadlineExceeded(f"deadline passed after {now - job.submitted:.3f} s"))
                    job.dropped = "deadline"
                else:
                    return True
            if self.on_drop:
                self.on_drop(job.model.name, 1, job.dropped)
            return False

        self._pending = deque(r for r in self._pending if alive(r))
        for key in self._active:
            self._active[key] = [r for r in self._active[key] if alive(r)]

    def _drop_all(self) -> None:
        for row in list(self._pending) + [r for rows in self._active.values() for r in rows]:
            _resolve(row.job, exc=ShuttingDown("the service shut down before this request finished"))
            if self.on_drop:
                self.on_drop(row.job.model.name, 1, "shutdown")
        self._pending.clear()
        self._active.clear()

    def _step(self, model, rows: list[Row]) -> None:
        """One sampler step for ``rows`` (all of one model), each at its own t."""
        t0 = time.monotonic()
        for r in rows:
            if r.job.started is None:
                r.job.started = t0
        # one tensor op per input, not one per row (the times are Python floats)
        x = torch.stack([r.x for r in rows])
        cond = torch.cat([r.cond for r in rows])
        t = torch.tensor([r.job.sched[r.k] for r in rows])
        t_next = torch.tensor([r.job.sched[r.k + 1] for r in rows])
        module = model.module
        self_cond = selfcond.wants(module)
        try:
            if self_cond:  # each row's own previous x̂_0, zeros before its first step
                cond = selfcond.condition(cond, torch.stack(
                    [r.x0 if r.x0 is not None else torch.zeros_like(r.x) for r in rows]))
            if hasattr(module, "for_rows"):  # a guided planner may guide only runs of enough steps
                module = module.for_rows([r.job.steps for r in rows])
            x_next, x0_hat = model.sampler.step(module, x, cond, t, t_next)
        except Exception as exc:  # a model bug: fail these requests, keep serving others
            log.exception("model %s failed on a batch of %d rows", model.name, len(rows))
            with self._cv:
                for r in rows:
                    r.job.dropped = "error"
                    _resolve(r.job, exc=exc)
                failed = set(rows)
                key = rows[0].job.key
                self._active[key] = [r for r in self._active[key] if r not in failed]
                self._cv.notify_all()
            return
        if self.on_step:  # before any future resolves, so a finished request's steps are all counted
            self.on_step(model.name, len(rows), time.monotonic() - t0)
        xs = x_next.unbind(0)  # (1, H, W) views, one op
        x0s = x0_hat[:, 0].unbind(0) if any(r.job.trajectory for r in rows) else None
        prevs = x0_hat.unbind(0) if self_cond else None
        with self._cv:
            done = set()
            for i, r in enumerate(rows):
                r.x, r.k = xs[i], r.k + 1
                if prevs is not None:
                    r.x0 = prevs[i]
                if x0s is not None and r.job.trajectory:
                    r.job.trajs[r.index].append(x0s[i])
                if r.k == r.job.steps:
                    done.add(r)
                    self._finish_row(r)
            if done:
                key = rows[0].job.key
                self._active[key] = [r for r in self._active[key] if r not in done]
            self._cv.notify_all()

    def _finish_row(self, r: Row) -> None:
        job = r.job
        job.outputs[r.index] = r.x[0]
        job.remaining -= 1
        if job.remaining == 0:
            end = time.monotonic()
            traj = None
            if job.trajectory:
                traj = torch.stack([torch.stack(t) for t in job.trajs]).numpy()
            _resolve(job, JobResult(torch.stack(job.outputs).numpy(), traj,
                                    job.started - job.submitted, end - job.started))
