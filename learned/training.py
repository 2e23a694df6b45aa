"""Imitation training of the planners' networks on expert datasets.

Loss (the paper's Eq. 7, with ties): at every labelled cell the network's
softmax over the 8 actions should put its mass on the *set* of optimal
actions, so the per-cell loss is ``-log sum_{a optimal} softmax(Q)_a``; with
one optimal action this is the paper's cross-entropy against the one-hot
label.  The loss is the mean over the labelled cells of the batch (all
reachable free cells but the goal, or with ``cells="path"`` only those on the
expert paths from the stored starts), plus ``l2 * sum(w**2)`` over the
weight tensors (biases excluded): the L2 term of Eq. 7, squared as usual.
Optimiser: Adam (or RMSProp, the VIN paper's), learning rate
``lr * lr_decay ** epoch``, gradients optionally clipped to a total L2 norm
of ``grad_clip`` (VIN's 80 recurrent steps can produce rare huge ones).  Training flushes
subnormal floats to zero (``torch.set_flush_denormal``), which keeps late
epochs as fast as early ones on the CPU.  ``precision`` (:mod:`learned.precision`)
runs the forward pass in bf16 autocast where the hardware has bf16; the loss
and Adam stay in fp32.

``vin-perception`` is the exception: it plans by value iteration, so it is
not taught the optimal move; its loss is the perception loss of its cost
estimate plus :func:`safe_move_loss`, which asks only that no move the true
map forbids be likely, and early stopping watches its validation success
(:func:`watched_metric`).

Validation: :func:`train` holds out the last ``validation`` fraction of the
training split's maps (whole maps, so no map is on both sides); they are
scored after every epoch and never trained on.  With ``patience=N`` training
stops once the best validation accuracy has gained less than
:data:`MIN_GAIN` over the last N epochs, and the saved weights are those of
the best validation epoch (without a validation set: the last epoch's).
A fine-tuning run (``init``) scores its starting weights first, as epoch 0
of its history, and keeps them if no epoch beats them.

A run directory holds ``checkpoint.json`` and the tensor file it names
(``checkpoint-<hash>.safetensors``, :mod:`learned.checkpoint`; written after every epoch), ``metrics.csv`` / ``metrics.json`` / ``metrics.png``
(one row per epoch: epoch time, loss, train/validation/test accuracy, strict
accuracy, success rate, %Opt, and the modal action share of the validation
split, or without one of the scored test samples, which flags a run that
collapsed to one output) and, at
the end, ``weights.safetensors`` + ``weights.json``.
``resume=True`` continues from the last checkpoint; on the CPU with the same
seed the resumed run is bit-for-bit the uninterrupted one (data order comes
from a numpy generator whose state is checkpointed; nothing else is random
after initialisation).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from planners.versions import roverbench_version
from terrain.moves import forbidden_moves

from . import atomic, checkpoint
from .datasets import open_dataset
from .evaluation import evaluate, to_device
from .inputs import batch_inputs
from .models import PERCEPTION, NetworkConfig, model_config, trainable
from .networks import bellman_init, build_network, memory_format, parameter_count, resolve_device
from .perception import evaluate_perception, perception_loss
from .precision import PRECISIONS, PrecisionError, autocast, resolve_precision
from .progress import Progress
from .trainset import TrainingSet, concatenate, training_splits
from .weights import find, load_into, save_weights

CELL_CHOICES = ("all", "path")
OPTIMIZERS = ("adam", "rmsprop")
VIN_INITS = ("bellman", "random")
SPLITS = ("train", "validation", "test")
METRICS = ("accuracy", "strict_accuracy", "success", "optimal")
HISTORY_FIELDS = ("epoch", "epoch_seconds", "eval_seconds", "loss", *(f"{s}_{m}" for m in METRICS for s in SPLITS),
                  "modal_action_share")  # fmt: skip
#: A run whose watched split gets one action at this share of its labelled cells or more has collapsed to a constant
#: output (healthy grid policies: 0.15-0.25; DCNN collapsed at lr 2e-3: 1.0).
COLLAPSED_SHARE = 0.95
POLICY_LOSS = "mean over labelled cells of -log(sum of softmax over optimal actions) + l2 * sum(weights**2)"
PERCEPTION_LOSS = ("mean over cells of the obstacle logit's binary cross-entropy + mean over free cells of "
                   "(log cost - estimate)**2 + l2 * sum(weights**2)")  # fmt: skip
#: The architecture trained on safe moves rather than by imitation (:func:`safe_move_loss`).
SAFE_MOVES = "vin-perception"
SAFE_MOVES_LOSS = ("the perception loss of its estimate + mean over labelled cells of -log(sum of softmax over "
                   "the moves the true map allows) + l2 * sum(weights**2)")  # fmt: skip
#: metrics.png is redrawn after an epoch at most this often (drawing it took 2-7 s here) and always at the end.
PLOT_INTERVAL_S = 60.0
#: Early stopping: the least gain in the best validation score (0.2 points of accuracy, or of success where
#: :func:`watched_metric` says so) over ``patience`` epochs that continues a run.
MIN_GAIN = 0.002
#: Fields of :class:`TrainConfig` a resume may change: how long to train and on what, not what is trained.
RESUMABLE_CHANGES = ("epochs", "device", "threads", "patience", "precision", "validation")
#: What runs checkpointed before a field existed did, for every field added since (a resume compares with these).
LEGACY_RUN_KEY = {"optimizer": "adam", "grad_clip": None, "vin_init": "random"}


class TrainingError(ValueError):
    """A training run that cannot start or resume as asked."""


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one run; all but :data:`RESUMABLE_CHANGES` must match on resume.

    A resume keeps the run's precision (``auto`` adopts it; an explicit other
    one is refused); ``validation`` enters through the data record.
    """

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
    precision: str = "auto"
    validation: float = 0.1
    optimizer: str = "adam"
    grad_clip: float | None = None
    vin_init: str = "bellman"
    patience: int | None = None

    def __post_init__(self) -> None:
        if self.model not in trainable():
            raise TrainingError(f"unknown model {self.model!r}; known: {', '.join(trainable())}")
        if self.model == PERCEPTION and self.cells != "all":
            raise TrainingError("perception learns the cost of every cell; cells='path' applies to the policies only")
        if self.cells not in CELL_CHOICES:
            raise TrainingError(f"cells must be one of {CELL_CHOICES}; got {self.cells!r}")
        for name in ("epochs", "batch_size", "eval_maps", "vin_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TrainingError(f"{name} must be a positive integer; got {value!r}")
        for name in ("max_maps", "threads", "patience"):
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
        if self.optimizer not in OPTIMIZERS:
            raise TrainingError(f"optimizer must be one of {', '.join(OPTIMIZERS)}; got {self.optimizer!r}")
        if self.grad_clip is not None and not (isinstance(self.grad_clip, (int, float)) and self.grad_clip > 0):
            raise TrainingError(f"grad_clip must be a positive number or None; got {self.grad_clip!r}")
        if self.vin_init not in VIN_INITS:
            raise TrainingError(f"vin_init must be one of {', '.join(VIN_INITS)}; got {self.vin_init!r}")
        if self.precision not in PRECISIONS:
            raise TrainingError(f"precision must be one of {', '.join(PRECISIONS)}; got {self.precision!r}")
        if isinstance(self.validation, bool) or not isinstance(self.validation, (int, float)) or not 0 <= self.validation < 1:
            raise TrainingError(f"validation must be a fraction in [0, 1); got {self.validation!r}")
        if self.patience is not None and self.validation == 0:
            raise TrainingError("patience needs a validation split (validation > 0) to watch")

    def run_key(self) -> dict:
        """The fields that define the run (a resume must not change them); ``vin_init`` only for VIN."""
        key = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in RESUMABLE_CHANGES}
        if self.model != "vin":
            del key["vin_init"]
        return key

    def matches(self, stored_key: dict) -> bool:
        """Whether a checkpoint's run key is this run's; keys written before a field existed mean its old behaviour."""
        legacy = {name: value for name, value in LEGACY_RUN_KEY.items() if name != "vin_init" or self.model == "vin"}
        return {**legacy, **stored_key} == self.run_key()


