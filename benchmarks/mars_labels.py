"""What an end-to-end Mars policy learns from other labels than the optimal path's.  A probe of issue #14's item 5.

    python benchmarks/mars_labels.py --dataset data/paper-mars128-m --model dbcnn-coord-ctx \
        --weights reproduction/small/runs/mars/dbcnn-coord-ctx/weights.safetensors --epochs 3 --json mars-labels.json

The end-to-end networks fail their Mars drives mostly by collisions
(docs/models.md).  Each arm here starts from the same trained weights and
fine-tunes them for ``--epochs`` passes over the training maps with the
policies' tie-aware loss (:func:`learned.training.tie_loss`, Adam at
``--lr``, batch 8, the same shuffled order for every arm), on one of:

* ``expert``: the dataset's own labels, optimal on the true map (the control);
* ``legal``: the same, plus ``--legal-weight`` times the tie-aware loss of the
  moves the true map allows: a penalty on the probability of every move the
  move rule refuses there, the one-step score of a drive;
* ``margin``: optimal actions on the true map with the cost of every free
  cell beside an obstacle (its 8 neighbours) multiplied by ``1 + --margin``:
  an expert that keeps its distance;
* ``teacher``: the greedy actions of an image-only planner, the planning
  network of ``benchmarks/imitation_through_planner.py`` (the shipped
  perception model, then value iteration on its estimate), untrained: labels
  a network that sees only the image can in principle reproduce.

After every epoch it scores the validation maps: accuracy against the
expert's labels, agreement with the teacher's actions, and the success,
collision and loop shares of greedy rollouts on the true map.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from imitation_through_planner import BLOCK, ITERATIONS, RISK, planning_network, probe_splits  # a sibling script
from scipy.ndimage import maximum_filter

from learned.evaluation import greedy_action_maps, score_actions, to_device
from learned.models import NetworkConfig, model_config
from learned.rollout import COLLISION, LOOP, rollout
from learned.training import l2_penalty, network_inputs, optimal_bits, tie_loss
from learned.trainset import TrainingSet
from learned.weights import load_network
from planners.dijkstra import cost_to_go
from terrain import Terrain
from terrain.moves import forbidden_moves

ARMS = ("expert", "legal", "margin", "teacher")


def margin_masks(data: TrainingSet, margin: float) -> np.ndarray:
    """Optimal-action masks on each true map with the cells beside obstacles made ``1 + margin`` times dearer.

    The map's edge does not count as an obstacle here: the expert keeps its
    distance from what a rover could hit, and nothing lies beyond the edge.
    """
    masks = np.zeros_like(data.action_mask)
    for i in range(len(data)):
        cost = data.cost[i]
        beside = maximum_filter(~np.isfinite(cost), size=3, mode="constant") & np.isfinite(cost)
        field = cost_to_go(Terrain(cost=np.where(beside, cost * (1 + margin), cost)), tuple(int(v) for v in data.goals[i]))
        masks[i] = np.where(data.action_mask[i] != 0, field.action_mask, 0)
    return masks


def one_hot_masks(actions: np.ndarray, labelled: np.ndarray) -> np.ndarray:
    """8-bit masks with only the bit of each cell's action set, on the labelled cells."""
    return np.where(labelled, np.left_shift(1, actions).astype(np.uint8), 0).astype(np.uint8)


def scores(network, config: NetworkConfig, data: TrainingSet, teacher_actions: np.ndarray) -> dict:
    """Accuracy and success as the training curves score them, agreement with the teacher, and how the failed drives ended."""
    actions = greedy_action_maps(network, config, data, torch.device("cpu"))
    codes = np.concatenate(
        [rollout(data.cost[i], actions[i], tuple(data.goals[i]), data.starts[i], paths=False).codes for i in range(len(data))]
    )
    labelled = data.action_mask != 0
    summary = score_actions(actions, data)
    return {
        "accuracy": summary["accuracy"],
        "teacher_agreement": float((actions == teacher_actions)[labelled].mean()),
        "success": summary["success"],
        "collision": float((codes == COLLISION).mean()),
        "loop": float((codes == LOOP).mean()),
    }


