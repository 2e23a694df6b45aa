"""``vin-perception``: value iteration of the move rule on an estimated map, trained on safe moves from perception weights."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import planners
import terrain
from learned.datasets import build_dataset, preset
from learned.models import model_config
from learned.networks import PerceivingVIN, build_network
from learned.training import TrainConfig, best_epoch, safe_move_loss, stop_reason, train
from planners.dijkstra import cost_to_go
from planners.plan import Status
from terrain import Terrain
from terrain.moves import forbidden_moves, move_allowed

CERTAIN = 30.0  # an obstacle logit this large is p = 1 - 1e-13


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    directory = tmp_path_factory.mktemp("data") / "tiny-grid16"
    build_dataset(preset("tiny-grid16"), directory, workers=1, preset_name="tiny-grid16")
    return directory


def _random_costs(seed: int, shape=(9, 11), obstacles=0.25) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 6.0, size=shape)
    cost[rng.random(shape) < obstacles] = np.inf
    return cost


def test_forbidden_moves_agree_with_the_move_rule_at_every_cell():
    costs = np.stack([_random_costs(seed) for seed in range(6)])
    forbidden = forbidden_moves(costs)
    for cost, grid in zip(costs, forbidden):
        for (r, c), free in np.ndenumerate(np.isfinite(cost)):
            for action in range(8):
                allowed = free and move_allowed(cost, r, c, action)
                assert grid[action, r, c] == (not allowed), (r, c, action)


def _exact_network(cost: np.ndarray, goal: tuple[int, int]) -> tuple[PerceivingVIN, torch.Tensor, torch.Tensor]:
    """A network whose estimate is the true map, risk 0 and prices no path pays: value iteration on the truth."""
    config = model_config("vin-perception", 1, 1, vin_iterations=cost.size)
    network = build_network(config)
    with torch.no_grad():
        network.log_risk.fill_(-60.0)
        network.log_price.fill_(math.log(1e6))
        network.log_corner_price.fill_(math.log(1e6))
    free = np.isfinite(cost)
    estimate = np.stack([np.where(free, -CERTAIN, CERTAIN), np.log(np.where(free, cost, 1.0))])[None]
    goal_mask = np.zeros((1, 1, *cost.shape), dtype=bool)
    goal_mask[0, 0, goal[0], goal[1]] = True
    return network, torch.tensor(estimate, dtype=torch.float32), torch.from_numpy(goal_mask)


@pytest.mark.parametrize("seed", range(4))
def test_value_iteration_on_the_true_map_is_dijkstras_cost_to_go(seed):
    cost = _random_costs(seed)
    free = np.argwhere(np.isfinite(cost))
    goal = tuple(int(v) for v in free[len(free) // 2])
    network, estimate, goal_mask = _exact_network(cost, goal)
    with torch.no_grad():
        q = network.plan(estimate, goal_mask)[0].numpy() / math.exp(float(network.log_scale))
    exact = cost_to_go(Terrain(cost), goal)
    reached = np.isfinite(exact.cost)
    reached[goal] = False
    np.testing.assert_allclose(-q.max(axis=0)[reached], exact.cost[reached], rtol=1e-5)
    best = q.argmax(axis=0)
    assert all(exact.action_mask[r, c] >> best[r, c] & 1 for r, c in np.argwhere(reached))  # every greedy move is optimal


def test_a_doubtful_corner_costs_the_diagonal_move_past_it():
    cost = np.ones((2, 2))
    network, estimate, goal_mask = _exact_network(cost, (1, 1))
    estimate[0, 0, 0, 1] = math.log(0.3 / 0.7)  # the top right cell: free, but p = 0.3
    with torch.no_grad():
        network.log_corner_price.fill_(math.log(10.0))
        q = network.plan(estimate, goal_mask)[0].numpy() / math.exp(float(network.log_scale))
    south_east, south = 4, 1
    assert -q[south_east, 0, 0] == pytest.approx(math.sqrt(2) + 10 * 0.3, rel=1e-5)
    assert q.argmax(axis=0)[0, 0] == south  # round by the certain cell


def test_safe_move_loss_is_minus_log_of_the_probability_of_legal_moves():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(2, 8, 3, 4))
    forbidden = rng.random((2, 8, 3, 4)) < 0.4
    cells = rng.random((2, 3, 4)) < 0.7
    p = np.exp(q) / np.exp(q).sum(axis=1, keepdims=True)
    forbidden[0, :, 0, 0] = False  # a cell with no forbidden move: no term, and no NaN in the gradient
    cells[0, 0, 0] = True
    p_forbidden = (p * forbidden).sum(axis=1)
    expected = -np.log(1 - p_forbidden)[cells].mean()
    q_tensor = torch.tensor(q, requires_grad=True)
    loss = safe_move_loss(q_tensor, torch.from_numpy(forbidden), torch.from_numpy(cells))
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-9)
    loss.backward()
    assert torch.isfinite(q_tensor.grad).all() and float(q_tensor.grad[0, :, 0, 0].abs().max()) == 0.0


def test_safe_move_loss_still_pushes_down_a_forbidden_move_that_is_near_certain():
    q = torch.zeros(1, 8, 1, 1)
    q[0, 0] = 40.0  # P(forbidden) = 1 - 1e-17: log(1 - P) would have no gradient left
    forbidden = torch.zeros(1, 8, 1, 1, dtype=torch.bool)
    forbidden[0, 0] = True
    q.requires_grad_(True)
    loss = safe_move_loss(q, forbidden, torch.ones(1, 1, 1, dtype=torch.bool))
    loss.backward()
    assert float(loss.detach()) == pytest.approx(40.0 - math.log(7), rel=1e-6)  # -log P(allowed)
    assert float(q.grad[0, 0]) == pytest.approx(1.0, abs=1e-6) and float(q.grad[0, 1:].max()) < 0


def test_a_one_cell_map_is_planned():
    world = Terrain(np.ones((1, 1)), np.zeros((1, 1, 1), dtype=np.float32), 1)
    assert planners.make("vin-perception", device="cpu").plan(world, (0, 0), np.array([[0, 0]])).statuses == [Status.SOLVED]


def test_early_stopping_and_the_kept_epoch_follow_the_watched_score():
    rows = [(0.5, 0.9), (0.6, 0.8), (0.7, 0.8)]
    history = [{"epoch": e, "validation_accuracy": a, "validation_success": s} for e, (a, s) in enumerate(rows, 1)]
    assert best_epoch(history) == 3 and best_epoch(history, "success") == 1
    assert stop_reason(history, 2) is None and stop_reason(history, 2, "success") == "patience"


def test_it_starts_from_perception_weights_and_keeps_its_best_validation_success(tiny, tmp_path):
    perception = train(TrainConfig("perception", epochs=3, batch_size=8, lr=1e-2, threads=1, eval_maps=4, validation=0.0),
                       tiny, tmp_path / "perception", plot=False)  # fmt: skip
    config = TrainConfig("vin-perception", epochs=3, batch_size=8, lr=1e-3, threads=1, eval_maps=4, vin_iterations=40,
                         init=str(tmp_path / "perception" / "weights.safetensors"))  # fmt: skip
    sidecar = train(config, tiny, tmp_path / "run", plot=False)
    history = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert sidecar["training"]["init"]["tensors"] == len(perception["tensors"])  # every perception layer, by name
    assert sidecar["training"]["watched"] == "success" and "allows" in sidecar["training"]["loss"]
    assert sidecar["training"]["weights_epoch"] == best_epoch(history, "success")
    assert sidecar["network"]["vin_iterations"] == 40 and sidecar["input"]["channels"] == 2  # image and goal


def test_planning_on_perception_holds_the_perception_weights_under_the_rule_asked_for():
    from learned.perception import planning_on_perception
    from learned.weights import load_network

    network = planning_on_perception("auto", 2, 4, iterations=7, risk=3.0, corner_price=16.0)
    perception = load_network("auto", "perception", 2, 4, "cpu").network.state_dict()
    own = network.state_dict()
    assert all(torch.equal(own[name], tensor) for name, tensor in perception.items())
    assert network.iterations == 7
    rule = {name: float(getattr(network, f"log_{name}").detach().exp()) for name in ("risk", "price", "corner_price")}
    assert rule == pytest.approx({"risk": 3.0, "price": 64.0, "corner_price": 16.0})  # price: the default, not given


def test_planner_changes_k_at_inference_and_plans_from_the_image_alone():
    world = terrain.make("grid-rects-v1", size=24, seed=5)
    free = np.argwhere(world.free)
    goal, starts = tuple(int(v) for v in free[0]), free[1:40]
    planner = planners.make("vin-perception", device="cpu")
    blind = Terrain(np.ones(world.shape), world.image, world.cell_px)  # same image, no obstacles in its costs
    np.testing.assert_array_equal(planner.q_values(world, goal), planner.q_values(blind, goal))
    near = planners.make("vin-perception", device="cpu", iterations=1).q_values(world, goal)
    assert not np.allclose(near, planner.q_values(world, goal))
    statuses = planner.plan(world, goal, starts).statuses
    assert statuses.count(Status.SOLVED) > 0.9 * len(statuses)