def make_optimizer(config: TrainConfig, network: torch.nn.Module) -> torch.optim.Optimizer:
    """Adam or RMSProp over every parameter at ``config.lr``."""
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(network.parameters(), lr=config.lr)
    return torch.optim.Adam(network.parameters(), lr=config.lr)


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


def safe_move_loss(q: torch.Tensor, forbidden: torch.Tensor, cells: torch.Tensor) -> torch.Tensor:
    """Mean over ``cells`` of -log(total softmax probability of the moves the true map allows).

    ``forbidden`` (B, 8, h, w) bool (:func:`terrain.moves.forbidden_moves`).
    A greedy rollout fails by a forbidden move; this loss asks only that none
    be likely, not which legal move is best (the value iteration decides
    that).  Computed from the allowed moves, not as log(1 - P(forbidden)),
    which loses its gradient exactly where a forbidden move is near certain.
    It is :func:`tie_loss` with the allowed moves as the good set.
    """
    return tie_loss(q, ~forbidden, cells)


def optimal_bits(action_mask: np.ndarray) -> np.ndarray:
    """(B, 8, h, w) bool from (B, h, w) 8-bit optimal-action masks (bit a = action a)."""
    bits = np.unpackbits(action_mask[..., None], axis=-1, bitorder="little")
    return np.moveaxis(bits, -1, 1).astype(bool)


