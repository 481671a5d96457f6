"""service.planner and service.registry without HTTP: model choice, padding
and cropping, best-of-K selection, seeds."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from svc_helpers import tiny_unet, write_model

from genplanner import codec, exported
from genplanner.astar import astar, route_mask
from genplanner.metrics import evaluate_plan, path_cells
from genplanner.symmetry import dihedral
from service.batcher import Batcher, JobResult
from service.errors import ServiceError
from service.planner import Planner
from service.registry import Registry

pytestmark = pytest.mark.anyio
MAZE = codec.parse_grid(["S..#", ".#..", "..#G"])


@pytest.fixture
def planner_for():
    batchers = []

    def make(store, max_steps=50, max_samples=8):
        b = Batcher(max_batch_rows=16, max_wait_ms=0.0, max_queue_rows=64)
        b.start()
        batchers.append(b)
        return Planner(Registry.load(store), b, max_steps, max_samples)

    yield make
    for b in batchers:
        b.close()


def test_registry_picks_the_smallest_default_model_that_fits(store):
    reg = Registry.load(store)
    assert set(reg.models) == {"flow-8", "flow-16", "diff-8", "diff-16", "cnn-8", "flow-8-walls"}
    assert reg.choose("flow", 3, 4).name == "flow-8"  # not the ablation flow-8-walls
    assert reg.choose("flow", 8, 8).name == "flow-8"
    assert reg.choose("diff", 2, 9).name == "diff-16"  # rectangular: the longer side decides
    assert reg.choose("flow-8-walls", 3, 4).name == "flow-8-walls"  # by name
    assert reg.models["flow-8-walls"].public_card()["default"] is False
    assert "history" not in reg.models["flow-8"].public_card()["training"]


@pytest.mark.parametrize("model, shape, words", [
    ("flow", (17, 2), "up to 16x16 (sizes [8, 16])"),
    ("cnn", (9, 9), "up to 8x8"),
    ("flow-8", (3, 9), "plans 8x8"),
    ("gan", (3, 3), "not loaded"),
])
def test_registry_refusals_name_sizes_and_models(store, model, shape, words):
    with pytest.raises(ServiceError) as exc:
        Registry.load(store).choose(model, *shape)
    assert exc.value.status == 422 and words in exc.value.message
    assert exc.value.field == ("model" if model == "gan" else "maze")


def test_registry_refuses_a_file_that_does_not_match_its_card(store, tmp_path):
    for suffix in (".pt", ".json"):
        (tmp_path / f"flow-8{suffix}").write_bytes((store / f"flow-8{suffix}").read_bytes())
    card = (tmp_path / "flow-8.json").read_text().replace('"kind": "flow"', '"kind": "flow", "sha256": "00"')
    (tmp_path / "flow-8.json").write_text(card)
    with pytest.raises(RuntimeError, match="sha256"):
        Registry.load(tmp_path)


def test_registry_serves_a_float16_file_in_float32(tmp_path):
    """Exports store float16 weights (genplanner.exported); the service runs them as float32."""
    net = tiny_unet("flow", 5)
    write_model(tmp_path, "flow-8", "flow", 8, torch.jit.script(net))
    exported.save(torch.jit.script(net), tmp_path / "flow-8.pt")  # the same model, as export writes it
    module = Registry.load(tmp_path).models["flow-8"].module
    assert {p.dtype for p in module.parameters()} == {torch.float32}
    net.load_state_dict({k: v.half().float() for k, v in net.state_dict().items()})
    x, t, cond = torch.randn(2, 1, 8, 8), torch.rand(2), (torch.rand(2, 3, 8, 8) < 0.3).float()
    with torch.inference_mode():
        assert torch.equal(module(x, t, cond), net(x, t, cond))


def test_prepare_checks_steps_and_samples(store, planner_for):
    p = planner_for(store, max_steps=20, max_samples=4)
    assert p.prepare(MAZE).steps == 4  # the card's default_steps
    assert p.prepare(MAZE, "cnn").steps == 1
    for kwargs, field in (({"steps": 21}, "steps"), ({"model": "cnn", "steps": 3}, "steps"),
                          ({"samples": 5}, "samples")):
        with pytest.raises(ServiceError) as exc:
            p.prepare(MAZE, **kwargs)
        assert exc.value.field == field and str(list(kwargs.values())[-1]) in exc.value.message


async def test_padding_and_cropping_with_the_oracle(oracle_store, planner_for):
    """The oracle's P is every free cell, so the plan is valid and shortest."""
    p = planner_for(oracle_store)
    cases = ((["S..#", ".#..", "..#G"], "flow-8"), (["S.........", "#########.", "G........."], "flow-16"))
    for rows, model_name in cases:
        maze = codec.parse_grid(rows)
        plan = await p.run(p.prepare(maze, "flow", steps=3, samples=2, seed=1))
        assert plan.job.model.name == model_name
        assert plan.mask.shape == maze.shape and np.array_equal(plan.mask, ~maze.walls)
        m = plan.metrics
        assert m.validity and m.path_length == m.shortest_length and m.length_ratio == 1.0
        assert m.route[0] == maze.start and m.route[-1] == maze.goal
        assert plan.valid_samples == 2


async def test_best_of_k_samples_candidate_i_on_symmetry_i_of_the_padded_maze(store, planner_for):
    p = planner_for(store, max_samples=16)
    seen = []
    submit = p.batcher.submit

    def spy(model, cond, x, *args, **kw):
        seen.append(cond.clone())
        return submit(model, cond, x, *args, **kw)

    p.batcher.submit = spy
    plan = await p.run(p.prepare(MAZE, samples=10, seed=3, return_trajectory=True))
    (cond,) = seen
    padded = torch.from_numpy(MAZE.padded(8, 8).condition())
    assert cond.shape == (10, 3, 8, 8)
    for i in range(10):
        assert torch.equal(cond[i], dihedral(padded, i % 8))
    assert plan.trajectory.shape == (plan.job.steps, 3, 4)


