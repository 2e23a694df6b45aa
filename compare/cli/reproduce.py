"""``compare reproduce paper``: rebuild the paper's Table 4.1 and Figs. 4.1, 5.1, 5.2 (see docs/reproduction.md)."""

from __future__ import annotations

from collections.abc import Callable

import click

from compare.cli.executor_options import executor_options
from compare.cli.progress import ProgressBars, progress_bars
from compare.cli.run import Folder, OneLineCommand, OneLineUsageError, interrupted
from compare.reproduce import SCALES


@click.group("reproduce")
def reproduce_group() -> None:
    """Reproduce a paper's experiments with this project's datasets, trainer and harness."""


@reproduce_group.command("paper", cls=OneLineCommand)
@click.option(
    "--scale",
    required=True,
    type=click.Choice(list(SCALES)),
    help="tiny (CI smoke test), small (2-core CPU, about 1 h), medium (2-core CPU, many hours), full (the paper's protocol, GPU).",
)
@click.option("--device", default="auto", show_default=True, help="Torch device for training and scoring: auto, cpu, cuda ...")
@click.option(
    "--out", "out", default=None, type=Folder(), help="Output directory [default: reproduction/<scale>]."
)
@click.option("--workers", default=None, type=click.IntRange(min=1),
              help="Dataset-build workers [all CPUs] and harness workers [half the CPUs]; with --ray-address, the cluster's CPUs.")
@executor_options
@click.option("--progress/--no-progress", default=True, help="Show progress bars.")
def paper_command(scale: str, device: str, out: str | None, workers: int | None, executor: str, ray_address: str | None,
                  progress: bool) -> None:  # fmt: skip
    """Build the datasets, train and score the networks, run every planner through the harness, draw the figures, write table.md.

    Resumable: run the same command again after an interruption and it skips the finished steps.
    """
    from compare.execution.ray_cluster import ClusterError
    from compare.reproduce import ReproduceError, reproduce
    from learned.checkpoint import CheckpointError
    from learned.storage import DatasetError
    from learned.training import TrainingError
    from learned.weights import WeightsError

    out = out or f"reproduction/{scale}"
    try:
        with progress_bars(progress) as bars:
            outcome = reproduce(scale, out, device=device, workers=workers, progress=bars, say=_say_between(bars),
                                executor=executor, ray_address=ray_address)  # fmt: skip
    except (ReproduceError, TrainingError, DatasetError, CheckpointError, WeightsError, ClusterError) as error:
        raise OneLineUsageError(str(error)) from None
    except KeyboardInterrupt:
        interrupted(f"finished steps, and the epochs of a training step, are kept in {out}; run the same command again to resume")
    click.echo(
        f"{len(outcome.ran)} steps run, {len(outcome.skipped)} already done; table in {outcome.out}/table.md, figures in {outcome.out}/figures"
    )


def _say_between(bars: ProgressBars | None) -> Callable[[str], None]:
    """Print a step's line below the bars of the step before, which end there (each step draws its own)."""

    def say(text: str) -> None:
        if bars is not None:
            bars.close()
        click.echo(text)

    return say
