"""Does imitation training help a network that already plans well from Mars images?  A probe of issue #14's item 5.

    python benchmarks/imitation_through_planner.py --dataset data/paper-mars128-m --imitation 0 0.05 1 --json probe.json

The network is "perceive, then plan" made differentiable: the shipped
perception model (:class:`learned.networks.PerceptionCNN`) estimates each
cell's obstacle probability p and cost c from the image, and a value
iteration layer plans on that estimate under the toolkit's move rule.  A
cell costs ``c * (1 + risk * doubt) + block * p`` (``doubt`` as in
:func:`learned.perception.doubt`), a diagonal move pays ``block`` times the
larger p of the two cells beside it, and K sweeps of
``V(s) = min_a [move cost + V(s')]`` from the goal give
``Q(s, a) = -beta * (move cost + V(s'))``, which the policies' scoring
(:func:`learned.evaluation.evaluate`) rolls out greedily on the true map.

From those same starting weights, each run trains the whole network on the
training maps with the loss ``imitation * tie_loss(Q) + perception_loss``
(the policies' tie-aware imitation loss of :mod:`learned.training`, and the
perception model's own loss on the true costs), Adam at ``--lr``, and
scores the validation maps after every round.  ``--imitation 0`` is the
control: the perception loss alone.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from learned.datasets import open_dataset
from learned.evaluation import evaluate
from learned.inputs import batch_inputs
from learned.models import PERCEPTION, NetworkConfig
from learned.perception import perception_loss
from learned.training import optimal_bits, tie_loss
from learned.trainset import TrainingSet, training_splits
from learned.weights import load_network
from terrain.moves import ACTION_DELTAS, ACTION_LENGTHS

#: The value of a cell no path reaches, and the cost of leaving the map.
UNREACHED = 1e4
#: The planning network's rule as measured in docs/models.md: value-iteration sweeps, doubt and obstacle weights.
ITERATIONS, RISK, BLOCK = 96, 16.0, 32.0


def shifted(grid: torch.Tensor, fill: float) -> torch.Tensor:
    """(B, 8, h, w): the value of each cell's neighbour one move a away, ``fill`` beyond the map."""
    h, w = grid.shape[-2:]
    padded = F.pad(grid, (1, 1, 1, 1), value=fill)
    return torch.stack([padded[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr, dc in ACTION_DELTAS.tolist()], 1)


class PlanningNetwork(nn.Module):
    """Image and goal channel -> Q: a perception network, then value iteration on its estimate (module doc)."""

    def __init__(self, perception: nn.Module, image_channels: int, cell_px: int, iterations: int, risk: float, block: float):
        super().__init__()
        self.perception, self.image_channels, self.cell_px = perception, image_channels, cell_px
        self.iterations, self.risk, self.block = iterations, risk, block
        self.log_beta = nn.Parameter(torch.tensor(math.log(2.0)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q, _ = self.plan(x)
        return q

    def plan(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q, the perception network's raw estimate): the estimate also serves the perception loss."""
        goal = F.max_pool2d(x[:, self.image_channels : self.image_channels + 1], self.cell_px)[:, 0]
        estimate = self.perception(x[:, : self.image_channels]).float()
        p = torch.sigmoid(estimate[:, 0])
        doubt = torch.cat([p[:, None], shifted(p, 0.0)[:, :4]], 1).amax(1)
        p = p * (1 - goal)  # the goal itself is free, as perceive-then-plan marks it after the doubt
        cell = torch.clamp(estimate[:, 1].exp(), min=1.0) * (1 + self.risk * doubt) + self.block * p
        lengths = torch.as_tensor(ACTION_LENGTHS, dtype=cell.dtype)[None, :, None, None]
        move = lengths * (cell[:, None] + shifted(cell, UNREACHED)) / 2
        beside = torch.maximum(shifted(p, 1.0)[:, [1, 3, 1, 3]], shifted(p, 1.0)[:, [0, 0, 2, 2]])  # SE NE SW NW
        move = torch.cat([move[:, :4], move[:, 4:] + self.block * beside], 1).clamp(max=UNREACHED)
        value = UNREACHED * (1 - goal)
        for _ in range(self.iterations):
            value = torch.minimum(value, (move + shifted(value, UNREACHED)).amin(1)) * (1 - goal)
        return -self.log_beta.exp() * (move + shifted(value, UNREACHED)), estimate


def probe_splits(dataset: str, threads: int) -> tuple[TrainingSet, TrainingSet]:
    """The training and validation maps of a Mars dataset, with torch set up as both Mars probes run it."""
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)  # decayed weights must not make the CPU compute on subnormal floats
    splits = training_splits(open_dataset(dataset), 0.1, None)
    return splits["train"], splits["validation"]


def train_round(network: PlanningNetwork, optimizer, data, rows: np.ndarray, imitation: float, batch_size: int) -> float:
    """One pass over ``rows`` of ``data``; returns the mean batch loss."""
    network.train()
    losses = []
    for begin in range(0, len(rows), batch_size):
        batch = rows[begin : begin + batch_size]
        x = torch.from_numpy(batch_inputs(data.images[batch], data.goals[batch], data.cell_px, False))
        if imitation:
            q, estimate = network.plan(x)
            optimal = torch.from_numpy(optimal_bits(data.action_mask[batch]))
            policy_loss = imitation * tie_loss(q, optimal, torch.from_numpy(data.action_mask[batch] != 0))
        else:  # the control: no planning to run
            estimate, policy_loss = network.perception(x[:, : data.image_channels]).float(), 0.0
        loss = perception_loss(estimate, torch.from_numpy(data.cost[batch])) + policy_loss
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    return float(np.mean(losses))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--weights", default="auto", help="perception weights: auto (shipped), a name or a file")
    parser.add_argument("--imitation", type=float, nargs="+", default=[0.0, 0.05, 1.0], help="weights of the imitation loss, one run each")
    parser.add_argument("--maps", type=int, default=240, help="training maps per round (the rounds walk shuffled passes over the split)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=ITERATIONS, help="value-iteration sweeps (K)")
    parser.add_argument("--risk", type=float, default=RISK)
    parser.add_argument("--block", type=float, default=BLOCK)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.rounds < 1 or args.maps < 1:
        parser.error(f"--rounds and --maps must be at least 1; got {args.rounds} and {args.maps}")
    train, validation = probe_splits(args.dataset, args.threads)
    # evaluate() builds a policy's inputs (image + goal channel) from a config; any policy without coordinates will do
    scoring = NetworkConfig("vin", image_channels=train.image_channels, cell_px=train.cell_px)
    device = torch.device("cpu")

    def fresh() -> PlanningNetwork:
        perception = load_network(args.weights, PERCEPTION, train.image_channels, train.cell_px, "cpu").network
        return PlanningNetwork(perception, train.image_channels, train.cell_px, args.iterations, args.risk, args.block)

    def scores(network: PlanningNetwork) -> dict:
        s = evaluate(network, scoring, validation, device)
        return {name: s[name] for name in ("accuracy", "path_accuracy", "success", "optimal")}

    start = scores(fresh())
    print(f"{len(validation)} validation maps; before training: accuracy {start['accuracy']:.1%}, success {start['success']:.1%}")
    results = {"start": start, "runs": []}
    # every run sees the same maps in the same order: one shuffle per pass over the training split
    rng = np.random.default_rng(args.seed)
    order = np.concatenate([rng.permutation(len(train)) for _ in range(-(-args.maps * args.rounds // len(train)))])
    for imitation in args.imitation:
        network = fresh()
        optimizer = torch.optim.Adam(network.parameters(), lr=args.lr)
        for round_ in range(1, args.rounds + 1):
            started = time.perf_counter()
            rows = order[(round_ - 1) * args.maps : round_ * args.maps]
            loss = train_round(network, optimizer, train, rows, imitation, args.batch_size)
            seconds = time.perf_counter() - started
            row = {"imitation": imitation, "round": round_, "maps": round_ * args.maps, "loss": loss, **scores(network),
                   "train_seconds": seconds}  # fmt: skip
            results["runs"].append(row)
            print(f"  imitation {imitation:g}, {row['maps']} maps: accuracy {row['accuracy']:.1%}, "
                  f"path accuracy {row['path_accuracy']:.1%}, success {row['success']:.1%} (trained {seconds:.0f} s)")  # fmt: skip
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": vars(args), **results}, handle, indent=1)


if __name__ == "__main__":
    main()
