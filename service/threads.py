"""Pin how many threads this thread's torch ops use.

``torch.set_num_threads(n)`` alone does not hold for the calling thread. With
OpenMP, ATen keeps one process-wide count; a thread adopts it on its first
parallel op or ``get_num_threads`` call. That replaces whatever the thread set
itself, if it has not run one yet. So a thread that set 1 could later run on
the count another thread set since, and a thread that set n could drop to 1.
:func:`pin_torch_threads` runs that first adoption, then sets n. The thread
keeps n from then on, whatever other threads set later.

The service pins the batcher's worker to ``threads`` (it is the only thread
with an OpenMP team), and the event loop and the ``asyncio.to_thread``
threads to 1 (``service.app``).
"""
from __future__ import annotations

import torch


def pin_torch_threads(n: int) -> None:
    """Run this thread's torch ops on n threads from now on."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"threads must be an integer >= 1, got {n!r}")
    torch.get_num_threads()  # the thread's one-time adoption of the process-wide count, done now
    torch.set_num_threads(n)


def one_torch_thread() -> None:
    """Run this thread's torch ops on one thread: no OpenMP team of its own."""
    pin_torch_threads(1)
