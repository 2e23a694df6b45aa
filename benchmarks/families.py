"""One set of weights on the test split of each of several datasets: success per map family.

    python benchmarks/families.py --model dbcnn-coord-ctx --weights dbcnn-coord-ctx-grid64 dbcnn-coord-ctx-mix64 \\
        --dataset data/mix/rects64 data/mix/random64 data/mix/maze64 data/mix/vin64 --json families.json

For every (weights, dataset) pair: accuracy (ties), strict accuracy, success
and %Opt of greedy rollouts from every stored start of the dataset's whole
test split (``learned.evaluation``), and whether the dataset was among the
weights' training data ("trained on": its test split is still held out;
"unseen": the family was never trained on).  Datasets of one generator and
seed share their maps, so a dataset whose hash is not among the weights'
training data may still share maps with it if it was built with the same
generator, parameters and seed: build evaluation datasets with a seed no
training set used.
"""

from __future__ import annotations

import argparse
import json

import torch

from learned.datasets import open_dataset
from learned.evaluation import evaluate
from learned.trainset import dataset_hash, from_dataset
from learned.weights import find, load_network


def trained_on(sidecar: dict) -> set[str]:
    """The content hashes of the datasets the weights were trained on (the parts of a mixture)."""
    source = sidecar.get("dataset") or {}
    return {part["sha256"] for part in source.get("parts", [source]) if "sha256" in part}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--weights", nargs="+", required=True, help="shipped names or files")
    parser.add_argument("--dataset", nargs="+", required=True)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"  {'weights':28s} {'dataset':22s} {'seen':10s} {'accuracy':>9s} {'strict':>7s} {'success':>8s} {'%Opt':>6s} {'rollouts':>9s}")
    for weights in args.weights:
        sidecar = find(weights, args.model).sidecar
        for directory in args.dataset:
            dataset = open_dataset(directory)
            data = from_dataset(dataset, "test")
            network, config, device = load_network(weights, args.model, data.image_channels, data.cell_px, "cpu")
            scores = evaluate(network, config, data, device)
            seen = "trained on" if dataset_hash(dataset) in trained_on(sidecar) else "unseen"
            rows.append({"weights": weights, "dataset": directory, "seen": seen, **scores})
            print(f"  {weights:28s} {directory:22s} {seen:10s} {scores['accuracy']:8.1%} {scores['strict_accuracy']:7.1%} "
                  f"{scores['success']:7.1%} {scores['optimal']:6.1%} {scores['rollouts']:9d}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": vars(args), "rows": rows}, handle, indent=1)


if __name__ == "__main__":
    main()
