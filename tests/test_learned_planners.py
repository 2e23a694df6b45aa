"""The learned planners: registry, conformance suite with the shipped weights, one forward pass for K rovers."""

from __future__ import annotations

import pickle
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import planners
import terrain
from learned.models import MODELS, PLANNER_MODULE
from learned.planners import PLANNER_CLASSES, AStarLearnedMapPlanner
from learned.weights import WeightsError
from planners.plan import Status
from planners.testing import parametrize_with_checks
from terrain import path_cost, path_violation

LEARNED = sorted(MODELS)


def test_registered_through_entry_points_with_their_tags():
    infos = planners.available()
    for name in LEARNED:
        assert not infos[name].error, infos[name].error
        assert infos[name].source.startswith("plugin")
        assert {"learned", "batched", "needs_weights"} <= infos[name].tags


def test_pyproject_entry_points_are_the_model_table():
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    declared = pyproject["project"]["entry-points"]["roverbench.planners"]
    expected = {model.id: model.entry_point for model in MODELS.values()}
    expected[AStarLearnedMapPlanner.name] = f"{PLANNER_MODULE}:{AStarLearnedMapPlanner.__name__}"
    lines = "\n".join(f'{name} = "{target}"' for name, target in expected.items())
    assert declared == expected, f"pyproject.toml's roverbench.planners entry points must be, one per learned model:\n{lines}"


def test_each_model_row_makes_a_planner_class_that_pickles_by_name():
    for model in MODELS.values():
        cls = planners.planner_class(model.id)
        assert cls is PLANNER_CLASSES[model.id]
        assert (cls.__module__, cls.__qualname__) == tuple(model.entry_point.split(":"))
        assert (cls.name, cls.model, cls.description) == (model.id, model.id, model.description)
        planner = planners.make(model.id, device="cpu", max_steps=7)
        copy = pickle.loads(pickle.dumps(planner))
        assert type(copy) is cls and copy.get_params() == planner.get_params()


def test_listing_planners_does_not_import_torch():
    code = "import sys, planners; planners.available(); planners.make('dbcnn'); assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


@parametrize_with_checks([planners.make(name, device="cpu") for name in LEARNED])
def test_conformance_with_shipped_weights(planner, check):
    check(planner)


def _queries(world, count, seed):
    rng = np.random.default_rng(seed)
    free = np.argwhere(world.free)
    picked = free[rng.choice(len(free), size=count + 1, replace=False)]
    return tuple(int(v) for v in picked[0]), picked[1:]


def test_one_forward_pass_serves_every_rover():
    planner = planners.make("dbcnn-coord", device="cpu")
    world = terrain.make("grid-rects-v1", size=32, seed=4)
    goal, starts = _queries(world, 50, seed=1)
    planner.plan(world, goal, starts[:1])  # load the weights
    network = next(iter(planner._networks.values()))[0]
    calls = []
    handle = network.register_forward_hook(lambda *args: calls.append(1))
    try:
        plan = planner.plan(world, goal, starts)
    finally:
        handle.remove()
    assert len(calls) == 1 and len(plan) == 50
    assert plan.setup_seconds > 0 and plan.device == "cpu"
    for rover in plan.rovers:
        assert rover.status in {Status.SOLVED, Status.COLLISION, Status.LOOP, Status.STEP_LIMIT}
        if rover.solved:
            assert path_violation(world.cost, rover.path) is None
            assert rover.cost == pytest.approx(path_cost(world.cost, rover.path), rel=1e-9)
        else:
            assert rover.message and np.isinf(rover.cost)


def test_value_map_is_the_max_of_q():
    planner = planners.make("vin", device="cpu")
    world = terrain.make("grid-rects-v1", size=20, seed=2)
    goal, _ = _queries(world, 1, seed=0)
    q = planner.q_values(world, goal)
    assert q.shape == (8, 20, 20)
    np.testing.assert_array_equal(planner.value_map(world, goal), q.max(axis=0))


def test_vin_iterations_change_the_recurrence_and_survive_pickling():
    """``iterations`` sets K at inference; the trained K gives the default Q exactly, and the setting crosses processes."""
    world = terrain.make("grid-rects-v1", size=24, seed=4)
    goal, _ = _queries(world, 1, seed=1)
    default = planners.make("vin", device="cpu")
    trained_k = default._network(world).config.vin_iterations
    np.testing.assert_array_equal(planners.make("vin", device="cpu", iterations=trained_k).q_values(world, goal), default.q_values(world, goal))
    short = planners.make("vin", device="cpu", iterations=np.int64(3))
    assert short.get_params()["iterations"] == 3 and short._network(world).config.vin_iterations == 3
    assert planners.spec("vin", iterations=np.int64(3)).label == "vin:iterations=3"
    q_short = short.q_values(world, goal)
    assert not np.allclose(q_short, default.q_values(world, goal))
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(short)).q_values(world, goal), q_short)
    for bad in (0, -1, True, 2.5):
        with pytest.raises(ValueError, match="iterations"):
            planners.make("vin", iterations=bad)
    assert "iterations" not in planners.make("dbcnn").get_params()


def test_step_limit_and_bad_hyperparameters():
    world = terrain.make("grid-rects-v1", size=24, seed=9)
    goal, starts = _queries(world, 10, seed=3)
    plan = planners.make("dbcnn-coord", device="cpu", max_steps=1).plan(world, goal, starts)
    far = [r for r in plan.rovers if max(abs(r.start[0] - goal[0]), abs(r.start[1] - goal[1])) > 1]
    assert far and all(r.status in {Status.STEP_LIMIT, Status.COLLISION, Status.LOOP} for r in far)
    # refused when built, before any map is seen
    with pytest.raises(ValueError, match="max_steps"):
        planners.make("dbcnn", max_steps=-2)
    with pytest.raises(WeightsError, match="neither a shipped name"):
        planners.make("resnet", weights="missing-weights")
    with pytest.raises(ValueError, match="device 'tpu9'"):
        planners.make("dcnn", device="tpu9")


def test_auto_weights_follow_the_map_kind():
    """On a Mars image (2 channels, cell_px 4) the shipped Mars weights are picked; a map no weights fit says how to train."""
    mars = terrain.make("mars-synth-v1", size=64, seed=1, max_slope_deg=10.0)
    goal, starts = _queries(mars, 5, seed=0)
    for name in LEARNED:
        planner = planners.make(name, device="cpu")
        assert planner.q_values(mars, goal).shape == (8, 16, 16)
        plan = planner.plan(mars, goal, starts)
        assert all(r.status is not Status.INVALID for r in plan.rovers)
        for rover in plan.rovers:
            if rover.solved:
                assert path_violation(mars.cost, rover.path) is None
    coarse = terrain.Terrain(np.ones((8, 8)), np.zeros((1, 16, 16), dtype=np.float32), cell_px=2)  # no weights for 2-px cells
    for name in LEARNED:
        with pytest.raises(WeightsError, match="compare train"):
            planners.make(name, device="cpu").plan(coarse, (0, 0), [(7, 7)])