def l2_penalty(network: torch.nn.Module) -> torch.Tensor:
    """Sum of squares of the weight tensors, biases and normalisation scales left out: the L2 term of the loss."""
    return sum(p.pow(2).sum() for p in network.parameters() if p.ndim > 1)


@dataclass(frozen=True)
class Step:
    """What one optimiser step needs besides the batch."""

    network: torch.nn.Module
    optimizer: torch.optim.Optimizer
    config: NetworkConfig
    device: torch.device
    l2: float
    precision: str = "fp32"
    grad_clip: float | None = None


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
        with autocast(step.precision, step.device):
            x = to_device(network_inputs(data, rows, step.config), step.device, step.config)
            output = step.network(x, with_estimate=True) if step.config.arch == SAFE_MOVES else step.network(x)
        loss = batch_loss(output, data, rows, cells, step)
        if step.l2:
            loss = loss + step.l2 * l2_penalty(step.network)
        step.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if step.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(step.network.parameters(), step.grad_clip)
        step.optimizer.step()
        total += float(loss.detach())
        if after_step is not None:
            after_step(batch, total / (batch + 1))
    return total


def network_inputs(data: TrainingSet, rows: np.ndarray, config: NetworkConfig) -> np.ndarray:
    """What the network reads for these samples: the image (perception) or image, goal and coordinates (a policy)."""
    if config.arch == PERCEPTION:
        return np.ascontiguousarray(data.images[rows], dtype=np.float32)
    return batch_inputs(data.images[rows], data.goals[rows], data.cell_px, config.coords)


def batch_loss(
    output: torch.Tensor | tuple[torch.Tensor, torch.Tensor], data: TrainingSet, rows: np.ndarray, cells: np.ndarray, step: Step
) -> torch.Tensor:
    """The loss of these samples (:func:`loss_description` says which): the tie-aware policy loss on their ``cells``,
    the perception loss on their true costs, or for ``vin-perception`` (Q, estimate) both of its terms."""
    def on_device(array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).to(step.device)

    if step.config.arch == PERCEPTION:
        return perception_loss(output.float(), on_device(data.cost[rows]))
    if step.config.arch == SAFE_MOVES:
        q, estimate = output
        forbidden = on_device(forbidden_moves(data.cost[rows]))
        return perception_loss(estimate.float(), on_device(data.cost[rows])) + safe_move_loss(q.float(), forbidden, on_device(cells[rows]))
    return tie_loss(output.float(), on_device(optimal_bits(data.action_mask[rows])), on_device(cells[rows]))


def loss_description(arch: str) -> str:
    """What :func:`batch_loss` minimises for this architecture, in words (the weights sidecar records it)."""
    return {PERCEPTION: PERCEPTION_LOSS, SAFE_MOVES: SAFE_MOVES_LOSS}.get(arch, POLICY_LOSS)


def watched_metric(arch: str) -> str:
    """The validation score that early stopping watches and that picks the saved epoch: success for ``vin-perception``
    (its value iteration fixes the route; training only keeps it off forbidden moves), accuracy for the rest."""
    return "success" if arch == SAFE_MOVES else "accuracy"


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


