"""``compare train``: imitation-train a learned planner's network on an expert dataset."""

from __future__ import annotations

import shlex
import sys

import click

from learned.models import MODELS


class _UserError(click.ClickException):
    """A problem the user can fix: one line, exit code 2."""

    exit_code = 2


@click.command("train")
@click.option("--model", required=True, type=click.Choice(list(MODELS)), help="Network to train.")
@click.option("--dataset", "dataset", required=True, type=click.Path(file_okay=False), help="Expert dataset directory (compare dataset build).")
@click.option("--out", "out", default=None, type=click.Path(file_okay=False), help="Run directory [default: runs/<model>].")
@click.option("--epochs", default=10, show_default=True, type=click.IntRange(min=1), help="Total epochs (also with --resume).")
@click.option("--batch-size", default=16, show_default=True, type=click.IntRange(min=1), help="Maps (map, goal samples) per step.")
@click.option("--lr", default=1e-3, show_default=True, type=click.FloatRange(min=0, min_open=True), help="Adam learning rate.")
@click.option("--l2", default=1e-5, show_default=True, type=click.FloatRange(min=0), help="L2 coefficient on the weights (Eq. 7).")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0), help="Seeds initialisation and data order.")
@click.option("--cells", default="all", show_default=True, type=click.Choice(["all", "path"]), help="Labelled cells per map, or only expert-path cells.")
@click.option("--max-maps", default=None, type=click.IntRange(min=1), help="Use only the first N training maps.")
@click.option("--eval-maps", default=128, show_default=True, type=click.IntRange(min=1), help="Samples per split scored after each epoch.")
@click.option("--vin-iterations", default=80, show_default=True, type=click.IntRange(min=1), help="K for VIN.")
@click.option("--device", default="auto", show_default=True, help="auto (CUDA if present), cpu, cuda, cuda:1 ...")
@click.option("--threads", default=None, type=click.IntRange(min=1), help="torch CPU threads [default: torch's choice].")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last checkpoint.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
def train_command(model, dataset, out, epochs, batch_size, lr, l2, seed, cells, max_maps, eval_maps, vin_iterations, device, threads, resume, progress) -> None:
    """Train MODEL on DATASET, checkpointing every epoch; writes metrics.csv/json/png and weights.safetensors/json."""
    from learned.checkpoint import CheckpointError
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
            l2=l2,
            seed=seed,
            cells=cells,
            max_maps=max_maps,
            eval_maps=eval_maps,
            vin_iterations=vin_iterations,
            device=device,
            threads=threads,
        )
        command = shlex.join(["compare", *sys.argv[1:]])
        sidecar = train(config, dataset, out, resume=resume, progress=progress, command=command)
    except (TrainingError, DatasetError, CheckpointError, WeightsError) as error:
        raise _UserError(str(error)) from None
    metrics = sidecar.get("metrics", {})
    click.echo(
        f"{model}: {sidecar['training']['epochs_done']} epochs in {sidecar['training']['train_seconds']:.1f} s training; "
        f"test accuracy {metrics.get('test_accuracy', float('nan')):.3f}, test success {metrics.get('test_success', float('nan')):.3f}; "
        f"weights in {out}/weights.safetensors"
    )
