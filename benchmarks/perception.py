"""Perceive, then plan: terrain.perceive against the learned perception model, on a dataset's held-out test split.

    python benchmarks/perception.py --dataset data/paper-mars128-m --weights auto --json perception.json
    python benchmarks/perception.py --dataset data/paper-mars128-m --split validation --threshold 0.5 0.35 --risk 0 2 4
    python benchmarks/perception.py --dataset data/paper-mars128-m --split validation --vi-risk 2 16 --corner-price 16 256
    python benchmarks/perception.py --dataset data/paper-mars128-m --vin-perception auto

The second form scores the learned estimate under each (threshold, risk)
rule of ``astar-learned-map`` on the validation maps (10 % of the training
split, never trained on), which is where its defaults were chosen.  Each
risk weight above 0 is also applied to ``terrain.perceive``'s map, its
obstacles read as certain: the same margin beside obstacles, for fairness.
The third scores ``vin-perception``'s network started from the perception
weights, untrained, under each (``--vi-risk``, ``--corner-price``) of its
rule, where its defaults were chosen; the fourth scores trained
``vin-perception`` weights (``auto``: the shipped ones) beside the rest.
These rows are greedy rollouts of the network's Q, not plans; their
obstacle precision and recall are those of the learned estimate at
threshold 0.5.

For every test sample, each estimate of the cost grid from the image alone
(``terrain.perceive``'s, the learned model's; and the true map as the
ceiling) is planned on exactly, with the goal marked free, and the plan is
driven on the true map from every stored start (``learned.perception.
score_estimate``): accuracy of its first moves over every labelled cell,
success, %Opt, the estimate's obstacle precision, recall and F1, and how the
failed drives failed (no plan from the start, entering a true obstacle, or
cutting the corner of one).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

import terrain
from learned.datasets import open_dataset
from learned.evaluation import greedy_action_maps, score_actions
from learned.models import PERCEPTION, model_config
from learned.perception import costs_from_output, doubt, network_outputs, planned_actions, planning_on_perception, score_estimate
from learned.policy_scores import NO_ACTION
from learned.rollout import COLLISION, CUTS_CORNER, ENTERS_OBSTACLE, failure_messages, rollout
from learned.trainset import held_out_split
from learned.weights import load_network
from terrain.perception import obstacle_recovery

FAILURES = ("no plan", "enters", "cuts corner")


def classical_estimates(data, max_slope_deg: float | None) -> np.ndarray:
    limit = {"max_slope_deg": max_slope_deg} if max_slope_deg else {}
    return np.stack([terrain.perceive(image, cell_px=data.cell_px, **limit).cost for image in data.images])


def failure_kinds(actions: np.ndarray, data) -> dict[str, float]:
    """How the drives of planned ``actions`` fail on the true maps, as fractions of all drives: no plan at the start,
    or the move the rollouts refuse (``learned.rollout.failure_messages``): into a true obstacle, or past its corner."""
    counts = dict.fromkeys(FAILURES, 0)
    for truth, action, goal, starts in zip(data.cost, actions, data.goals, data.starts):
        planned = action[starts[:, 0], starts[:, 1]] != NO_ACTION
        counts["no plan"] += int((~planned).sum())
        if planned.any():
            driven = rollout(truth, np.maximum(action, 0), tuple(goal), starts[planned])
            failed = failure_messages(truth, driven)
            collided = failed.codes == COLLISION
            counts["enters"] += int(np.sum(collided & (failed.reasons == ENTERS_OBSTACLE)))
            counts["cuts corner"] += int(np.sum(collided & (failed.reasons == CUTS_CORNER)))
    drives = data.starts.shape[0] * data.starts.shape[1]
    return {kind: count / drives for kind, count in counts.items()}


def with_margin(costs: np.ndarray, risk: float) -> np.ndarray:
    """A hard estimate under the learned rule's risk term, its obstacles read as certain (p = 1) and free cells as p = 0."""
    return costs * (1.0 + risk * doubt((~np.isfinite(costs)).astype(np.float64)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--weights", default="auto", help="perception weights: auto (shipped), a name or a file")
    parser.add_argument("--split", default="test", choices=["test", "validation"])
    parser.add_argument("--validation", type=float, default=0.1,
                        help="with --split validation: the validation fraction the weights were trained with")
    parser.add_argument("--max-maps", type=int, default=None,
                        help="with --split validation: the --max-maps the weights were trained with")
    parser.add_argument("--threshold", type=float, nargs="+", default=[0.5], help="obstacle probability thresholds")
    parser.add_argument("--risk", type=float, nargs="+", default=[0.0], help="risk weights")
    parser.add_argument("--vi-risk", type=float, nargs="+", default=[2.0], help="vin-perception's risk weights, with --corner-price")
    parser.add_argument("--corner-price", type=float, nargs="*", default=[],
                        help="vin-perception's prices of passing a likely obstacle's corner: rows of its untrained network")
    parser.add_argument("--vin-perception", nargs="*", default=[], help="trained vin-perception weights to score (auto: shipped)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dataset = open_dataset(args.dataset)
    data = held_out_split(dataset, args.split, args.validation, args.max_maps)
    max_slope = dataset.manifest["generator"].get("params", {}).get("max_slope_deg")
    layout = (data.image_channels, data.cell_px)
    network, config, device = load_network(args.weights, PERCEPTION, *layout, "cpu")
    output = network_outputs(network, config, data.images, device)
    perceived = classical_estimates(data, max_slope)
    estimates = {"true map": data.cost, "terrain.perceive": perceived}
    for risk in sorted(set(args.risk) - {0.0}):
        estimates[f"terrain.perceive, r={risk:g}"] = with_margin(perceived, risk)
    for threshold in args.threshold:
        for risk in args.risk:
            estimates[f"learned, t={threshold:g} r={risk:g}"] = costs_from_output(output, threshold, risk)
    rows = {}
    print(f"{args.dataset}: {len(data)} {args.split} samples, {data.starts.shape[1]} starts each")
    print(f"  {'map planned on':26s} {'accuracy':>9s} {'success':>8s} {'%Opt':>6s} {'obst. P':>8s} {'obst. R':>8s} {'F1':>6s}"
          + "".join(f" {kind:>11s}" for kind in FAILURES) + f" {'s':>6s}")  # fmt: skip
    policies = {f"vin-perception {weights}": load_network(weights, "vin-perception", *layout, "cpu")[:2]
                for weights in args.vin_perception}  # fmt: skip
    for risk in args.vi_risk if args.corner_price else ():
        for corner in args.corner_price:
            untrained = planning_on_perception(args.weights, *layout, risk=risk, corner_price=corner)
            policies[f"value iteration, r={risk:g} c={corner:g}"] = untrained.eval(), model_config("vin-perception", *layout)
    recovered = obstacle_recovery(data.cost, costs_from_output(output, 0.5))
    learned_obstacles = {f"obstacle_{name}": recovered[name] for name in ("precision", "recall", "f1")}

    def report(name: str, row: dict, started: float) -> None:
        rows[name] = row
        print(f"  {name:26s} {row['accuracy']:8.1%} {row['success']:8.1%} {row['optimal']:6.1%} {row['obstacle_precision']:8.1%} "
              f"{row['obstacle_recall']:8.1%} {row['obstacle_f1']:6.3f}" + "".join(f" {row[kind]:11.1%}" for kind in FAILURES)
              + f" {time.perf_counter() - started:6.1f}")  # fmt: skip

    for name, costs in estimates.items():
        started = time.perf_counter()
        actions = planned_actions(costs, data.goals)
        report(name, {**score_estimate(costs, data, actions), **failure_kinds(actions, data)}, started)
    for name, (policy, policy_config) in policies.items():
        started = time.perf_counter()
        actions = greedy_action_maps(policy, policy_config, data, torch.device("cpu"))
        report(name, {**learned_obstacles, **score_actions(actions, data), **failure_kinds(actions, data)}, started)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": vars(args), "scores": rows}, handle, indent=1)


if __name__ == "__main__":
    main()
