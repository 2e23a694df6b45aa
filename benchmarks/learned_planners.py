"""Learned planners: epoch time (DB-CNN vs VIN, K = 80) and all-cells Q for one map.

    python benchmarks/learned_planners.py --threads 1 --repeats 5 --dataset data/paper-grid64 --json learned.json

1. Epoch time: every network trains one epoch (the training pass only, the
   paper's ET) on the same 64x64 ``grid-rects-v1`` samples, same batch size,
   same device, in fp32 and in bf16 autocast (VIN also by its textbook
   recurrence, the path before this toolkit's faster one); median over
   repeats, and each path's speed-up over the first.
2. All-cells Q: ``planner.q_values`` on one 64x64 map (input channels built,
   one forward pass, Q copied back as numpy), median over repeats, CPU.
3. With ``--dataset DIR``: every shipped model trained on that dataset, scored
   on its whole test split (accuracy with ties, strict accuracy, success
   rate and %Opt of greedy rollouts from the stored starts).

Weights: the shipped ones (``weights="auto"``); untrained networks take the
same time.  ``--threads`` sets torch's CPU threads (1 by default: on a
shared 2-core machine more threads made convolutions slower, not faster).
Many rovers planned at once, against Dijkstra, are timed by
``benchmarks/many_rovers.py``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numpy as np
import torch

import planners
import terrain
from learned.models import MODELS, model_config
from learned.networks import build_network, memory_format, resolve_device
from learned.precision import native_bf16
from learned.training import Step, train_one_epoch
from learned.trainset import from_maps

MAP_SIZE = 64


def make_samples(count: int, seed: int, starts: int = 8):
    """``count`` 64x64 grid-rects maps with a goal and starts in their largest region, labelled exactly."""
    rng = np.random.default_rng(seed)
    queries = []
    for i in range(count):
        world = terrain.make("grid-rects-v1", size=MAP_SIZE, seed=seed * 100_000 + i)
        region = np.flatnonzero(terrain.largest_region(world.free))
        cells = np.stack(np.unravel_index(rng.choice(region, starts + 1, replace=False), world.shape), axis=-1)
        queries.append((world, (int(cells[0, 0]), int(cells[0, 1])), cells[1:]))
    return queries


#: The timed training paths: the network's forward pass in fp32 or in bf16 autocast, and, for VIN, the
#: recurrence as Tamar et al. write it (``VIN.forward_by_definition``: the fp32 path before the hoisted
#: reward half and the im2col convolutions), the baseline of VIN's speed-up.
VARIANTS = ("fp32", "bf16")
VIN_BASELINE = "fp32-by-definition"


def _variants(model: str) -> tuple[str, ...]:
    return (VIN_BASELINE, *VARIANTS) if model == "vin" else VARIANTS


def epoch_times(samples, device: torch.device, repeats: int, batch_size: int, vin_iterations: int) -> dict[str, dict[str, list[float]]]:
    """model -> training path -> epoch seconds per repeat; repeats alternate between the paths, so drift hits all alike."""
    data = from_maps(samples)
    cells = data.action_mask != 0
    times: dict[str, dict[str, list[float]]] = {}
    for model in MODELS:
        config = model_config(model, data.image_channels, data.cell_px, vin_iterations)
        steps = {}
        for variant in _variants(model):
            torch.manual_seed(0)
            network = build_network(config).to(device, memory_format=memory_format(config))
            if variant == VIN_BASELINE:
                network.forward = network.forward_by_definition
            precision = "bf16" if variant == "bf16" else "fp32"
            steps[variant] = Step(network, torch.optim.Adam(network.parameters(), lr=1e-3), config, device, 1e-5, precision)
            train_one_epoch(steps[variant], data.subset(slice(0, batch_size)), cells[:batch_size], np.arange(batch_size), batch_size)
        times[model] = {variant: [] for variant in steps}
        for repeat in range(repeats):
            order = np.random.default_rng(repeat).permutation(len(data))
            for variant, step in steps.items():
                started = time.perf_counter()
                train_one_epoch(step, data, cells, order, batch_size)
                if device.type == "cuda":
                    torch.cuda.synchronize()
                times[model][variant].append(time.perf_counter() - started)
    return times


def timed(function, repeats: int) -> list[float]:
    function()  # warm up: weights loaded, kernels compiled
    out = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        out.append(time.perf_counter() - started)
    return out


def q_times(world, goal, repeats: int) -> dict[str, float]:
    """Median all-cells Q time (ms) of every learned model on one map."""
    out = {}
    for model in MODELS:
        planner = planners.make(model, device="cpu")
        out[model] = 1e3 * statistics.median(timed(lambda p=planner: p.q_values(world, goal), repeats))
    return out


def held_out_scores(directory: str) -> dict[str, dict[str, float]]:
    """Every shipped model trained on this very dataset, scored on all of its test split.

    Weights trained on another dataset are skipped: two datasets of the same
    generator and seed share their maps (map i is the same map) but split
    them differently, so another dataset's training maps may be test maps here.
    """
    from learned.datasets import open_dataset
    from learned.evaluation import score_actions
    from learned.rollout import greedy_actions
    from learned.trainset import dataset_hash, from_dataset
    from learned.weights import WeightsError, resolve

    dataset = open_dataset(directory)
    data = from_dataset(dataset, "test")
    scores = {}
    for model in MODELS:
        try:
            weights = resolve("auto", model, data.image_channels, data.cell_px)
        except WeightsError:
            continue
        if weights.sidecar["dataset"]["sha256"] != dataset_hash(dataset):
            print(f"  skipped {model}: its weights were trained on another dataset ({weights.sidecar['dataset']['id']}, "
                  f"{weights.sidecar['dataset']['maps']} training maps)")  # fmt: skip
            continue
        planner = planners.make(model, device="cpu")
        actions = np.empty(data.label.shape, dtype=np.int64)
        for i in range(len(data)):
            world = terrain.Terrain(data.cost[i], data.images[i], cell_px=data.cell_px)
            actions[i] = greedy_actions(planner.q_values(world, tuple(int(v) for v in data.goals[i])))
        scores[model] = score_actions(actions, data)
    return scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--maps", type=int, default=64, help="64x64 samples in the timed epoch")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--vin-iterations", type=int, default=80)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--device", default="cpu", help="device of the epoch-time comparison (the query timings are CPU)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    parser.add_argument(
        "--dataset", action="append", default=[], help="also score the shipped weights on this dataset's test split (repeatable)"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)

    samples = make_samples(args.maps, args.seed)
    epochs = epoch_times(samples, device, args.repeats, args.batch_size, args.vin_iterations)
    medians = {model: {variant: statistics.median(values) for variant, values in paths.items()} for model, paths in epochs.items()}
    native = "has" if native_bf16(device) else "has no"
    print(f"epoch time, {args.maps} samples of {MAP_SIZE}x{MAP_SIZE}, batch {args.batch_size}, {device} ({native} bf16 "
          f"arithmetic), K={args.vin_iterations} (median of {args.repeats}; speed-up over the first path):")  # fmt: skip
    for model, paths in medians.items():
        first = next(iter(paths.values()))
        cells = "   ".join(f"{variant} {seconds:6.2f} s ({first / seconds:4.2f}x)" for variant, seconds in paths.items())
        print(f"  {model:16s} {cells}")

    world, goal, _ = make_samples(1, args.seed + 1)[0]
    queries = q_times(world, goal, max(args.repeats, 20))
    print(f"Q for all cells of one {MAP_SIZE}x{MAP_SIZE} map, CPU, {args.threads} thread(s), median of {max(args.repeats, 20)}:")
    for name, ms in queries.items():
        print(f"  {name:16s} {ms:9.2f} ms")
    held_out = {}
    for directory in args.dataset:
        held_out[directory] = held_out_scores(directory)
        print(f"held-out test split of {directory} (stored starts, drawn uniformly from the cells that reach the goal):")
        print(f"  {'planner':16s} {'accuracy':>9s} {'strict':>7s} {'success':>8s} {'%Opt':>6s} {'rollouts':>9s}")
        for model, row in held_out[directory].items():
            print(
                f"  {model:16s} {row['accuracy']:8.1%} {row['strict_accuracy']:7.1%} {row['success']:7.1%} {row['optimal']:6.1%} {row['rollouts']:9d}"
            )
    if args.json:
        record = {
            "machine": {
                "python": platform.python_version(),
                "torch": torch.__version__,
                "processor": platform.processor(),
                "threads": args.threads,
                "native_bf16": native_bf16(device),
            },
            "args": vars(args),
            "epoch_seconds": epochs,
            "queries": queries,
            "held_out": held_out,
        }
        with open(args.json, "w") as handle:
            json.dump(record, handle, indent=1)


if __name__ == "__main__":
    main()
