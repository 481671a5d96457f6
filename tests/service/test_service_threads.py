"""Only the batcher's worker runs torch on ``threads`` threads; the event loop and
the ``asyncio.to_thread`` threads run it on one (service.app: a second OpenMP
team in the process made every model call of the worker ~3x slower)."""
from __future__ import annotations

import asyncio

import pytest
import torch
from svc_helpers import running

from service.batcher import Batcher

pytestmark = pytest.mark.anyio


@pytest.mark.parametrize("runtime, worker", [("torchscript", 2), ("onnxruntime", 1)])
async def test_the_event_loop_and_its_worker_threads_run_torch_on_one_thread(store, runtime, worker):
    """On ONNX Runtime the nets run in its own thread pool, and the worker's torch
    (the samplers' elementwise updates) on one thread."""
    async with running(store, threads=2, runtime=runtime) as (app, client):
        assert torch.get_num_threads() == 1
        assert await asyncio.to_thread(torch.get_num_threads) == 1
        assert app.state.batcher.threads == worker
        r = await client.post("/plan", json={"maze": {"grid": ["S..#", ".#..", "..#G"]}, "samples": 2, "seed": 1})
        assert r.status_code == 200
        assert await asyncio.gather(*[asyncio.to_thread(torch.get_num_threads) for _ in range(4)]) == [1] * 4


def test_the_batcher_worker_runs_on_its_own_thread_count():
    seen = []
    b = Batcher(threads=2)
    b.start(lambda: seen.append(torch.get_num_threads())).result(timeout=20)
    b.close()
    assert seen == [2]


def test_a_pinned_thread_keeps_its_count_when_another_thread_sets_one():
    import threading

    from service.threads import pin_torch_threads

    seen = {}
    ready, other_done = threading.Event(), threading.Event()

    def pinned():
        pin_torch_threads(2)
        ready.set()
        other_done.wait(10)
        seen["pinned"] = torch.get_num_threads()

    def other():
        ready.wait(10)
        pin_torch_threads(1)
        seen["other"] = torch.get_num_threads()
        other_done.set()

    threads = [threading.Thread(target=f) for f in (pinned, other)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(20)
    assert seen == {"pinned": 2, "other": 1}


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, None])
def test_pin_refuses_a_bad_count(bad):
    from service.threads import pin_torch_threads
    with pytest.raises(ValueError, match="threads"):
        pin_torch_threads(bad)
