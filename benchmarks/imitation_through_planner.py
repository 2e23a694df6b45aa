"""Does imitation training help a network that already plans well from Mars images?  A probe of issue #14's item 5.

    python benchmarks/imitation_through_planner.py --dataset data/paper-mars128-m --imitation 0 0.05 1 --json probe.json

The network is "perceive, then plan" made differentiable,
:class:`learned.networks.PerceivingVIN` (the shipped ``vin-perception``'s
network) started from the shipped perception model's weights: each cell's
obstacle probability p and cost c are estimated from the image, a cell
costs ``c * (1 + risk * doubt) + block * p`` (``doubt`` as in
:func:`learned.perception.doubt`), a diagonal move pays ``block`` times the
larger p of the two cells beside it, and K sweeps of
``V(s) = min_a [move cost + V(s')]`` from the goal give
``Q(s, a) = -beta * (move cost + V(s'))``, which the policies' scoring
(:func:`learned.evaluation.evaluate`) rolls out greedily on the true map.
The probe's rule prices entering and passing a likely obstacle alike
(``--block``); ``vin-perception`` prices them apart, as chosen on validation maps.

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
import time

import numpy as np
import torch

from learned.datasets import open_dataset
from learned.evaluation import evaluate
from learned.inputs import batch_inputs
from learned.models import model_config
from learned.networks import PerceivingVIN
from learned.perception import perception_loss, planning_on_perception
from learned.training import optimal_bits, tie_loss
from learned.trainset import TrainingSet, training_splits

#: The planning network's rule as measured in docs/models.md: value-iteration sweeps, doubt and obstacle weights.
ITERATIONS, RISK, BLOCK = 96, 16.0, 32.0
#: The probe's starting scale of Q (the shipped ``vin-perception`` starts at 4).
SCALE = 2.0


def planning_network(weights: str, image_channels: int, cell_px: int, iterations: int, risk: float, block: float) -> PerceivingVIN:
    """:class:`learned.networks.PerceivingVIN` started from perception ``weights``, under the probe's fixed rule:
    a cell costs ``c * (1 + risk * doubt) + block * p`` and a diagonal move ``block`` times the larger p beside it.
    Of the rule's scalars only the scale of Q is trained, so training changes the estimate, not the rule."""
    network = planning_on_perception(weights, image_channels, cell_px, iterations, risk=risk, price=block, corner_price=block,
                                     scale=SCALE)  # fmt: skip
    for fixed in (network.log_risk, network.log_price, network.log_corner_price):
        fixed.requires_grad_(False)
    return network


def probe_splits(dataset: str, threads: int) -> tuple[TrainingSet, TrainingSet]:
    """The training and validation maps of a Mars dataset, with torch set up as both Mars probes run it."""
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)  # decayed weights must not make the CPU compute on subnormal floats
    splits = training_splits(open_dataset(dataset), 0.1, None)
    return splits["train"], splits["validation"]


def train_round(network: PerceivingVIN, optimizer, data, rows: np.ndarray, imitation: float, batch_size: int) -> float:
    """One pass over ``rows`` of ``data``; returns the mean batch loss."""
    network.train()
    losses = []
    for begin in range(0, len(rows), batch_size):
        batch = rows[begin : begin + batch_size]
        x = torch.from_numpy(batch_inputs(data.images[batch], data.goals[batch], data.cell_px, False))
        if imitation:
            q, estimate = network(x, with_estimate=True)
            optimal = torch.from_numpy(optimal_bits(data.action_mask[batch]))
            policy_loss = imitation * tie_loss(q, optimal, torch.from_numpy(data.action_mask[batch] != 0))
        else:  # the control: no planning to run
            estimate, policy_loss = network.estimate(x), 0.0
        loss = perception_loss(estimate.float(), torch.from_numpy(data.cost[batch])) + policy_loss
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
    scoring = model_config("vin-perception", train.image_channels, train.cell_px, args.iterations)
    device = torch.device("cpu")

    def fresh() -> PerceivingVIN:
        return planning_network(args.weights, train.image_channels, train.cell_px, args.iterations, args.risk, args.block)

    def scores(network: PerceivingVIN) -> dict:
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
