"""Learned perception: a cost grid estimated from the image by a network, for an exact planner to plan on.

The learned policies read only the image, so the fair classical competitor
is "perceive, then plan".  :func:`terrain.perceive` is the hand-made
perception; this is the learned one, trained on the same expert datasets'
true cost grids: per planning cell, an obstacle logit and the log of the
traversal cost (:class:`learned.networks.PerceptionCNN`).  The estimate
(:func:`costs_from_output`) is an obstacle where the obstacle probability p
exceeds ``threshold``, else ``max(1, exp(log cost)) * (1 + risk * doubt)``,
where a cell's doubt is the largest p of the cell and its four neighbours
(:func:`doubt`): with ``risk`` > 0 a planner pays for passing beside cells
that may be obstacles, without giving them up.

The goal cell is always marked free in the estimate: a rover is sent to a
goal known to be reachable, and a planner handed a blocked goal could only
refuse.  A start the estimate blocks gets no path (the plan fails there).

Scores (:func:`evaluate_perception`) are those of the policies (accuracy,
strict accuracy, success, %Opt; :mod:`learned.evaluation`) for the policy
"follow an optimal path on the estimated map", walked on the true map, plus
the obstacle precision, recall and F1 of the estimate.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from planners.dijkstra import cost_to_go
from terrain import Terrain
from terrain.perception import obstacle_recovery, with_free_goal

from .evaluation import score_actions, to_device
from .models import PERCEPTION, NetworkConfig, model_config
from .networks import PerceivingVIN, cross_max
from .trainset import TrainingSet
from .weights import load_into, resolve

#: The cost of a flat free cell; no estimate is cheaper.
MIN_COST = 1.0


def planning_on_perception(weights: str, image_channels: int, cell_px: int, iterations: int = 80, **rule: float) -> PerceivingVIN:
    """``vin-perception``'s network (:class:`learned.networks.PerceivingVIN`) started from perception ``weights``,
    under ``rule`` (its ``risk``, ``price``, ``corner_price``, ``scale``; the defaults where not given), untrained."""
    network = PerceivingVIN(model_config("vin-perception", image_channels, cell_px, iterations), **rule)
    load_into(network, resolve(weights, PERCEPTION, image_channels, cell_px))
    return network


def perception_loss(output: torch.Tensor, cost: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of the obstacle logit over all cells plus the squared error of log cost over free ones.

    ``output`` (B, 2, h, w); ``cost`` (B, h, w) true costs, inf on obstacles.
    """
    free = torch.isfinite(cost)
    obstacle_loss = F.binary_cross_entropy_with_logits(output[:, 0], (~free).to(output.dtype))
    log_cost = torch.log(torch.where(free, cost, torch.ones_like(cost)))
    cost_loss = (output[:, 1] - log_cost).square()[free].mean() if free.any() else output.sum() * 0
    return obstacle_loss + cost_loss


def doubt(obstacle: np.ndarray) -> np.ndarray:
    """(N, h, w) per cell, the largest obstacle probability of the cell and of its four neighbours.

    A diagonal move is only allowed when the two cells beside it are free, and
    both are four-neighbours of the cells it joins; a cell's own probability
    alone would let a plan cut the corner of a likely obstacle for free.  On
    the validation maps of the shipped weights most failed drives failed that
    way (docs/models.md).
    """
    return cross_max(torch.from_numpy(np.ascontiguousarray(obstacle))[:, None])[:, 0].numpy()


def costs_from_output(output: np.ndarray, threshold: float = 0.5, risk: float = 0.0) -> np.ndarray:
    """(N, h, w) estimated cost grids from (N, 2, h, w) network outputs (the module doc gives the rule)."""
    if not 0 < threshold < 1 or not risk >= 0:
        raise ValueError(f"need 0 < threshold < 1 and risk >= 0; got threshold={threshold!r}, risk={risk!r}")
    output = np.asarray(output, dtype=np.float64)
    with np.errstate(over="ignore"):
        free_cost = np.maximum(MIN_COST, np.exp(output[:, 1]))
        obstacle = 1.0 / (1.0 + np.exp(-output[:, 0]))
    return np.where(obstacle > threshold, np.inf, free_cost * (1.0 + risk * doubt(obstacle)))


def estimate_costs(
    network: torch.nn.Module,
    config: NetworkConfig,
    images: np.ndarray,
    device: torch.device,
    threshold: float = 0.5,
    risk: float = 0.0,
) -> np.ndarray:
    """(N, h, w) estimated cost grids of N images (N, C, H, W)."""
    return costs_from_output(network_outputs(network, config, images, device), threshold, risk)


@torch.inference_mode()
def network_outputs(
    network: torch.nn.Module, config: NetworkConfig, images: np.ndarray, device: torch.device, batch_size: int = 32
) -> np.ndarray:
    """(N, 2, h, w) obstacle logits and log costs of N images (N, C, H, W)."""
    was_training = network.training
    network.eval()
    try:
        out = []
        for begin in range(0, len(images), batch_size):
            x = to_device(np.array(images[begin : begin + batch_size], dtype=np.float32), device, config)
            out.append(network(x).float().cpu().numpy())
        return np.concatenate(out)
    finally:
        network.train(was_training)


def planned_actions(costs: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N, h, w) the first move of an optimal path to each sample's goal on its estimated map; ``NO_ACTION`` (-1) where none."""
    actions = np.empty(costs.shape, dtype=np.int64)
    for i, (cost, goal) in enumerate(zip(costs, goals)):
        goal = (int(goal[0]), int(goal[1]))
        actions[i] = cost_to_go(Terrain(with_free_goal(cost, goal)), goal).canonical_action
    return actions


def evaluate_perception(network: torch.nn.Module, config: NetworkConfig, data: TrainingSet, device: torch.device) -> dict:
    """:func:`score_estimate` of the network's estimates of ``data``'s images."""
    return score_estimate(estimate_costs(network, config, data.images, device), data)


def score_estimate(costs: np.ndarray, data: TrainingSet, actions: np.ndarray | None = None) -> dict:
    """The policy scores of "plan on the estimated map ``costs``" on ``data``, and the estimate's obstacle precision/recall/F1.

    Any estimate is scored alike: the network's, or :func:`terrain.perceive`'s.
    ``actions`` are its :func:`planned_actions`, for a caller that has them already.
    """
    scores = score_actions(planned_actions(costs, data.goals) if actions is None else actions, data)
    recovered = obstacle_recovery(data.cost, costs)  # works on stacks of grids as on one
    return {**scores, **{f"obstacle_{name}": recovered[name] for name in ("precision", "recall", "f1")}}
