"""Self-consistent one-step rows (training.onestep): the t = 1 call is scored
against the shortest route its own estimate favours, not A*'s tie-break, and
the training loop's --onestep rows."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from genplanner.astar import astar, route_mask
from genplanner.nn.unet import UNet, UNetConfig
from training.data import ensure_dataset
from training.evaluate import train_data_note
from training.onestep import failing_rows, onestep_loss
from training.predict import conditions
from training.train import TrainConfig, onestep_rows, onpolicy_rows, train, trains_only_t1
from tiny_run import TINY_DATA, tiny_run

# an open 4x4 room from corner to corner: twenty shortest routes
ROOM = torch.zeros(1, 3, 4, 4)
ROOM[0, 1, 0, 0] = ROOM[0, 2, 3, 3] = 1
ALONG_BOTTOM = [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3)]  # A*'s own tie-break
ALONG_TOP = [(0, 0), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3), (3, 3)]


def _mask(route):
    return torch.from_numpy(route_mask(route, (4, 4)).astype(np.float32) * 2 - 1)[None, None]


class Fixed(torch.nn.Module):
    """A 'net' whose one-step plan x̂_0 = x_1 - v is always ``plan``."""
    self_cond = False

    def __init__(self, plan):
        super().__init__()
        self.plan = plan

    def forward(self, x, t, cond):
        assert torch.all(t == 1) and cond.shape[1] == 3
        return x - self.plan


def test_a_net_committed_to_any_shortest_route_has_no_loss():
    assert astar(np.zeros((4, 4), bool), (0, 0), (3, 3)) == ALONG_BOTTOM
    net = Fixed(_mask(ALONG_TOP))
    assert float(onestep_loss(net, ROOM, torch.Generator().manual_seed(0))) < 1e-10
    # scored against A*'s own route instead, the same plan would be 10 cells of 16 wrong
    wrong = float(torch.nn.functional.mse_loss(_mask(ALONG_TOP), _mask(ALONG_BOTTOM)))
    assert wrong == pytest.approx(10 * 4 / 16)


def test_a_hedging_net_is_taught_the_route_it_leans_to():
    # between two routes, a little nearer the top one: the target is the top route, not A*'s
    lean = 0.55 * (_mask(ALONG_TOP) + 1) / 2 + 0.45 * (_mask(ALONG_BOTTOM) + 1) / 2
    plan = lean * 2 - 1
    loss = float(onestep_loss(Fixed(plan), ROOM, torch.Generator().manual_seed(0)))
    assert loss == pytest.approx(float(torch.nn.functional.mse_loss(plan, _mask(ALONG_TOP))), rel=1e-5)


def test_the_hinge_loss_charges_only_the_cells_short_of_their_target():
    top = _mask(ALONG_TOP)
    # past the target on the right side everywhere: no hinge loss, some MSE
    bold = Fixed(top * 3)
    g = torch.Generator().manual_seed(0)
    assert float(onestep_loss(bold, ROOM, g, loss="hinge")) == 0.0
    assert float(onestep_loss(bold, ROOM, g, loss="mse")) == pytest.approx(4.0)
    # short of it by 0.5 on every cell: hinge and MSE agree
    timid = Fixed(top * 0.5)
    assert float(onestep_loss(timid, ROOM, g, loss="hinge")) == pytest.approx(0.25)
    assert float(onestep_loss(timid, ROOM, g, loss="mse")) == pytest.approx(0.25)
    # one route cell on the wrong side (x = -0.2, target +1) and the rest past target
    plan = top * 2
    plan[0, 0, 0, 1] = -0.2
    loss = float(onestep_loss(Fixed(plan), ROOM, g, loss="hinge"))
    assert loss > 0  # the target is still a shortest route (the top one or one beside it)
    with pytest.raises(ValueError, match="one-step loss"):
        onestep_loss(bold, ROOM, g, loss="l1")


@pytest.mark.parametrize("self_cond", [False, True])
def test_the_loss_trains_a_real_net(tmp_path, self_cond):
    d = ensure_dataset(TINY_DATA, tmp_path, workers=1)["train"]
    torch.manual_seed(0)
    net = UNet(UNetConfig(base_channels=8, channel_mults=(1, 2), res_blocks=1, attn_levels=(), self_cond=self_cond))
    loss = onestep_loss(net, conditions(d, slice(0, 4)), torch.Generator().manual_seed(1))
    assert torch.isfinite(loss) and loss.requires_grad
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
    with pytest.raises(ValueError):
        onestep_loss(net, torch.zeros(2, 4, 8, 8), torch.Generator())


def test_config_checks_and_rows():
    tc = TrainConfig(kind="flow", onpolicy_fraction=0.5, onestep_fraction=0.25, batch_size=32)
    assert (onpolicy_rows(tc, 32), onestep_rows(tc, 32)) == (16, 8)
    assert onestep_rows(TrainConfig(kind="flow"), 32) == 0
    assert onestep_rows(TrainConfig(kind="flow", onestep_fraction=1.0), 32) == 32
    for bad in (dict(kind="diff", onestep_fraction=0.5), dict(kind="flow", onestep_fraction=-0.1),
                dict(kind="flow", onestep_fraction=0.6, onpolicy_fraction=0.5),
                dict(kind="flow", onestep_loss="hinge"), dict(kind="flow", onestep_fraction=1.0, onestep_loss="l1")):
        with pytest.raises(ValueError):
            TrainConfig(**bad)


def test_a_onestep_run_trains_records_itself_and_differs(tmp_path):
    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    one = train(tiny_run("flow", steps=3, onestep_fraction=0.5), tmp_path / "one", data_dir, progress=False)
    off = train(tiny_run("flow", steps=3), tmp_path / "off", data_dir, progress=False)
    saved = torch.load(tmp_path / "one" / "last.pt", weights_only=True)
    assert saved["config"]["train"]["onestep_fraction"] == 0.5
    a, b = one.model.state_dict(), off.model.state_dict()
    assert any(not torch.equal(a[k], b[k]) for k in a)
    assert "one-step" in train_data_note({"config": {"data": saved["config"]["data"], "train": saved["config"]["train"]}})
    # all three kinds of rows in one batch, and every row one-step
    mixed = train(tiny_run("flow", steps=2, onpolicy_fraction=0.5, onestep_fraction=0.25),
                  tmp_path / "mixed", data_dir, progress=False)
    allone = train(tiny_run("flow", steps=2, onestep_fraction=1.0), tmp_path / "all", data_dir, progress=False)
    hinge = train(tiny_run("flow", steps=2, onestep_fraction=1.0, onestep_loss="hinge"), tmp_path / "hinge",
                  data_dir, progress=False)
    assert mixed.step == 2 and allone.step == 2 and hinge.step == 2
    assert torch.load(tmp_path / "hinge" / "last.pt", weights_only=True)["config"]["train"]["onestep_loss"] == "hinge"
    a, b = allone.model.state_dict(), hinge.model.state_dict()
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_a_mixed_onestep_run_under_ddp_is_refused(tmp_path, monkeypatch):
    import training.train as tt
    monkeypatch.setattr(tt, "_ddp_setup", lambda: (0, 2))
    with pytest.raises(ValueError, match="one process"):
        train(tiny_run("flow", steps=1, onestep_fraction=0.5), tmp_path / "r", tmp_path / "data", progress=False)


def test_trains_only_t1():
    assert trains_only_t1(TrainConfig(kind="flow", onestep_fraction=1.0))
    assert trains_only_t1(TrainConfig(kind="flow", t1_fraction=1.0))
    assert trains_only_t1(TrainConfig(kind="flow", onestep_fraction=0.5, t1_fraction=1.0))
    for not_only in (dict(), dict(onestep_fraction=0.5), dict(t1_fraction=0.5),
                     dict(onestep_fraction=0.5, onpolicy_fraction=0.5), dict(t1_fraction=1.0, onpolicy_fraction=0.5)):
        assert not trains_only_t1(TrainConfig(kind="flow", **not_only))


def test_a_one_step_net_exports_as_one_and_is_served_by_name_only(tmp_path):
    from service.errors import ServiceError
    from service.planner import Planner
    from service.registry import Registry
    from genplanner import codec
    from training.export import export

    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    train(tiny_run("flow", steps=2, onestep_fraction=1.0), tmp_path / "one", data_dir, progress=False)
    train(tiny_run("flow", steps=2), tmp_path / "plain", data_dir, progress=False)
    store = tmp_path / "store"
    export(tmp_path / "plain" / "last.pt", store, data_dir, name="flow-8", eval_mazes=2)
    export(tmp_path / "one" / "last.pt", store, data_dir, name="flow-8-1step", eval_mazes=2)
    card = Registry.load(store).models["flow-8-1step"].card
    assert card["one_step"] is True and card["default_steps"] == card["max_steps"] == 1
    assert card["eval"]["steps"] == 1
    plain = Registry.load(store).models["flow-8"].card
    assert "one_step" not in plain and plain["default_steps"] == 10
    reg = Registry.load(store)
    assert reg.choose("flow", 8, 8).name == "flow-8"  # never the default
    assert reg.models["flow-8-1step"].public_card()["default"] is False
    planner = Planner(reg, batcher=None, max_steps=50, max_samples=8)
    maze = codec.parse_grid(["S..#", ".#..", "..#G"])
    job = planner.prepare(maze, model="flow-8-1step")
    assert job.model.name == "flow-8-1step" and job.steps == 1
    with pytest.raises(ServiceError) as err:
        planner.prepare(maze, model="flow-8-1step", steps=2)
    assert err.value.status == 422 and "1..1" in str(err.value)


class NoiseFollowing(torch.nn.Module):
    """A 'net' whose one-step plan x̂_0 = base + gain * x_1 follows its noise."""
    self_cond = False

    def __init__(self, base, gain):
        super().__init__()
        self.base, self.gain = base, gain

    def forward(self, x, t, cond):
        return x - (self.base + self.gain * x)


def _refused_kept_and_noted(field, good, bad_configs, in_note, not_in_plain_note):
    """TrainConfig refuses each of bad_configs naming ``field``, keeps ``good``,
    and the table note names it (and says nothing of it without it)."""
    for bad in bad_configs:
        with pytest.raises(ValueError, match=field):
            TrainConfig(**bad)
    assert getattr(TrainConfig(kind="flow", onestep_fraction=1.0, **{field: good}), field) == good
    data = {"size": 4, "n_train": 8, "n_eval": 4, "min_length": 1, "density": [0.3, 0.3], "seed": 0}
    note = train_data_note({"config": {"data": data, "train": {"onestep_fraction": 1.0, field: good}}})
    assert in_note in note
    assert not_in_plain_note not in train_data_note({"config": {"data": data, "train": {"onestep_fraction": 1.0}}})


def _room_plans():
    """Two copies of ROOM: one plan committed to the top route, one with a stub off it."""
    clean = _mask(ALONG_TOP)
    stub = clean.clone()
    stub[0, 0, 1, 2] = 1  # a cell beside the route: a spur, so not single-path
    return ROOM.repeat(2, 1, 1, 1), torch.cat([clean, stub])


def _bad_weights_refused(name, in_note, not_in_plain_note):
    """onestep_loss refuses a weight ``name`` below 1, a bool, a string or NaN; TrainConfig
    refuses ``onestep_<name>`` without one-step rows or below 1, keeps 3, and notes it."""
    cond, plans = _room_plans()
    for bad in (0.5, 0, -2, True, "3", float("nan")):
        with pytest.raises(ValueError, match=name):
            onestep_loss(Fixed(plans), cond, torch.Generator(), **{name: bad})
    field = f"onestep_{name}"
    _refused_kept_and_noted(field, 3.0, [dict(kind="flow", **{field: 3.0}),
                                         dict(kind="flow", onestep_fraction=1.0, **{field: 0.9})],
                            in_note, not_in_plain_note)


def _plan_grads(plans, cond, **kw):
    """The gradient of the hinge one-step loss with respect to the plans x̂_0 themselves."""
    plan = plans.clone().requires_grad_(True)

    class Leaf(torch.nn.Module):
        self_cond = False

        def forward(self, x, t, c):
            return x - plan

    onestep_loss(Leaf(), cond, torch.Generator().manual_seed(0), loss="hinge", **kw).backward()
    return plan.grad


def test_failing_rows_are_the_plans_that_are_not_single_path():
    cond, plans = _room_plans()
    assert failing_rows(cond, plans).tolist() == [0.0, 1.0]
    broken = _mask(ALONG_TOP)
    broken[0, 0, 0, 2] = -1  # a gap: no route at all
    assert failing_rows(ROOM, broken).tolist() == [1.0]
    assert failing_rows(ROOM, _mask(ALONG_BOTTOM)).tolist() == [0.0]  # any shortest route passes


def test_a_fail_weight_weights_the_failing_rows_losses():
    cond, plans = _room_plans()
    net = Fixed(plans)
    # the clean row has no loss; the stub row's is one cell of 16 at (1 + 1)² in both losses
    for loss in ("mse", "hinge"):
        plain = float(onestep_loss(net, cond, torch.Generator().manual_seed(0), loss=loss))
        assert plain == pytest.approx((0 + 4 / 16) / 2)
        assert float(onestep_loss(net, cond, torch.Generator().manual_seed(0), loss=loss,
                                  fail_weight=1.0)) == pytest.approx(plain)
        for w in (3, 10.0):
            weighted = float(onestep_loss(net, cond, torch.Generator().manual_seed(0), loss=loss, fail_weight=w))
            assert weighted == pytest.approx(w * 4 / 16 / (1 + w))
    # all rows passing: weights cancel, the loss is the plain mean
    clean = torch.cat([_mask(ALONG_TOP), _mask(ALONG_BOTTOM)])
    net = NoiseFollowing(clean * 0.5, 0.0)  # x̂_0 = ±0.5: single-path, but short of the hinge's margin
    plain = float(onestep_loss(net, cond, torch.Generator().manual_seed(0), loss="hinge"))
    assert plain > 0
    assert float(onestep_loss(net, cond, torch.Generator().manual_seed(0), loss="hinge",
                              fail_weight=5)) == pytest.approx(plain)


def test_a_fail_weight_gives_no_gradient_through_the_weights_and_bad_weights_are_refused():
    cond, plans = _room_plans()
    plain, weighted = _plan_grads(plans, cond), _plan_grads(plans, cond, fail_weight=4)
    # the stub row's share goes from 1/2 to 4/5; nothing flows through the weights themselves
    assert float(weighted[0].abs().max()) < 1e-6 and float(plain[1].abs().max()) > 0
    assert torch.allclose(weighted[1], plain[1] * (4 / 5) / (1 / 2))
    _bad_weights_refused("fail_weight", "not single-path weighted ×3", "weighted")


def test_a_fail_weight_run_saves_it_in_its_config(tmp_path):
    data_dir = tmp_path / "data"
    ensure_dataset(TINY_DATA, data_dir, workers=1)
    run = tiny_run("flow", steps=2, onestep_fraction=1.0, onestep_loss="hinge", onestep_fail_weight=4.0)
    st = train(run, tmp_path / "fw", data_dir, progress=False)
    assert st.step == 2
    saved = torch.load(tmp_path / "fw" / "last.pt", weights_only=False)
    assert saved["config"]["train"]["onestep_fail_weight"] == 4.0
