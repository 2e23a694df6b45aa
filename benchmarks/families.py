"""One set of weights on the test split of each of several datasets: success per map family.

    python benchmarks/families.py --model dbcnn-coord-ctx --weights dbcnn-coord-ctx-grid64 dbcnn-coord-ctx-mix64 \\
        --dataset data/mix/rects64 data/mix/random64 data/mix/maze64 data/mix/vin64 --json families.json
    python benchmarks/families.py --model vin --checkpoint runs/vin-mix64 --dataset data/mix/maze64
    python benchmarks/families.py --model vin --weights vin-grid64 --vin-iterations 160 --dataset data/mix/maze64

The networks are trained weights (``--weights``: shipped names or files),
training runs still going (``--checkpoint``: their directories; the best
validation epoch's weights where a run keeps them, else the last epoch's),
or both.
For every (network, dataset) pair: accuracy (ties), strict accuracy, success
and %Opt of greedy rollouts from every stored start of the dataset's whole
test split (``learned.evaluation``), and whether the dataset was among the
weights' training data ("trained on": its test split is still held out;
"unseen": the family was never trained on).  Datasets of one generator and
seed share their maps, so a dataset whose hash is not among the weights'
training data may still share maps with it if it was built with the same
generator, parameters and seed: build evaluation datasets with a seed no
training set used, or, where the training set is the same preset and seed
with fewer maps, skip its maps with ``--first-map`` (its map count).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import torch

from learned.checkpoint import checkpoint_network
from learned.datasets import open_dataset
from learned.evaluation import evaluate
from learned.models import NetworkConfig
from learned.networks import run_vin_with
from learned.trainset import TrainingSet, dataset_hash, from_dataset
from learned.weights import find, load_network


def trained_on(source: dict) -> set[str]:
    """The content hashes of the datasets in a sidecar's or checkpoint's training-data record (a mixture's parts)."""
    return {part["sha256"] for part in source.get("parts", [source]) if "sha256" in part}


def networks(args: argparse.Namespace, data: TrainingSet) -> Iterator[tuple[str, torch.nn.Module, NetworkConfig, set[str]]]:
    """(name, network, config, hashes of its training datasets) of every ``--weights`` or ``--checkpoint``."""
    for weights in args.weights:
        network, config, _ = load_network(weights, args.model, data.image_channels, data.cell_px, "cpu")
        yield weights, network, with_iterations(network, config, args), trained_on(find(weights, args.model).sidecar.get("dataset") or {})
    for directory in args.checkpoint:
        network, config, document = checkpoint_network(directory)
        yield str(directory), network, with_iterations(network, config, args), trained_on(document["data"]["train"])


def with_iterations(network: torch.nn.Module, config: NetworkConfig, args: argparse.Namespace) -> NetworkConfig:
    """The config of ``network``, run with ``--vin-iterations`` if given (``learned.networks.run_vin_with``)."""
    if args.vin_iterations is None:
        return config
    try:
        return run_vin_with(network, config, args.vin_iterations)
    except ValueError as error:
        raise SystemExit(f"--vin-iterations: {error}") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--weights", nargs="+", default=[], help="shipped names or files")
    parser.add_argument("--checkpoint", nargs="+", type=Path, default=[], help="directories of training runs")
    parser.add_argument("--dataset", nargs="+", required=True)
    parser.add_argument("--vin-iterations", type=int, default=None, help="run a VIN with this K, not its trained one")
    parser.add_argument("--first-map", type=int, default=0, help="score only test maps of this index or higher (a smaller dataset of the same preset and seed made the others)")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if not args.weights and not args.checkpoint:
        parser.error("name the networks: --weights, --checkpoint or both")
    if args.first_map < 0:
        parser.error(f"--first-map must be a map index, 0 or more; got {args.first_map}")
    torch.set_num_threads(args.threads)
    rows = []
    print(f"  {'weights':28s} {'dataset':22s} {'seen':10s} {'accuracy':>9s} {'strict':>7s} {'success':>8s} {'%Opt':>6s} {'rollouts':>9s}")
    for directory in args.dataset:
        dataset = open_dataset(directory)
        if not (dataset.indices("test") >= args.first_map).any():
            raise SystemExit(f"{directory}: no test map has index {args.first_map} or higher")
        data = from_dataset(dataset, "test", first_map=args.first_map)
        for weights, network, config, hashes in networks(args, data):
            scores = evaluate(network, config, data, torch.device("cpu"))
            seen = "trained on" if dataset_hash(dataset) in hashes else "unseen"
            rows.append({"weights": weights, "dataset": directory, "seen": seen, **scores})
            print(f"  {weights:28s} {directory:22s} {seen:10s} {scores['accuracy']:8.1%} {scores['strict_accuracy']:7.1%} "
                  f"{scores['success']:7.1%} {scores['optimal']:6.1%} {scores['rollouts']:9d}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"args": vars(args), "rows": rows}, handle, indent=1, default=str)


if __name__ == "__main__":
    main()
