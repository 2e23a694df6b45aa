"""``compare train``: imitation-train a learned planner's network on an expert dataset."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import TYPE_CHECKING

import click

from compare.cli.progress import progress_bars
from compare.cli.run import MAX_SEED, FiniteFloat, Folder, OneLineCommand, OneLineUsageError, interrupted
from learned.models import MODELS, VALUE_ITERATION_ARCHS, trainable

if TYPE_CHECKING:
    from learned.training import TrainConfig


def _command_line(config: TrainConfig, datasets: tuple[str, ...], out: str, resume: bool) -> str:
    """The full command that reproduces this run, every option spelled out (recorded in the weights)."""
    words = ["compare", "train", "--model", config.model]
    for dataset in datasets:
        words += ["--dataset", str(dataset)]
    words += ["--out", str(out)]
    words += ["--epochs", str(config.epochs), "--batch-size", str(config.batch_size), "--lr", repr(config.lr)]
    words += ["--lr-decay", repr(config.lr_decay), "--l2", repr(config.l2)]
    words += ["--seed", str(config.seed), "--cells", config.cells, "--eval-maps", str(config.eval_maps)]
    if config.max_maps is not None:
        words += ["--max-maps", str(config.max_maps)]
    if config.model in MODELS and MODELS[config.model].arch in VALUE_ITERATION_ARCHS:
        words += ["--vin-iterations", str(config.vin_iterations)]
    if config.model == "vin":
        words += ["--vin-init", config.vin_init]
    if config.init is not None:
        words += ["--init", config.init]
    words += ["--optimizer", config.optimizer] + (["--grad-clip", repr(config.grad_clip)] if config.grad_clip else [])
    words += ["--validation", repr(config.validation), "--precision", config.precision]
    if config.patience is not None:
        words += ["--patience", str(config.patience)]
    words += ["--device", config.device] + (["--threads", str(config.threads)] if config.threads else [])
    return shlex.join(words + (["--resume"] if resume else []))


@click.command("train", cls=OneLineCommand)
@click.option("--model", required=True, type=click.Choice(list(trainable())),
              help="Network to train: a policy, or perception (the cost-grid estimate astar-learned-map plans on, and vin-perception starts from).")  # fmt: skip
@click.option(
    "--dataset",
    "dataset",
    required=True,
    multiple=True,
    type=Folder(),
    help="Expert dataset directory (compare dataset build); repeat it to train on the mixture of several.",
)
@click.option("--out", "out", default=None, type=Folder(), help="Run directory [default: runs/<model>].")
@click.option(
    "--epochs",
    "--max-epochs",
    "epochs",
    default=10,
    show_default=True,
    type=click.IntRange(min=1),
    help="Total epochs (also with --resume); with --patience, the most.",
)
@click.option(
    "--patience",
    default=None,
    type=click.IntRange(min=1),
    help="Stop once the best validation accuracy (success for vin-perception) gained < 0.2 points over the last N epochs; keep the best epoch's weights.",
)
@click.option(
    "--validation",
    default=0.1,
    show_default=True,
    type=FiniteFloat(0, 1, max_open=True),
    help="Fraction of the training maps held out for validation (0: none).",
)
@click.option(
    "--precision",
    default="auto",
    show_default=True,
    type=click.Choice(["auto", "fp32", "bf16"]),
    help="Forward pass in bf16 autocast or fp32; auto: bf16 where the CPU or GPU has bf16 arithmetic.",
)
@click.option(
    "--batch-size", default=16, show_default=True, type=click.IntRange(min=1), help="Maps (map, goal samples) per step."
)
@click.option("--lr", default=1e-3, show_default=True, type=FiniteFloat(0, 10, min_open=True), help="Learning rate.")
@click.option(
    "--optimizer", default="adam", show_default=True, type=click.Choice(["adam", "rmsprop"]), help="Optimiser."
)
@click.option(
    "--grad-clip",
    default=None,
    type=FiniteFloat(0, 1e6, min_open=True),
    help="Clip the gradients' total L2 norm to this [default: no clipping].",
)
@click.option(
    "--lr-decay",
    default=1.0,
    show_default=True,
    type=FiniteFloat(0, 1, min_open=True),
    help="Learning-rate factor per epoch.",
)
@click.option(
    "--l2", default=1e-5, show_default=True, type=FiniteFloat(0, 1), help="L2 coefficient on the weights (Eq. 7)."
)
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, MAX_SEED), help="Seeds initialisation and data order.")
@click.option(
    "--cells",
    default="all",
    show_default=True,
    type=click.Choice(["all", "path"]),
    help="Labelled cells per map, or only expert-path cells.",
)
@click.option("--max-maps", default=None, type=click.IntRange(min=1), help="Use only the first N training maps.")
@click.option(
    "--eval-maps", default=128, show_default=True, type=click.IntRange(min=1), help="Samples of the training and test splits scored after each epoch (the validation split is scored whole)."
)
@click.option("--vin-iterations", default=80, show_default=True, type=click.IntRange(min=1), help="K for VIN and vin-perception.")
@click.option(
    "--vin-init",
    default="bellman",
    show_default=True,
    type=click.Choice(["bellman", "random"]),
    help="VIN's start: its recurrence as value iteration (only the reward to learn), or torch's random one.",
)
@click.option("--device", default="auto", show_default=True, help="auto (CUDA if present), cpu, cuda, cuda:1 ...")
@click.option("--threads", default=None, type=click.IntRange(min=1), help="torch CPU threads [default: torch's choice].")
@click.option(
    "--init",
    default=None,
    metavar="WEIGHTS",
    help="Start from these weights (shipped name or file) instead of a fresh initialisation; "
    "the network must hold each of their tensors (dbcnn-coord weights start a dbcnn-coord-ctx run).",
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last checkpoint.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
def train_command(
    model: str,
    dataset: tuple[str, ...],
    out: str | None,
    epochs: int,
    patience: int | None,
    validation: float,
    precision: str,
    batch_size: int,
    lr: float,
    optimizer: str,
    grad_clip: float | None,
    lr_decay: float,
    l2: float,
    seed: int,
    cells: str,
    max_maps: int | None,
    eval_maps: int,
    vin_iterations: int,
    vin_init: str,
    device: str,
    threads: int | None,
    init: str | None,
    resume: bool,
    progress: bool,
) -> None:
    """Train MODEL on DATASET, checkpointing every epoch; writes metrics.csv/json/png and weights.safetensors/json."""
    from learned.checkpoint import STATE, CheckpointError
    from learned.storage import DatasetError
    from learned.training import TrainConfig, TrainingError, train
    from learned.weights import WeightsError

    out = out or f"runs/{model}"
    try:
        config = TrainConfig(
            model=model,
            epochs=epochs,
            batch_size=batch_size,
            lr=lr,
            optimizer=optimizer,
            grad_clip=grad_clip,
            lr_decay=lr_decay,
            l2=l2,
            seed=seed,
            cells=cells,
            max_maps=max_maps,
            eval_maps=eval_maps,
            vin_iterations=vin_iterations,
            vin_init=vin_init,
            device=device,
            threads=threads,
            init=init,
            precision=precision,
            validation=validation,
            patience=patience,
        )
        command = _command_line(config, dataset, out, resume)
        with progress_bars(progress) as bars:
            sidecar = train(config, dataset, out, resume=resume, progress=bars, command=command)
    except (TrainingError, DatasetError, CheckpointError, WeightsError) as error:
        raise OneLineUsageError(str(error)) from None
    except KeyboardInterrupt:
        if (Path(out) / STATE).exists():
            interrupted(f"every finished epoch is checkpointed in {out}; run the same command with --resume to continue")
        interrupted(f"before the first epoch ended, so nothing was checkpointed in {out}; run the command again to start over")
    metrics = sidecar.get("metrics", {})
    click.echo(
        f"{model}: {sidecar['training']['epochs_done']} epochs in {sidecar['training']['train_seconds']:.1f} s training; "
        f"test accuracy {metrics.get('test_accuracy', float('nan')):.3f}, test success {metrics.get('test_success', float('nan')):.3f}; "
        f"weights in {out}/weights.safetensors"
    )
    if sidecar["training"].get("collapsed"):
        click.echo(f"warning: {model} gives one action at {metrics['modal_action_share']:.0%} of the labelled cells, a "
                   "constant policy: the training collapsed (try a lower --lr) or never started to learn", err=True)  # fmt: skip
