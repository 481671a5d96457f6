"""On-policy rows (training.onpolicy): the sampler's own states, the
belief-consistent shortest-route targets, the velocity that points at them,
and the training loop's --onpolicy rows."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from genplanner import selfcond
from genplanner.astar import astar, route_mask
from genplanner.maze import Maze
from genplanner.metrics import evaluate_plan
from genplanner.nn.unet import UNet, UNetConfig
from genplanner.samplers import sample
from training.data import ensure_dataset
from training.evaluate import train_data_note
from training.onpolicy import belief_targets, onpolicy_loss, rollout, velocity_target
from training.predict import conditions
from training.train import TrainConfig, onpolicy_rows, train
from tiny_run import TINY_DATA, tiny_run


def tiny_net(self_cond=True, seed=0):
    torch.manual_seed(seed)
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(), self_cond=self_cond)).eval()
    with torch.no_grad():
        net.head.weight.normal_(0, 0.1)
    return net


@pytest.fixture(scope="module")
def mazes(tmp_path_factory):
    d = ensure_dataset(TINY_DATA, tmp_path_factory.mktemp("data"), workers=1)["train"]
    return d


@pytest.mark.parametrize("self_cond", [False, True])
@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_rollout_reaches_the_samplers_own_state(mazes, self_cond, k):
    net = tiny_net(self_cond)
    cond = conditions(mazes, slice(0, 4))
    x1 = torch.randn(4, 1, 8, 8, generator=torch.Generator().manual_seed(2))
    x_t, t, prev = rollout(net, cond, x1, k, 6)
    assert torch.allclose(t, torch.full((4,), 1 - k / 6))
    if k == 0:
        assert prev is None and torch.equal(x_t, x1)
        return
    # the state after k steps of a 6-step run = a k-step run's output on the same first times
    with torch.no_grad():
        x = x1.clone()
        p = None
        from genplanner.samplers import euler_schedule, euler_step
        sched = euler_schedule(6)
        for i in range(k):
            x, p = euler_step(net, x, selfcond.input_for(net, cond, p), sched[i].expand(4), sched[i + 1].expand(4))
    torch.testing.assert_close(x_t, x)
    torch.testing.assert_close(prev, p)


def test_rollout_refuses_a_step_outside_the_run():
    with pytest.raises(ValueError):
        rollout(tiny_net(), torch.zeros(1, 3, 8, 8), torch.zeros(1, 1, 8, 8), 6, 6)


def test_belief_targets_are_shortest_routes_that_follow_the_belief(mazes):
    cond = conditions(mazes, slice(0, 8))
    plain = belief_targets(cond, None)
    for i in range(8):
        maze = Maze.from_masks(mazes["walls"][i], mazes["start"][i], mazes["goal"][i])
        route = astar(maze.walls, maze.start, maze.goal)
        assert np.array_equal(plain[i, 0].numpy() > 0, route_mask(route, maze.shape))  # A*'s own tie-break
        m = evaluate_plan(maze, plain[i, 0].numpy(), int(mazes["length"][i]))
        assert m.validity and m.length_ratio == 1.0
    # an open room: the belief chooses which of its many shortest routes is the target
    cond = torch.zeros(1, 3, 4, 4)
    cond[0, 1, 0, 0] = cond[0, 2, 3, 3] = 1
    along_bottom = [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3)]
    belief = torch.from_numpy(np.where(route_mask(along_bottom, (4, 4)), 0.6, -0.8)[None, None]).float()
    target = belief_targets(cond, belief)
    assert np.array_equal(target[0, 0].numpy() > 0, route_mask(along_bottom, (4, 4)))
    assert set(np.unique(target.numpy())) == {-1.0, 1.0}


def test_belief_targets_refuse_a_maze_without_route():
    cond = torch.zeros(1, 3, 3, 3)
    cond[0, 0, 1, :] = 1  # a wall across the room
    cond[0, 1, 0, 0] = cond[0, 2, 2, 2] = 1
    with pytest.raises(ValueError, match="no start-goal route"):
        belief_targets(cond, None)


def test_velocity_target_lands_an_euler_step_on_the_target():
    g = torch.Generator().manual_seed(0)
    x_t, x0 = torch.randn(3, 1, 5, 5, generator=g), torch.sign(torch.randn(3, 1, 5, 5, generator=g))
    t = torch.tensor([1.0, 0.5, 0.1])
    v = velocity_target(x_t, x0, t)
    torch.testing.assert_close(x_t - t.reshape(-1, 1, 1, 1) * v, x0)  # x̂_0 = x0 (eq. 7)
    x1 = torch.randn(3, 1, 5, 5, generator=g)
    on_line = (1 - t.reshape(-1, 1, 1, 1)) * x0 + t.reshape(-1, 1, 1, 1) * x1
    torch.testing.assert_close(velocity_target(on_line, x0, t), x1 - x0)  # the flow's own target there
    with pytest.raises(ValueError):
        velocity_target(x_t, x0, torch.tensor([1.0, 0.0, 0.5]))


@pytest.mark.parametrize("space", ["velocity", "x0"])
def test_loss_is_finite_trains_and_x0_space_is_t_squared_times_velocity(mazes, space):
    net = tiny_net()
    cond = conditions(mazes, slice(0, 6))
    loss = onpolicy_loss(net, net, cond, torch.Generator().manual_seed(1), steps=5, k=3, space=space)
    assert torch.isfinite(loss) and loss.requires_grad
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
    v = onpolicy_loss(net, net, cond, torch.Generator().manual_seed(1), steps=5, k=3, space="velocity")
    x0 = onpolicy_loss(net, net, cond, torch.Generator().manual_seed(1), steps=5, k=3, space="x0")
    assert x0.item() == pytest.approx(v.item() * (1 - 3 / 5) ** 2, rel=1e-4)
    with pytest.raises(ValueError):
        onpolicy_loss(net, net, cond, torch.Generator(), space="l1")


def test_a_net_that_already_follows_the_target_has_no_loss():
    # v(x, t) = (x - x0*) / t with x0* the maze's only route: on-policy loss 0
    cond = torch.zeros(2, 3, 1, 5)
    cond[:, 1, 0, 0] = cond[:, 2, 0, 4] = 1
    x0 = torch.ones(2, 1, 1, 5)
    oracle = lambda x, t, c: (x - x0) / t.reshape(-1, 1, 1, 1)  # noqa: E731
    for k in range(4):
        loss = onpolicy_loss(oracle, oracle, cond, torch.Generator().manual_seed(k), steps=4, k=k, self_cond=False)
        assert float(loss) < 1e-10


def test_config_checks_and_rows():
    assert onpolicy_rows(TrainConfig(kind="flow", onpolicy_fraction=0.5, batch_size=32), 32) == 16
    assert onpolicy_rows(TrainConfig(kind="flow"), 32) == 0
    for bad in (dict(kind="diff", onpolicy_fraction=0.5), dict(kind="flow", onpolicy_fraction=1.5),
                dict(kind="flow", onpolicy_loss="l1")):
        with pytest.raises(ValueError):
            TrainConfig(**bad)


def test_an_onpolicy_run_trains_records_itself_and_differs(tmp_path):
    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    on = train(tiny_run("flow", steps=3, onpolicy_fraction=0.5, onpolicy_loss="x0"),
               tmp_path / "on", data_dir, progress=False)
    off = train(tiny_run("flow", steps=3), tmp_path / "off", data_dir, progress=False)
    assert on.step == 3
    saved = torch.load(tmp_path / "on" / "last.pt", weights_only=True)
    assert saved["config"]["train"]["onpolicy_fraction"] == 0.5 and saved["config"]["train"]["onpolicy_loss"] == "x0"
    a, b = on.model.state_dict(), off.model.state_dict()
    assert any(not torch.equal(a[k], b[k]) for k in a)
    card = {"config": {"data": saved["config"]["data"], "train": saved["config"]["train"]}}
    assert "sampler's own states" in train_data_note(card)
    # every row on-policy works too (no standard rows left)
    allon = train(tiny_run("flow", steps=2, onpolicy_fraction=1.0), tmp_path / "all", data_dir, progress=False)
    assert allon.step == 2


def test_fraction_zero_is_the_old_loop_bit_for_bit(tmp_path):
    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    a = train(tiny_run("flow", steps=3), tmp_path / "a", data_dir, progress=False)
    b = train(tiny_run("flow", steps=3, onpolicy_fraction=0.0), tmp_path / "b", data_dir, progress=False)
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_sampling_unchanged_by_the_module(mazes):
    # rollout must not touch the sampler's generator-free path: same output as sample()
    net = tiny_net(False)
    cond = conditions(mazes, slice(0, 2))
    x1 = torch.randn(2, 1, 8, 8, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        out, _ = sample("flow", net, cond, 3, x=x1.clone())
    x_t, t, prev = rollout(net, cond, x1, 2, 3)
    with torch.no_grad():
        last = x_t + (0 - t.reshape(-1, 1, 1, 1)) * net(x_t, t, cond)
    torch.testing.assert_close(last, out)


def test_an_onpolicy_run_under_ddp_is_refused(tmp_path, monkeypatch):
    import training.train as tt
    monkeypatch.setattr(tt, "_ddp_setup", lambda: (0, 2))
    with pytest.raises(ValueError, match="one process"):
        train(tiny_run("flow", steps=1, onpolicy_fraction=0.5), tmp_path / "r", tmp_path / "data", progress=False)
