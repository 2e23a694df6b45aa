"""Score a network on a TrainingSet: accuracy (ties), strict accuracy, success rate and %Opt of greedy rollouts.

Accuracy is over every labelled cell (docs/models.md); ``path_accuracy`` and
``path_strict_accuracy`` are the same two scores over only the cells of the
expert paths from the stored starts, the paper's sampling of cells.
"""

from __future__ import annotations

import numpy as np
import torch

from . import policy_scores
from .inputs import batch_inputs
from .models import NetworkConfig
from .networks import memory_format
from .rollout import SOLVED, rollout
from .trainset import TrainingSet


def to_device(array: np.ndarray, device: torch.device, config: NetworkConfig) -> torch.Tensor:
    """A float32 input batch on ``device``, in the memory layout the network runs fastest in."""
    return torch.from_numpy(array).to(device).contiguous(memory_format=memory_format(config))


@torch.inference_mode()
def greedy_action_maps(
    network: torch.nn.Module, config: NetworkConfig, data: TrainingSet, device: torch.device, batch_size: int = 32
) -> np.ndarray:
    """(N, h, w) argmax-Q action of every cell of every sample."""
    out = np.empty(data.label.shape, dtype=np.int64)
    for begin in range(0, len(data), batch_size):
        end = min(begin + batch_size, len(data))
        x = to_device(batch_inputs(data.images[begin:end], data.goals[begin:end], data.cell_px, config.coords), device, config)
        out[begin:end] = network(x).argmax(dim=1).cpu().numpy()
    return out


def score_actions(actions: np.ndarray, data: TrainingSet) -> dict[str, float]:
    """Accuracy, strict accuracy, success rate and %Opt of given action maps on ``data``.

    A cell whose action is ``policy_scores.NO_ACTION`` counts as wrong, and a
    rover starting there fails without a rollout.
    """
    hit, labelled = policy_scores.accuracy_counts(actions, data.action_mask)
    strict_hit, strict_labelled = policy_scores.strict_counts(actions, data.label)
    on_path = data.expert_path_cells()
    path_hit, path_cells = policy_scores.accuracy_counts(actions[on_path], data.action_mask[on_path])
    path_strict_hit, _ = policy_scores.strict_counts(actions[on_path], data.label[on_path])
    solved = optimal = rollouts = 0
    for i in range(len(data)):
        starts = data.starts[i]
        # a rover without an action at its start is failed; on the way no NO_ACTION cell is met (a plan reaches every cell it passes)
        result = rollout(data.cost[i], np.maximum(actions[i], 0), tuple(data.goals[i]), starts, paths=False)
        success = (result.codes == SOLVED) & (actions[i][starts[:, 0], starts[:, 1]] != policy_scores.NO_ACTION)
        solved += int(success.sum())
        optimal += policy_scores.optimal_counts(np.where(success, result.costs, np.inf), data.optimal[i])[0]
        rollouts += len(starts)
    return {
        "accuracy": hit / max(labelled, 1),
        "strict_accuracy": strict_hit / max(strict_labelled, 1),
        "path_accuracy": path_hit / max(path_cells, 1),
        "path_strict_accuracy": path_strict_hit / max(path_cells, 1),
        "success": solved / max(rollouts, 1),
        "optimal": optimal / max(rollouts, 1),
        "modal_action_share": policy_scores.modal_action_share(actions, data.action_mask),
        "rollouts": rollouts,
        "samples": len(data),
    }


def evaluate(
    network: torch.nn.Module, config: NetworkConfig, data: TrainingSet, device: torch.device, batch_size: int = 32
) -> dict[str, float]:
    """Every metric of ``network`` on ``data`` (eval mode, no gradients)."""
    was_training = network.training
    network.eval()
    try:
        return score_actions(greedy_action_maps(network, config, data, device, batch_size), data)
    finally:
        network.train(was_training)