def spread_rows(rows: int, count: int) -> np.ndarray:
    """``count`` row indices spread evenly over ``rows`` (all of them if fewer): every part of a mixture is scored."""
    return np.unique(np.linspace(0, rows - 1, min(count, rows)).round().astype(np.int64))


def stop_reason(history: list[dict], patience: int | None, metric: str = "accuracy") -> str | None:
    """``"patience"`` once the best validation ``metric`` gained less than :data:`MIN_GAIN` over the last ``patience`` epochs."""
    if patience is None or len(history) <= patience:
        return None
    scores = [row[f"validation_{metric}"] for row in history]
    return "patience" if max(scores) - max(scores[:-patience]) < MIN_GAIN else None


def best_epoch(history: list[dict], metric: str = "accuracy") -> int:
    """The epoch of the highest validation ``metric``, the earliest on a tie (0: a fine-tuning run's starting weights)."""
    scores = [row[f"validation_{metric}"] for row in history]
    return int(history[int(np.argmax(scores))]["epoch"])


def _write_history(out: Path, history: list[dict], plot: bool, marked: int | None, watched: str = "accuracy") -> None:
    with atomic.replacing(out / "metrics.csv") as scratch, scratch.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows(history)
    atomic.write_json(out / "metrics.json", history)
    if plot:
        from .plots import plot_history

        plot_history(history, out / "metrics.png", best_epoch=marked, watched=watched)