def test_a_candidate_solved_in_its_own_symmetry_is_mapped_back_onto_the_maze(store, planner_for):
    p = planner_for(store)
    maze = codec.parse_grid(["S..#", ".#..", "..#G"])
    job = p.prepare(maze, samples=8)
    route = route_mask(astar(*[getattr(maze.padded(8, 8), f) for f in ("walls", "start", "goal")]), (8, 8))
    route = torch.from_numpy(route.astype(np.float32) * 2 - 1)
    outputs = -torch.ones(8, 8, 8)
    outputs[3] = dihedral(route, 3)  # only candidate 3 is a plan, drawn on its own symmetry (a turn:
    # not its own inverse, so mapping it back the wrong way would show)
    traj = torch.stack([torch.stack([o, o]) for o in outputs])  # (K, steps, H, W)
    plan = p.select(job, JobResult(outputs.numpy(), traj.numpy(), 0.0, 0.0))
    assert plan.valid_samples == 1 and plan.metrics.validity and plan.metrics.single_path
    assert np.array_equal(plan.mask, route.numpy()[:3, :4] > 0)
    assert np.array_equal(plan.trajectory, np.stack([route.numpy()[:3, :4]] * 2))


def test_best_of_k_prefers_valid_then_single_path_then_short(store, planner_for):
    p = planner_for(store)
    maze = codec.parse_grid(["S...", "....", "...G"])
    job = p.prepare(maze, samples=4)
    invalid = -np.ones((8, 8))
    branchy = -np.ones((8, 8))
    branchy[:3, :4] = 1  # every cell: valid, not a single path
    long = -np.ones((8, 8))
    long[0, :4] = long[:3, 0] = long[2, :4] = long[1, 3] = 1  # a loop: valid, branching
    clean = -np.ones((8, 8))
    clean[0, :4] = clean[:3, 3] = 1  # along the top, down the right: one clean path
    outputs = np.stack([invalid, branchy, long, clean]).astype(np.float32)
    # candidate i comes back in symmetry i of the padded maze (genplanner.symmetry)
    turned = np.stack([dihedral(torch.from_numpy(o), k).numpy() for k, o in enumerate(outputs)])
    plan = p.select(job, JobResult(turned, None, 0.0, 0.0))
    assert plan.valid_samples == 3
    assert plan.metrics.single_path and plan.metrics.path_length == 5
    assert plan.metrics == evaluate_plan(maze, clean[:3, :4])
    assert plan.chosen == 3 and plan.candidates is None  # candidates only when asked


def test_every_candidate_comes_back_scored_when_asked(store, planner_for):
    p = planner_for(store)
    maze = codec.parse_grid(["S...", "....", "...G"])
    job = p.prepare(maze, samples=3, return_candidates=True)
    outputs = -np.ones((3, 8, 8), dtype=np.float32)
    outputs[1, :3, :4] = 1  # every cell: valid, branching
    outputs[2, 0, :4] = outputs[2, :3, 3] = 1  # one clean path
    turned = np.stack([dihedral(torch.from_numpy(o), k).numpy() for k, o in enumerate(outputs)])
    plan = p.select(job, JobResult(turned, None, 0.0, 0.0))
    assert plan.chosen == 2 and len(plan.candidates) == 3
    for cand, out in zip(plan.candidates, outputs):
        assert np.array_equal(cand.mask, path_cells(maze, out[:3, :4]))
        assert cand.metrics == evaluate_plan(maze, out[:3, :4])
    assert np.array_equal(plan.candidates[plan.chosen].mask, plan.mask)


async def test_same_seed_same_answer_and_seeds_differ(store, planner_for):
    p = planner_for(store)
    a = await p.run(p.prepare(MAZE, "diff", steps=3, samples=3, seed=11))
    b = await p.run(p.prepare(MAZE, "diff", steps=3, samples=3, seed=11))
    c = await p.run(p.prepare(MAZE, "diff", steps=3, samples=3, seed=12))
    assert np.array_equal(a.mask, b.mask) and a.metrics == b.metrics
    assert p.prepare(MAZE).seed != p.prepare(MAZE).seed  # drawn when not given
    assert c.job.seed == 12


def test_a_model_that_serves_padded_mazes_takes_those_and_the_default_keeps_full_ones():
    from service.registry import LoadedModel, Registry
    unet = {"model": {"channel_mults": [1, 2, 4, 8]}}
    table1 = LoadedModel("flow-32", "flow", 32, {"config": unet}, module=None)
    padded = LoadedModel("flow-32-all", "flow", 32, {"config": unet, "default": False, "serves": "padded"}, None)
    small = LoadedModel("flow-16", "flow", 16, {"config": unet}, module=None)
    reg = Registry([table1, padded, small])
    assert reg.choose("flow", 32, 32).name == "flow-32"
    assert [reg.choose("flow", *s).name for s in ((9, 30), (32, 17), (20, 20))] == ["flow-32-all"] * 3
    assert reg.choose("flow", 16, 16).name == "flow-16" and reg.choose("flow", 12, 16).name == "flow-16"
    assert reg.choose("flow-32-all", 32, 32).name == "flow-32-all"  # by name, any shape
    no_padded = Registry([table1, small])
    assert no_padded.choose("flow", 9, 30).name == "flow-32"
