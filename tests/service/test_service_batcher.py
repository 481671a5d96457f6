"""service.batcher without HTTP: step-level batching equals solo sampling,
rows join and leave per step, deadlines, cancellation, overload, shutdown."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import torch
from svc_helpers import Gate, tiny_unet

from genplanner import codec
from genplanner.samplers import initial_noise, sample
from genplanner.symmetry import dihedral
from service.batcher import Batcher, DeadlineExceeded, Overloaded, ShuttingDown
from service.registry import LoadedModel

N = 8
MAZES = [["S.#.....", "..#.##..", "....#..G"], ["S.......", "######..", "G......."]]


def cond_of(rows) -> torch.Tensor:
    """(3, 8, 8) condition of a maze padded to 8x8."""
    return torch.from_numpy(codec.parse_grid(rows).padded(N, N).condition())


def noise(k: int, seed: int) -> torch.Tensor:
    return initial_noise(k, N, N, torch.Generator().manual_seed(seed))


def loaded(kind: str, module, name: str = "m") -> LoadedModel:
    return LoadedModel(name, kind, N, {"max_steps": 1000, "default_steps": 4}, module)


def solo(kind, net, cond, x, steps):
    """The reference: the whole sampler on these rows alone."""
    with torch.inference_mode():
        out, _ = sample(kind, net, cond.expand(len(x), -1, -1, -1), steps, x=x.clone())
    return out[:, 0].numpy()


def assert_same_answer(got: np.ndarray, ref: np.ndarray) -> None:
    """Equal up to float rounding of batched convolutions, and the same path
    cells wherever the reference is not within rounding of the threshold."""
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-4)
    clear = np.abs(ref) > 1e-3
    assert np.array_equal((got > 0)[clear], (ref > 0)[clear])


def make(gate=None, **kw) -> Batcher:
    b = Batcher(**{"max_batch_rows": 16, "max_wait_ms": 0.0, "max_queue_rows": 64, **kw})
    return b


@pytest.mark.parametrize("kind,self_cond", [("flow", False), ("diff", False), ("flow", True)])
def test_rows_at_different_steps_give_the_solo_answer(kind, self_cond):
    """Also for a self-conditioned net: each row is fed its own last x̂_0 (zeros
    at its first step) though rows at other steps share its calls."""
    net = tiny_unet(kind, seed=5, self_cond=self_cond)
    gate = Gate(net)
    model = loaded(kind, gate)
    b = make()
    b.start()
    cond_a, cond_b = cond_of(MAZES[0]), cond_of(MAZES[1])
    xa, xb = noise(2, seed=1), noise(1, seed=2)
    job_b = b.submit(model, cond_b, xb, steps=6)
    gate.release(2)  # B runs two steps alone; its third call is waiting
    gate.wait_until(lambda g: len(g.calls) == 2 and g.waiting == 1)
    job_a = b.submit(model, cond_a, xa, steps=4)  # A joins B at B's step 4
    gate.open()
    res_a, res_b = job_a.future.result(timeout=20), job_b.future.result(timeout=20)
    b.close()
    sizes = [len(t) for t in gate.calls]
    assert sizes == [1, 1, 1, 3, 3, 3, 2]  # A joined at the next step, left when done
    assert len(set(gate.calls[3].tolist())) == 2  # one call, rows at different t
    assert_same_answer(res_a.outputs, solo(kind, net, cond_a, xa, 4))
    assert_same_answer(res_b.outputs, solo(kind, net, cond_b, xb, 6))


def test_no_batching_gives_the_same_answer():
    net = tiny_unet("flow", seed=6)
    gate = Gate(net)
    gate.open()
    b = make(max_batch_rows=1)
    jobs = [b.submit(loaded("flow", gate), cond_of(m), noise(2, seed=i), steps=3) for i, m in enumerate(MAZES)]
    b.start()
    results = [j.future.result(timeout=20) for j in jobs]
    b.close()
    assert all(len(t) == 1 for t in gate.calls) and len(gate.calls) == 2 * 2 * 3
    for i, (m, r) in enumerate(zip(MAZES, results)):
        assert_same_answer(r.outputs, solo("flow", net, cond_of(m), noise(2, seed=i), 3))


@pytest.mark.parametrize("self_cond", [False, True])
def test_rows_of_one_job_may_each_see_their_own_condition(self_cond):
    """Best-of-K sends candidate i on symmetry i of the maze (genplanner.symmetry):
    each row is stepped on its own condition, and gets the answer it would get alone."""
    net = tiny_unet("flow", seed=8, self_cond=self_cond)
    conds = torch.stack([cond_of(MAZES[0]), cond_of(MAZES[1]), dihedral(cond_of(MAZES[0]), 1)])
    x = noise(3, 4)
    x[2] = x[0]  # rows 0 and 2: the same noise, the maze turned
    b = make()
    b.start()
    job = b.submit(loaded("flow", net), conds, x, steps=3)
    res = job.future.result(timeout=20)
    b.close()
    for i in range(3):
        assert_same_answer(res.outputs[i:i + 1], solo("flow", net, conds[i], x[i:i + 1], 3))
    assert not np.allclose(res.outputs[0], res.outputs[2], atol=1e-3)  # the conditions mattered


def test_a_condition_per_row_must_match_the_rows():
    b = make()
    for cond in (torch.zeros(2, 3, N, N), torch.zeros(N, N), torch.zeros(1, 1, 3, N, N), torch.zeros(3, 4, N, N)):
        with pytest.raises(ValueError, match="cond must be"):
            b.submit(loaded("flow", tiny_unet("flow", 1)), cond, noise(3, 0), steps=2)
    assert b.queued_rows == 0


def test_finished_rows_leave_at_once_and_models_take_turns():
    flow, cnn = Gate(tiny_unet("flow", 1)), Gate(tiny_unet("cnn", 2))
    flow.open()
    cnn.open()
    steps_seen = []
    b = make(on_step=lambda name, rows, s: steps_seen.append((name, rows)))
    short = b.submit(loaded("flow", flow, "f"), cond_of(MAZES[0]), noise(1, 0), steps=2)
    long = b.submit(loaded("flow", flow, "f"), cond_of(MAZES[1]), noise(1, 1), steps=5)
    one = b.submit(loaded("cnn", cnn, "c"), cond_of(MAZES[0]), noise(3, 2), steps=1)
    b.start()
    for j in (short, long, one):
        j.future.result(timeout=20)
    b.close()
    assert steps_seen[:3] == [("f", 2), ("c", 3), ("f", 2)]
    assert steps_seen[3:] == [("f", 1)] * 3
    assert one.future.result().outputs.shape == (3, N, N)


def test_trajectory_is_x0_hat_per_step():
    net = tiny_unet("flow", seed=7)
    b = make()
    b.start()
    x = noise(2, 3)
    job = b.submit(loaded("flow", net), cond_of(MAZES[0]), x, steps=3, trajectory=True)
    res = job.future.result(timeout=20)
    b.close()
    with torch.inference_mode():
        _, traj = sample("flow", net, cond_of(MAZES[0]).expand(2, -1, -1, -1), 3, x=x.clone(),
                         return_trajectory=True)
    assert res.trajectory.shape == (2, 3, N, N)
    np.testing.assert_allclose(res.trajectory, torch.stack(traj, 1)[:, :, 0].numpy(), atol=1e-4)


def test_deadline_drops_rows_before_and_during_sampling():
    gate = Gate(tiny_unet("flow", 1))
    drops = []
    b = make(on_drop=lambda name, rows, reason: drops.append(reason))
    b.start()
    late = b.submit(loaded("flow", gate), cond_of(MAZES[0]), noise(2, 0), steps=5, deadline=time.monotonic() - 1)
    with pytest.raises(DeadlineExceeded):
        late.future.result(timeout=20)
    assert drops == ["deadline", "deadline"] and gate.calls == []
    job = b.submit(loaded("flow", gate), cond_of(MAZES[0]), noise(1, 0), steps=5)
    gate.release(1)
    gate.wait_until(lambda g: len(g.calls) == 1 and g.waiting == 1)
    job.deadline = time.monotonic() - 1  # runs out during the second step
    gate.open()
    with pytest.raises(DeadlineExceeded):
        job.future.result(timeout=20)
    b.close()
    assert len(gate.calls) == 2 and drops[-1] == "deadline"


def test_cancelled_rows_are_dropped_and_others_carry_on():
    gate = Gate(tiny_unet("flow", 1))
    drops = []
    b = make(on_drop=lambda name, rows, reason: drops.append(reason))
    gone = b.submit(loaded("flow", gate), cond_of(MAZES[0]), noise(2, 0), steps=10)
    stays = b.submit(loaded("flow", gate), cond_of(MAZES[1]), noise(1, 1), steps=3)
    b.start()  # both queued before the first step
    gate.release(1)
    gate.wait_until(lambda g: len(g.calls) == 1 and g.waiting == 1)
    gone.cancel()  # the client went away
    gate.open()
    assert stays.future.result(timeout=20).outputs.shape == (1, N, N)
    b.close()
    assert gone.future.cancelled() and drops == ["cancelled", "cancelled"]
    assert [len(t) for t in gate.calls] == [3, 3, 1]


def test_full_queue_refuses_then_recovers():
    gate = Gate(tiny_unet("flow", 1))
    b = make(max_batch_rows=1, max_queue_rows=3)
    b.start()
    model = loaded("flow", gate)
    first = b.submit(model, cond_of(MAZES[0]), noise(2, 0), steps=2)
    gate.wait_until(lambda g: g.waiting == 1)  # one row in the batch, one queued
    second = b.submit(model, cond_of(MAZES[0]), noise(2, 1), steps=2)  # 3 queued: full
    assert b.queued_rows == 3
    with pytest.raises(Overloaded, match="limit of 3"):
        b.submit(model, cond_of(MAZES[0]), noise(1, 2), steps=2)
    gate.open()
    first.future.result(timeout=20)
    second.future.result(timeout=20)
    third = b.submit(model, cond_of(MAZES[0]), noise(1, 2), steps=2)
    assert third.future.result(timeout=20).outputs.shape == (1, N, N)
    b.close()


def test_close_drains_then_refuses():
    b = make()
    b.start()
    job = b.submit(loaded("flow", tiny_unet("flow", 1)), cond_of(MAZES[0]), noise(1, 0), steps=4)
    b.close(timeout_s=20)
    assert job.future.result(timeout=0).outputs.shape == (1, N, N)
    with pytest.raises(ShuttingDown):
        b.submit(loaded("flow", tiny_unet("flow", 1)), cond_of(MAZES[0]), noise(1, 0), steps=4)


def test_close_timeout_fails_what_is_left():
    gate = Gate(tiny_unet("flow", 1))
    b = make()
    b.start()
    job = b.submit(loaded("flow", gate), cond_of(MAZES[0]), noise(1, 0), steps=4)
    gate.wait_until(lambda g: g.waiting == 1)
    threading.Timer(0.05, gate.open).start()
    b.close(timeout_s=0)
    with pytest.raises(ShuttingDown):
        job.future.result(timeout=20)


def test_a_failing_model_fails_its_requests_only():
    def broken(x, t, cond):
        raise RuntimeError("boom")

    b = make()
    b.start()
    bad = b.submit(loaded("flow", broken, "bad"), cond_of(MAZES[0]), noise(1, 0), steps=2)
    with pytest.raises(RuntimeError, match="boom"):
        bad.future.result(timeout=20)
    good = b.submit(loaded("flow", tiny_unet("flow", 1)), cond_of(MAZES[0]), noise(1, 0), steps=2)
    assert good.future.result(timeout=20).outputs.shape == (1, N, N)
    b.close()


def test_warm_up_runs_on_the_worker_thread_and_resolves_ready():
    seen = []
    b = Batcher(max_batch_rows=4, max_wait_ms=0.0, max_queue_rows=8)
    ready = b.start(lambda: seen.append((threading.current_thread().name, torch.is_inference_mode_enabled())))
    ready.result(timeout=10)
    assert seen == [("genplanner-batcher", True)]
    b.close(timeout_s=5)


def test_a_failing_warm_up_fails_ready_and_stops_the_worker():
    def boom():
        raise RuntimeError("cannot run")

    b = Batcher(max_batch_rows=4, max_wait_ms=0.0, max_queue_rows=8)
    ready = b.start(boom)
    with pytest.raises(RuntimeError, match="cannot run"):
        ready.result(timeout=10)
    b._thread.join(timeout=10)
    assert not b._thread.is_alive()


def test_a_guide_with_min_steps_guides_only_the_long_runs_of_a_shared_batch():
    """A guided planner (genplanner.guidance) with min_steps = 5: a 4-step and a
    6-step request share every batch, and each row ends as it would alone."""
    from genplanner.guidance import Guided
    good, bad = tiny_unet("flow", seed=7), tiny_unet("flow", seed=8)
    gate = Gate(good)  # records the planner's calls
    guided = Guided(gate, bad, 2.0, min_steps=5)
    model = loaded("flow", guided)
    b = make()
    cond_a, cond_b = cond_of(MAZES[0]), cond_of(MAZES[1])
    xa, xb = noise(2, seed=3), noise(1, seed=4)
    job_a = b.submit(model, cond_a, xa, steps=4)
    job_b = b.submit(model, cond_b, xb, steps=6)
    gate.open()
    b.start()
    res_a, res_b = job_a.future.result(timeout=20), job_b.future.result(timeout=20)
    b.close()
    assert [len(t) for t in gate.calls][:4] == [3, 3, 3, 3]  # both requests in one batch
    assert_same_answer(res_a.outputs, solo("flow", good, cond_a, xa, 4))  # too short: the planner alone
    assert_same_answer(res_b.outputs, solo("flow", guided, cond_b, xb, 6))
    assert not np.allclose(solo("flow", guided, cond_b, xb, 6), solo("flow", good, cond_b, xb, 6), atol=1e-3)