def fine_tune_epoch(network, config: NetworkConfig, optimizer, data: TrainingSet, masks: np.ndarray, order: np.ndarray,
                    legal: np.ndarray | None, legal_weight: float) -> float:  # fmt: skip
    """One pass over ``data`` in ``order`` on ``masks``; returns the mean batch loss.

    ``learned.training.train_one_epoch`` reads the labels of ``data`` and has
    no place for the illegal-move term, hence this loop (its loss otherwise).
    """
    network.train()
    losses = []
    for begin in range(0, len(order), 8):
        rows = order[begin : begin + 8]
        q = network(to_device(network_inputs(data, rows, config), torch.device("cpu"), config)).float()
        cells = torch.from_numpy(data.action_mask[rows] != 0)
        loss = tie_loss(q, torch.from_numpy(optimal_bits(masks[rows])), cells) + 1e-5 * l2_penalty(network)
        if legal is not None:
            loss = loss + legal_weight * tie_loss(q, torch.from_numpy(legal[rows]), cells)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    network.eval()
    return float(np.mean(losses))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--model", default="dbcnn-coord-ctx")
    parser.add_argument("--weights", default="auto", help="the policy's starting weights: auto (shipped), a name or a file")
    parser.add_argument("--arms", nargs="+", choices=ARMS, default=list(ARMS))
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--lr", type=float, default=5e-4)
    parser.add_argument("--legal-weight", type=float, default=1.0)
    parser.add_argument("--margin", type=float, default=4.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.epochs < 0:
        parser.error(f"--epochs must be 0 (score the starting weights only) or more; got {args.epochs}")
    train, validation = probe_splits(args.dataset, args.threads)
    teacher = planning_network("auto", train.image_channels, train.cell_px, ITERATIONS, RISK, BLOCK).eval()
    teacher_config = model_config("vin-perception", train.image_channels, train.cell_px, ITERATIONS)

    def teacher_actions(data: TrainingSet) -> np.ndarray:
        return greedy_action_maps(teacher, teacher_config, data, torch.device("cpu"))

    teacher_validation = teacher_actions(validation)
    teacher_success = score_actions(teacher_validation, validation)["success"]
    print(f"{len(train)} training and {len(validation)} validation maps; the teacher's validation success {teacher_success:.1%}")
    labels = {
        "expert": lambda: train.action_mask,
        "legal": lambda: train.action_mask,
        "margin": lambda: margin_masks(train, args.margin),
        "teacher": lambda: one_hot_masks(teacher_actions(train), train.action_mask != 0),
    }
    orders = [np.random.default_rng(args.seed + epoch).permutation(len(train)) for epoch in range(args.epochs)]

    def starting_network():
        return load_network(args.weights, args.model, train.image_channels, train.cell_px, "cpu")[:2]

    def record(arm: str, epoch: int, loss: float | None, seconds: float, network, config) -> None:
        row = {
            "arm": arm,
            "epoch": epoch,
            "loss": loss,
            "train_seconds": seconds,
            **scores(network, config, validation, teacher_validation),
        }
        rows.append(row)
        print(f"  {arm:8s} epoch {epoch}: accuracy {row['accuracy']:.1%}, agrees with the teacher {row['teacher_agreement']:.1%}, "
              f"success {row['success']:.1%}, collision {row['collision']:.1%}, loop {row['loop']:.1%}", flush=True)  # fmt: skip

    rows: list[dict] = []
    record("start", 0, None, 0.0, *starting_network())
    for arm in args.arms:
        network, config = starting_network()
        masks = labels[arm]()
        legal = ~forbidden_moves(train.cost) if arm == "legal" else None
        optimizer = torch.optim.Adam(network.parameters(), lr=args.lr)
        for epoch, order in enumerate(orders, start=1):
            started = time.perf_counter()
            loss = fine_tune_epoch(network, config, optimizer, train, masks, order, legal, args.legal_weight)
            record(arm, epoch, loss, time.perf_counter() - started, network, config)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": vars(args), "teacher_validation_success": teacher_success, "rows": rows}, handle, indent=1)


if __name__ == "__main__":
    main()
