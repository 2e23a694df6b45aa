"""A policy's accuracy by the cell's distance to the goal: where on the map a network stops knowing the way.

    python benchmarks/accuracy_by_distance.py --model dbcnn --checkpoint reproduction/medium/runs/grid/dbcnn \\
        --dataset data/paper-grid64-m
    python benchmarks/accuracy_by_distance.py --model dbcnn-coord-ctx --weights auto --dataset data/paper-grid64-m

The network is either trained weights (``--weights``: a shipped name, ``auto``
or a file) or a training run still going (``--checkpoint``: its directory;
the best validation epoch's weights when the run keeps them, else the last
epoch's).  Every labelled cell of the split is binned by its Chebyshev
distance to the goal (``--edges``); per bin, the share of the labelled cells
and the accuracy with ties (any optimal action counts), as docs/models.md
defines it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from learned.checkpoint import checkpoint_network
from learned.datasets import open_dataset
from learned.evaluation import greedy_action_maps
from learned.policy_scores import accuracy_counts
from learned.trainset import held_out_split
from learned.weights import load_network


def goal_distance(shape: tuple[int, int], goal: np.ndarray) -> np.ndarray:
    """(h, w) Chebyshev distance of every cell to ``goal``."""
    rows, cols = np.indices(shape)
    return np.maximum(abs(rows - goal[0]), abs(cols - goal[1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--weights", help="shipped name, auto, or a weights file")
    source.add_argument("--checkpoint", type=Path, help="directory of a training run")
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--split", default="test", choices=["test", "validation"])
    parser.add_argument("--validation", type=float, default=0.1,
                        help="with --split validation: the validation fraction the weights were trained with")
    parser.add_argument("--max-maps", type=int, default=None,
                        help="with --split validation: the --max-maps the weights were trained with")
    parser.add_argument("--edges", type=int, nargs="+", default=[1, 6, 12, 23], help="lower ends of the distance bins")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dataset = open_dataset(args.dataset)
    data = held_out_split(dataset, args.split, args.validation, args.max_maps)
    if args.checkpoint:
        network, config, _ = checkpoint_network(args.checkpoint)
        device = torch.device("cpu")
    else:
        network, config, device = load_network(args.weights, args.model, data.image_channels, data.cell_px, "cpu")
    actions = greedy_action_maps(network, config, data, device)
    labelled = data.action_mask != 0
    distance = np.stack([goal_distance(data.label.shape[1:], goal) for goal in data.goals])
    edges = [*args.edges, int(distance.max()) + 1]
    rows = []
    print(f"{args.dataset} ({args.split}, {len(data)} maps): {args.model} from {args.checkpoint or args.weights}")
    print(f"  {'cells from goal':16s} {'share':>7s} {'accuracy':>9s}")
    for low, high in zip(edges[:-1], edges[1:]):
        cells = (distance >= low) & (distance < high)
        hits, count = accuracy_counts(actions[cells], data.action_mask[cells])
        share, accuracy = count / labelled.sum(), hits / count if count else float("nan")
        rows.append({"from": low, "to": high - 1, "share": float(share), "accuracy": float(accuracy)})
        print(f"  {f'{low}-{high - 1}':16s} {share:7.1%} {accuracy:9.1%}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": {k: str(v) for k, v in vars(args).items()}, "bins": rows}, handle, indent=1)


if __name__ == "__main__":
    main()
