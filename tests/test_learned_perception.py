"""Learned perception: its loss, its estimate, planning on it and driving the plan on the true map, its planner."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

import planners
import terrain
from learned.datasets import build_dataset, open_dataset, preset
from learned.perception import costs_from_output, perception_loss, score_estimate
from learned.planners import AStarLearnedMapPlanner, drive
from learned.training import TrainConfig, TrainingError, train
from learned.trainset import from_dataset
from learned.weights import WeightsError
from planners.dijkstra import cost_to_go
from planners.plan import CODE, RoverBatch, Status
from terrain import Terrain
from terrain.moves import ACTION_NAMES, path_cost


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    directory = tmp_path_factory.mktemp("data") / "tiny-grid16"
    build_dataset(preset("tiny-grid16"), directory, workers=1, preset_name="tiny-grid16")
    return directory


@pytest.fixture(scope="module")
def trained(tiny, tmp_path_factory):
    """Perception weights for 16x16 grid maps (one image channel, cell_px 1), from a few epochs on tiny-grid16."""
    out = tmp_path_factory.mktemp("perception")
    config = TrainConfig("perception", epochs=12, batch_size=8, lr=1e-2, threads=1, eval_maps=8, validation=0.0)
    sidecar = train(config, tiny, out, plot=False)
    return out / "weights.safetensors", sidecar, json.loads((out / "metrics.json").read_text())


def test_loss_is_obstacle_cross_entropy_plus_log_cost_error_on_free_cells():
    rng = np.random.default_rng(0)
    output = rng.normal(size=(2, 2, 3, 4))
    cost = rng.uniform(1, 5, size=(2, 3, 4))
    cost[0, 1, 2] = cost[1, 0, 0] = np.inf
    obstacle = ~np.isfinite(cost)
    p = 1 / (1 + np.exp(-output[:, 0]))
    cross_entropy = -np.mean(np.where(obstacle, np.log(p), np.log(1 - p)))
    squared = np.mean((output[:, 1][~obstacle] - np.log(cost[~obstacle])) ** 2)
    loss = perception_loss(torch.from_numpy(output), torch.from_numpy(cost))
    assert float(loss) == pytest.approx(cross_entropy + squared, rel=1e-9)


def test_estimate_blocks_positive_logits_and_never_costs_below_one():
    output = np.array([[[[0.3, -2.0, -0.1]], [[5.0, np.log(2.5), -3.0]]]])  # (1, 2, 1, 3)
    np.testing.assert_array_equal(costs_from_output(output), [[[np.inf, 2.5, 1.0]]])
    p = 1 / (1 + np.exp(-output[0, 0, 0]))  # with a higher threshold the first cell is free, and doubt costs extra:
    doubt = np.array([max(p[0], p[1]), max(p), max(p[1], p[2])])  # a cell's own p or its neighbour's, whichever is larger
    expected = np.maximum(1.0, np.exp(output[0, 1, 0])) * (1 + 3.0 * doubt)
    np.testing.assert_allclose(costs_from_output(output, threshold=0.6, risk=3.0)[0, 0], expected, rtol=1e-12)
    with pytest.raises(ValueError, match="threshold"):
        costs_from_output(output, threshold=1.0)


def test_risk_keeps_a_plan_from_cutting_the_corner_of_a_doubtful_cell():
    # 2 x 2: start top left, goal bottom right; the top right cell is free on the estimate but 30 % an obstacle,
    # and the diagonal move the goal invites passes beside it (the move rule needs both side cells free)
    logits = np.zeros((1, 2, 2, 2))  # log cost 0: every free cell costs 1
    logits[0, 0] = -30.0
    logits[0, 0, 0, 1] = np.log(0.3 / 0.7)
    careful = costs_from_output(logits, threshold=0.5, risk=16.0)[0]
    # the doubtful cell's four-neighbours share its doubt; the cell diagonal to it keeps its own (about 0)
    np.testing.assert_allclose(careful, [[1 + 16 * 0.3] * 2, [1.0, 1 + 16 * 0.3]], rtol=1e-9)
    goal = (1, 1)
    heedless = cost_to_go(Terrain(costs_from_output(logits, threshold=0.5)[0]), goal).canonical_action[0, 0]
    wary = cost_to_go(Terrain(careful), goal).canonical_action[0, 0]
    assert ACTION_NAMES[heedless] == "SE"  # cuts the corner of the doubtful cell...
    assert ACTION_NAMES[wary] == "S"  # ...which the risk term makes dearer than going round by the certain cell


def test_planning_on_the_true_map_is_exact(tiny):
    test = from_dataset(open_dataset(tiny), "test")
    scores = score_estimate(test.cost, test)
    assert scores["accuracy"] == scores["success"] == scores["optimal"] == 1.0
    assert scores["obstacle_f1"] == 1.0


def test_a_path_through_a_true_obstacle_is_driven_until_it_and_ends_in_collision():
    cost = np.ones((3, 5))
    cost[1, 3] = np.inf
    through = np.array([[1, 0], [1, 1], [1, 2], [1, 3], [1, 4]])
    around = np.array([[1, 0], [1, 1], [1, 2], [0, 3], [1, 4]])  # diagonals past the obstacle: corner cuts
    legal = np.array([[1, 0], [0, 1], [0, 2], [0, 3], [0, 4], [1, 4]])
    paths = [through, around, legal]
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in paths])])
    solved = np.full(3, CODE[Status.SOLVED])
    batch = drive(cost, RoverBatch.build(np.array([p[0] for p in paths]), solved, np.ones(3), offsets, np.concatenate(paths)))
    rovers = [batch.rover(k) for k in range(len(batch))]
    assert [rover.status for rover in rovers] == [Status.COLLISION, Status.COLLISION, Status.SOLVED]
    np.testing.assert_array_equal(rovers[0].path, through[:3])  # stops before the obstacle cell
    np.testing.assert_array_equal(rovers[1].path, around[:3])  # stops before the corner cut
    assert rovers[2].cost == pytest.approx(path_cost(cost, legal)) and np.isinf(rovers[0].cost)


def test_training_perception_lowers_its_loss_and_records_it(trained):
    _, sidecar, history = trained
    assert history[-1]["loss"] < history[0]["loss"]
    assert sidecar["model"] == "perception" and sidecar["network"]["arch"] == "perception"
    assert sidecar["input"]["channels"] == 1  # the image alone: no goal channel
    assert "cross-entropy" in sidecar["training"]["loss"]


def test_perception_trains_on_every_cell_only():
    with pytest.raises(TrainingError, match="every cell"):
        TrainConfig("perception", cells="path")


def test_shipped_weights_load_with_auto_only_where_they_fit():
    mars = terrain.make("mars-synth-v1", size=128, seed=3)
    planner = AStarLearnedMapPlanner()
    assert planner.estimated_costs(mars).shape == mars.shape
    goal = tuple(int(v) for v in np.argwhere(np.isfinite(mars.cost))[0])
    assert planner.plan(mars, goal, [goal]).device in ("cpu", "cuda")  # the device it ran on, not "auto"
    grid = terrain.make("grid-rects-v1", size=16, seed=3)
    with pytest.raises(WeightsError, match="no shipped perception weights fit"):
        planner.estimated_costs(grid)


@pytest.fixture(scope="module")
def tiny_planner(trained):
    return AStarLearnedMapPlanner(weights=str(trained[0]), device="cpu")


def test_conformance_with_weights_trained_here(tiny_planner):
    """The checks plan on 16x16-cell grid maps, which the shipped (Mars) weights do not fit."""
    ran = planners.check_planner(tiny_planner)
    assert {"check_valid_paths", "check_unreachable_goal", "check_multi_rover", "check_budget"} <= set(ran)


def test_registered_as_a_learned_planner_that_pickles_without_its_network():
    assert planners.available()["astar-learned-map"].tags == {"learned", "needs_weights"}
    planner = planners.make("astar-learned-map", device="cpu")
    planner.estimated_costs(terrain.make("mars-synth-v1", size=128, seed=3))
    assert pickle.loads(pickle.dumps(planner))._networks == {}