def _state_copy(network: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The network's tensors, detached and on the CPU: the best epoch's weights, kept while training goes on."""
    return {name: tensor.detach().cpu().clone() for name, tensor in network.state_dict().items()}


def _ignore(label: str, done: int, total: int, note: str) -> None:
    """The progress callback of a run that reports to no one."""


def _check_samples(splits: dict[str, TrainingSet]) -> None:
    layouts = {(data.image_channels, data.cell_px) for data in splits.values()}
    if len(layouts) > 1:
        raise TrainingError(f"the {', '.join(splits)} samples differ in image channels or cell_px")


def _precision(config: TrainConfig, device: torch.device) -> str:
    try:
        return resolve_precision(config.precision, device)
    except PrecisionError as error:
        raise TrainingError(str(error)) from None


def _epoch_row(epoch: int, epoch_seconds: float | None, eval_seconds: float, loss: float | None, scores: dict[str, dict]) -> dict:
    """One row of the history; epoch 0 (the starting weights, not trained) has no epoch time and no loss."""
    seconds = None if epoch_seconds is None else round(epoch_seconds, 3)
    row = {"epoch": epoch, "epoch_seconds": seconds, "eval_seconds": round(eval_seconds, 3), "loss": loss}
    for split in SPLITS:
        for metric in METRICS:
            row[f"{split}_{metric}"] = scores[split][metric] if split in scores else None
    row["modal_action_share"] = scores[watched_split(row)]["modal_action_share"]
    return row


def watched_split(row: dict) -> str:
    """The split an epoch's progress note and collapse flag are about: validation where the run holds one out."""
    return "validation" if row["validation_accuracy"] is not None else "test"


def collapsed(row: dict) -> bool | None:
    """Whether the epoch's network gives one action nearly everywhere (:data:`COLLAPSED_SHARE`); None for rows from before the field."""
    share = row.get("modal_action_share")
    return None if share is None else bool(share >= COLLAPSED_SHARE)


def _scores_note(row: dict) -> str:
    split = watched_split(row)
    loss = "starting weights" if row["loss"] is None else f"loss {row['loss']:.4f}"
    note = f"{loss}, {split} acc {row[f'{split}_accuracy']:.3f}, {split} success {row[f'{split}_success']:.3f}"
    return note + (f", one action at {row['modal_action_share']:.0%} of its cells: collapsed" if collapsed(row) else "")


def fit(
    config: TrainConfig,
    train_set: TrainingSet,
    test_set: TrainingSet,
    out: str | Path,
    *,
    validation_set: TrainingSet | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    callback: Callable[[int, int, int], None] | None = None,
    command: str | None = None,
    plot: bool = True,
) -> dict:
    """Train ``config.model`` on ``train_set``, scoring every split every epoch; returns the weights sidecar.

    ``validation_set`` (never trained on) is what ``config.patience`` watches
    and what picks the saved weights; ``progress``
    (:data:`learned.progress.Progress`) is told, per epoch, the optimiser
    steps done with the running loss, then the scores;
    ``callback(epoch, batch, batches)`` runs after every optimiser step;
    ``plot=False`` never draws metrics.png.
    """
    out = Path(out)
    if not resume and (out / checkpoint.STATE).exists():
        raise TrainingError(
            f"{out}: already holds a run; pass resume=True (--resume) to continue it or choose another output directory"
        )
    splits = {"train": train_set, "validation": validation_set, "test": test_set}
    splits = {name: data for name, data in splits.items() if data is not None}
    _check_samples(splits)
    if config.patience is not None and validation_set is None:
        raise TrainingError("patience needs a validation set to watch")
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    # Weights that L2 drives towards zero turn subnormal, and CPU arithmetic on
    # subnormals is slow enough to make late epochs several times slower.
    torch.set_flush_denormal(True)
    try:
        device = resolve_device(config.device)
    except ValueError as error:
        raise TrainingError(str(error)) from None
    precision = _precision(config, device)
    try:
        out.mkdir(parents=True, exist_ok=True)  # before the first epoch, not after it: a path that cannot be one fails at once
    except OSError as error:
        raise TrainingError(f"{out}: cannot create the run directory ({error.strerror or error})") from None
    net_config = model_config(config.model, train_set.image_channels, train_set.cell_px, config.vin_iterations)
    torch.manual_seed(config.seed)
    network = build_network(net_config)
    if net_config.arch == "vin" and config.vin_init == "bellman":
        bellman_init(network)
    network = network.to(device, memory_format=memory_format(net_config))
    init = start_from(network, config.init) if config.init is not None and not resume else None
    optimizer = make_optimizer(config, network)
    rng = np.random.default_rng(config.seed)
    data_key = {name: data.source for name, data in splits.items()}
    history: list[dict] = []
    best: dict[str, torch.Tensor] | None = None
    first_epoch = 0
    if resume:
        tensors, document = checkpoint.read_checkpoint(out)
        if not config.matches(document.get("run") or {}) or document.get("data") != data_key:
            raise TrainingError(
                f"{out}: the checkpoint is of another run (different hyperparameters or dataset); use a new --out"
            )
        trained_in = document.get("precision", "fp32")  # runs from before the precision option were fp32
        precision = trained_in if config.precision == "auto" else precision  # auto continues in the run's precision
        if trained_in != precision:
            raise TrainingError(f"{out}: the run trained in {trained_in}, this resume would use {precision}; "
                                f"pass --precision {trained_in} to continue it")  # fmt: skip
        checkpoint.restore(network, optimizer, tensors, document)
        rng.bit_generator.state = document["numpy_rng"]
        history, first_epoch = document["history"], int(document["epoch"])
        init = document.get("init")
        best = checkpoint.tensors_under(tensors, "best") or None
    cells = train_set.action_mask != 0 if config.cells == "all" else train_set.expert_path_cells()
    scored = {name: data if name == "validation" else data.subset(spread_rows(len(data), config.eval_maps)) for name, data in splits.items()}
    batches = -(-len(train_set) // config.batch_size)
    report = progress or _ignore
    step = Step(network, optimizer, net_config, device, config.l2, precision, config.grad_clip)
    watched = watched_metric(net_config.arch)
    scorer = evaluate_perception if net_config.arch == PERCEPTION else evaluate
    if init is not None and not resume and validation_set is not None:
        # Fine-tuning can make its start worse: epoch 0 scores the starting weights, kept if no epoch beats them.
        report(f"{config.model} start", 0, 1, "scoring the starting weights")
        started = time.perf_counter()
        scores = {name: scorer(network, net_config, data, device) for name, data in scored.items()}
        history.append(_epoch_row(0, None, time.perf_counter() - started, None, scores))
        report(f"{config.model} start", 1, 1, _scores_note(history[-1]))
        best = _state_copy(network)
    last_plot = -math.inf
    for epoch in range(first_epoch, config.epochs):
        if stop_reason(history, config.patience, watched):
            break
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
        total_loss = train_one_epoch(step, train_set, cells, order, config.batch_size, after_step)
        epoch_seconds = time.perf_counter() - started
        report(label, batches, batches, f"loss {total_loss / batches:.4f}, evaluating")
        started = time.perf_counter()
        scores = {name: scorer(network, net_config, data, device) for name, data in scored.items()}
        row = _epoch_row(epoch + 1, epoch_seconds, time.perf_counter() - started, total_loss / batches, scores)
        history.append(row)
        report(label, batches, batches, _scores_note(row))
        if validation_set is not None and best_epoch(history, watched) == epoch + 1:
            best = _state_copy(network)
        state = {
            "epoch": epoch + 1,
            "model": config.model,
            "network": net_config.to_json(),
            "run": config.run_key(),
            "data": data_key,
            "precision": precision,
            "history": history,
            "numpy_rng": rng.bit_generator.state,
            "init": init,
        }
        extra = {f"best.{name}": tensor for name, tensor in (best or {}).items()}
        checkpoint.save_checkpoint(out, network, optimizer, state, extra)
        redraw = plot and time.perf_counter() - last_plot >= PLOT_INTERVAL_S
        _write_history(out, history, redraw, best_epoch(history, watched) if validation_set is not None else None, watched)
        last_plot = time.perf_counter() if redraw else last_plot
    if history:
        _write_history(out, history, plot, best_epoch(history, watched) if validation_set is not None else None, watched)
    chosen = best_epoch(history, watched) if validation_set is not None and history else (history[-1]["epoch"] if history else 0)
    kept = next((row for row in history if row["epoch"] == chosen), None)
    weights = best if validation_set is not None and best is not None else network.state_dict()
    info = {
        "dataset": train_set.source,
        "validation_dataset": validation_set.source if validation_set is not None else None,
        "test_dataset": test_set.source,
        "training": {
            **asdict(config),
            "epochs_done": history[-1]["epoch"] if history else 0,
            "weights_epoch": chosen,
            "stopped_by": stop_reason(history, config.patience, watched) or "epochs",
            "collapsed": collapsed(kept) if kept else None,
            "precision_used": precision,
            "train_seconds": round(sum(r["epoch_seconds"] or 0.0 for r in history), 3),
            "eval_seconds": round(sum(r["eval_seconds"] for r in history), 3),
            "device": str(device),
            "threads": torch.get_num_threads(),
            "command": command,
            "init": init,
            "loss": loss_description(net_config.arch),
            "watched": watched,
        },
        "metrics": kept or {},
        "parameters_total": parameter_count(network),
        "roverbench_version": roverbench_version(),
        "torch_version": torch.__version__,
    }
    return save_weights(out / "weights", weights, config.model, net_config, info).sidecar


def train(config: TrainConfig, dataset: str | Path | Sequence[str | Path], out: str | Path, **options: Any) -> dict:
    """:func:`fit` on the expert dataset in directory ``dataset``: its train split less the validation maps, and its test split.

    Several directories train on their mixture: each split is the union of
    the datasets' splits (``max_maps`` and ``validation`` apply to each).
    ``options`` are :func:`fit`'s keywords (``resume``, ``progress``,
    ``callback``, ``command``, ``plot``).
    """
    directories = [dataset] if isinstance(dataset, (str, Path)) else list(dataset)
    if not directories:
        raise TrainingError("train needs at least one dataset directory")
    resolved = [Path(directory).resolve() for directory in directories]
    if len(set(resolved)) < len(resolved):
        twice = next(directories[i] for i, path in enumerate(resolved) if path in resolved[:i])
        raise TrainingError(f"dataset {twice} is given twice: a mixture holds each dataset once")
    try:  # a split with no maps, a damaged or missing dataset, datasets of different layouts
        each = [training_splits(open_dataset(directory), config.validation, config.max_maps) for directory in directories]
        splits = {name: concatenate([parts[name] for parts in each]) for name in each[0]}
    except ValueError as error:
        raise TrainingError(str(error)) from None
    return fit(config, splits["train"], splits["test"], out, validation_set=splits.get("validation"), **options)
