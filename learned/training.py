"""Imitation training of the planners' networks on expert datasets.

Loss (the paper's Eq. 7, with ties): at every labelled cell the network's
softmax over the 8 actions should put its mass on the *set* of optimal
actions, so the per-cell loss is ``-log sum_{a optimal} softmax(Q)_a``; with
one optimal action this is the paper's cross-entropy against the one-hot
label.  The loss is the mean over the labelled cells of the batch (all
reachable free cells but the goal, or with ``cells="path"`` only those on the
expert paths from the stored starts), plus ``l2 * sum(w**2)`` over the
weight tensors (biases excluded): the L2 term of Eq. 7, squared as usual.
Optimiser: Adam, learning rate ``lr * lr_decay ** epoch``.  Training flushes
subnormal floats to zero (``torch.set_flush_denormal``), which keeps late
epochs as fast as early ones on the CPU.

A run directory holds ``checkpoint.safetensors`` + ``checkpoint.json``
(written after every epoch), ``metrics.csv`` / ``metrics.json`` / ``metrics.png``
(one row per epoch: epoch time, loss, train/test accuracy, strict accuracy,
success rate, %Opt) and, at the end, ``weights.safetensors`` + ``weights.json``.
``resume=True`` continues from the last checkpoint; on the CPU with the same
seed the resumed run is bit-for-bit the uninterrupted one (data order comes
from a numpy generator whose state is checkpointed; nothing else is random
after initialisation).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

from planners.versions import roverbench_version

from . import checkpoint
from .datasets import open_dataset
from .evaluation import evaluate, to_device
from .inputs import batch_inputs
from .models import MODELS, NetworkConfig, model_config
from .networks import build_network, memory_format, parameter_count, resolve_device
from .progress import Progress
from .trainset import TrainingSet, from_dataset
from .weights import find, load_into, save_weights

CELL_CHOICES = ("all", "path")
HISTORY_FIELDS = (
    "epoch",
    "epoch_seconds",
    "eval_seconds",
    "loss",
    "train_accuracy",
    "test_accuracy",
    "train_strict_accuracy",
    "test_strict_accuracy",
    "train_success",
    "test_success",
    "train_optimal",
    "test_optimal",
)


class TrainingError(ValueError):
    """A training run that cannot start or resume as asked."""


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one run; all but ``epochs``, ``device`` and ``threads`` must match on resume."""

    model: str
    epochs: int = 10
    batch_size: int = 16
    lr: float = 1e-3
    lr_decay: float = 1.0
    l2: float = 1e-5
    seed: int = 0
    cells: str = "all"
    max_maps: int | None = None
    eval_maps: int = 128
    vin_iterations: int = 80
    device: str = "auto"
    threads: int | None = None
    init: str | None = None

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise TrainingError(f"unknown model {self.model!r}; known: {', '.join(MODELS)}")
        if self.cells not in CELL_CHOICES:
            raise TrainingError(f"cells must be one of {CELL_CHOICES}; got {self.cells!r}")
        for name in ("epochs", "batch_size", "eval_maps", "vin_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TrainingError(f"{name} must be a positive integer; got {value!r}")
        for name in ("max_maps", "threads"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise TrainingError(f"{name} must be a positive integer or None; got {value!r}")
        if not self.lr > 0 or not self.l2 >= 0 or not 0 < self.lr_decay <= 1:
            raise TrainingError(
                f"need lr > 0, 0 < lr_decay <= 1 and l2 >= 0; got lr={self.lr!r}, lr_decay={self.lr_decay!r}, l2={self.l2!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise TrainingError(f"seed must be a non-negative integer; got {self.seed!r}")
        if self.init is not None and (not isinstance(self.init, str) or not self.init):
            raise TrainingError(f"init must name weights (a shipped name or a file) or be None; got {self.init!r}")

    def run_key(self) -> dict:
        """The fields that define the run (a resume must not change them)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("epochs", "device", "threads")}


def tie_loss(q: torch.Tensor, optimal: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """Mean over ``cells`` of -log(total softmax probability of the optimal actions).

    ``q`` (B, 8, h, w); ``optimal`` (B, 8, h, w) bool; ``cells`` (B, h, w) bool.
    Cells outside ``cells`` get every action marked optimal, so their term is
    exactly 0 and no -inf reaches the gradient.
    """
    optimal = optimal | ~cells[:, None]
    log_all = torch.logsumexp(q, dim=1)
    log_optimal = torch.logsumexp(q.masked_fill(~optimal, float("-inf")), dim=1)
    return (log_all - log_optimal)[cells].mean()


def optimal_bits(action_mask: np.ndarray) -> np.ndarray:
    """(B, 8, h, w) bool from (B, h, w) 8-bit optimal-action masks (bit a = action a)."""
    bits = np.unpackbits(action_mask[..., None], axis=-1, bitorder="little")
    return np.moveaxis(bits, -1, 1).astype(bool)


def l2_penalty(network: torch.nn.Module) -> torch.Tensor:
    return sum(p.pow(2).sum() for name, p in network.named_parameters() if p.ndim > 1)


@dataclass(frozen=True)
class Step:
    """What one optimiser step needs besides the batch."""

    network: torch.nn.Module
    optimizer: torch.optim.Optimizer
    config: NetworkConfig
    device: torch.device
    l2: float


def train_one_epoch(
    step: Step,
    data: TrainingSet,
    cells: np.ndarray,
    order: np.ndarray,
    batch_size: int,
    after_step: Callable[[int, float], None] | None = None,
) -> float:
    """One pass over ``data`` in ``order``, ``batch_size`` samples per step; returns the summed batch loss.

    ``cells`` (N, h, w) marks the cells that enter the loss; ``after_step(batch,
    mean loss so far)`` runs after each step.
    """
    step.network.train()
    total = 0.0
    for batch, begin in enumerate(range(0, len(order), batch_size)):
        rows = order[begin : begin + batch_size]
        x = to_device(
            batch_inputs(data.images[rows], data.goals[rows], data.cell_px, step.config.coords), step.device, step.config
        )
        optimal = torch.from_numpy(optimal_bits(data.action_mask[rows])).to(step.device)
        labelled = torch.from_numpy(cells[rows]).to(step.device)
        loss = tie_loss(step.network(x), optimal, labelled)
        if step.l2:
            loss = loss + step.l2 * l2_penalty(step.network)
        step.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        step.optimizer.step()
        total += float(loss.detach())
        if after_step is not None:
            after_step(batch, total / (batch + 1))
    return total


def start_from(network: torch.nn.Module, source: str) -> dict:
    """Load the weights ``source`` into the fresh ``network`` (fine-tuning); returns their provenance for the sidecar."""
    weights = find(source)
    copied = load_into(network, weights)
    return {
        "weights": weights.name,
        "model": weights.model,
        "sha256": weights.sidecar["sha256"],
        "dataset": weights.sidecar.get("dataset"),
        "epochs": weights.sidecar.get("training", {}).get("epochs_done"),
        "tensors": copied,
    }


def _write_history(out: Path, history: list[dict], plot: bool) -> None:
    with (out / "metrics.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows(history)
    (out / "metrics.json").write_text(json.dumps(history, indent=1) + "\n")
    if plot:
        from .plots import plot_history

        plot_history(history, out / "metrics.png")


def _ignore(label: str, done: int, total: int, note: str) -> None:
    """The progress callback of a run that reports to no one."""


def fit(
    config: TrainConfig,
    train_set: TrainingSet,
    test_set: TrainingSet,
    out: str | Path,
    *,
    resume: bool = False,
    progress: Progress | None = None,
    callback: Callable[[int, int, int], None] | None = None,
    command: str | None = None,
    plot: bool = True,
) -> dict:
    """Train ``config.model`` on ``train_set``, scoring on both sets every epoch; returns the weights sidecar.

    ``progress`` (:data:`learned.progress.Progress`) is told, per epoch, the
    optimiser steps done with the running loss, then the scores;
    ``callback(epoch, batch, batches)`` runs after every optimiser step;
    ``plot=False`` skips redrawing metrics.png after each epoch.
    """
    out = Path(out)
    if not resume and (out / checkpoint.STATE).exists():
        raise TrainingError(
            f"{out}: already holds a run; pass resume=True (--resume) to continue it or choose another output directory"
        )
    if (train_set.image_channels, train_set.cell_px) != (test_set.image_channels, test_set.cell_px):
        raise TrainingError("train and test samples differ in image channels or cell_px")
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    # Weights that L2 drives towards zero turn subnormal, and CPU arithmetic on
    # subnormals is slow enough to make late epochs several times slower.
    torch.set_flush_denormal(True)
    try:
        device = resolve_device(config.device)
    except ValueError as error:
        raise TrainingError(str(error)) from None
    net_config = model_config(config.model, train_set.image_channels, train_set.cell_px, config.vin_iterations)
    torch.manual_seed(config.seed)
    network = build_network(net_config).to(device, memory_format=memory_format(net_config))
    init = start_from(network, config.init) if config.init is not None and not resume else None
    optimizer = torch.optim.Adam(network.parameters(), lr=config.lr)
    rng = np.random.default_rng(config.seed)
    data_key = {"train": train_set.source, "test": test_set.source}
    history: list[dict] = []
    first_epoch = 0
    if resume:
        tensors, document = checkpoint.read_checkpoint(out)
        if document.get("run") != config.run_key() or document.get("data") != data_key:
            raise TrainingError(
                f"{out}: the checkpoint is of another run (different hyperparameters or dataset); use a new --out"
            )
        checkpoint.restore(network, optimizer, tensors, document)
        rng.bit_generator.state = document["numpy_rng"]
        history, first_epoch = document["history"], int(document["epoch"])
        init = document.get("init")
    cells = train_set.action_mask != 0 if config.cells == "all" else train_set.expert_path_cells()
    train_eval = train_set.subset(slice(0, config.eval_maps))
    test_eval = test_set.subset(slice(0, config.eval_maps))
    batches = -(-len(train_set) // config.batch_size)
    report = progress or _ignore
    for epoch in range(first_epoch, config.epochs):
        order = rng.permutation(len(train_set))
        for group in optimizer.param_groups:
            group["lr"] = config.lr * config.lr_decay**epoch
        label = f"{config.model} epoch {epoch + 1}/{config.epochs}"
        report(label, 0, batches, "")

        def after_step(batch: int, mean_loss: float, epoch: int = epoch, label: str = label) -> None:
            report(label, batch + 1, batches, f"loss {mean_loss:.4f}")
            if callback is not None:
                callback(epoch, batch, batches)

        started = time.perf_counter()
        step = Step(network, optimizer, net_config, device, config.l2)
        total_loss = train_one_epoch(step, train_set, cells, order, config.batch_size, after_step)
        epoch_seconds = time.perf_counter() - started
        report(label, batches, batches, f"loss {total_loss / batches:.4f}, evaluating")
        started = time.perf_counter()
        scores = {
            "train": evaluate(network, net_config, train_eval, device),
            "test": evaluate(network, net_config, test_eval, device),
        }
        row = {
            "epoch": epoch + 1,
            "epoch_seconds": round(epoch_seconds, 3),
            "eval_seconds": round(time.perf_counter() - started, 3),
        }
        row["loss"] = total_loss / batches
        for split in ("train", "test"):
            for metric in ("accuracy", "strict_accuracy", "success", "optimal"):
                row[f"{split}_{metric}"] = scores[split][metric]
        history.append(row)
        report(label, batches, batches,
               f"loss {row['loss']:.4f}, test acc {row['test_accuracy']:.3f}, test success {row['test_success']:.3f}")  # fmt: skip
        state = {
            "epoch": epoch + 1,
            "model": config.model,
            "network": net_config.to_json(),
            "run": config.run_key(),
            "data": data_key,
            "history": history,
            "numpy_rng": rng.bit_generator.state,
            "init": init,
        }
        checkpoint.save_checkpoint(out, network, optimizer, state)
        _write_history(out, history, plot)
    info = {
        "dataset": train_set.source,
        "test_dataset": test_set.source,
        "training": {
            **asdict(config),
            "epochs_done": len(history),
            "train_seconds": round(sum(r["epoch_seconds"] for r in history), 3),
            "eval_seconds": round(sum(r["eval_seconds"] for r in history), 3),
            "device": str(device),
            "threads": torch.get_num_threads(),
            "command": command,
            "init": init,
            "loss": "mean over labelled cells of -log(sum of softmax over optimal actions) + l2 * sum(weights**2)",
            "optimizer": "Adam",
        },
        "metrics": history[-1] if history else {},
        "parameters_total": parameter_count(network),
        "roverbench_version": roverbench_version(),
        "torch_version": torch.__version__,
    }
    return save_weights(out / "weights", network.state_dict(), config.model, net_config, info).sidecar


def train(config: TrainConfig, dataset: str | Path, out: str | Path, **kwargs) -> dict:
    """:func:`fit` on the train and test splits of the expert dataset in directory ``dataset``."""
    data = open_dataset(dataset)
    return fit(config, from_dataset(data, "train", config.max_maps), from_dataset(data, "test"), out, **kwargs)
