"""``compare dataset``: build expert datasets and describe them."""

from __future__ import annotations

import json

import click
from rich.console import Console
from rich.table import Table

from compare.cli.executor_options import executor_options
from compare.cli.progress import progress_bars
from compare.cli.run import MAX_SEED, FiniteFloat, Folder, OneLineCommand, OneLineUsageError, interrupted
from compare.execution.selection import check_executor

#: Bounds of a dataset request: far beyond the paper's 10 000 maps, well inside what the manifest and arrays index.
MAX_DATASET_MAPS = 10_000_000
MAX_PER_MAP = 100_000


def _size(_ctx: click.Context, _param: click.Parameter, text: str | None) -> int | list[int] | None:
    """``64`` or ``48x64`` (rows x cols)."""
    if text is None:
        return None
    parts = text.lower().split("x")
    if len(parts) not in (1, 2) or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise click.BadParameter(f"expected N or ROWSxCOLS with positive integers; got {text!r}")
    return int(parts[0]) if len(parts) == 1 else [int(parts[0]), int(parts[1])]


def _params(_ctx: click.Context, _param: click.Parameter, pairs: tuple[str, ...]) -> dict:
    """``KEY=VALUE`` pairs; VALUE is JSON (numbers, lists, true/false) or else a plain string."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise click.BadParameter(f"expected KEY=VALUE; got {pair!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


@click.group("dataset")
def dataset() -> None:
    """Build and inspect expert datasets (maps, goals, starts and exact optimal-action labels)."""


@dataset.command("build", cls=OneLineCommand)
@click.option("--preset", "preset_name", default=None, help="A named dataset: paper-grid64, paper-mars128, tiny-grid16, ...")
@click.option("--generator", default=None, help="Terrain generator id (see `compare list --terrain`).")
@click.option("--size", default=None, callback=_size, help="Map size N or ROWSxCOLS (cells for grid maps, pixels for mars-synth).")
@click.option("--param", "params", multiple=True, metavar="KEY=VALUE", callback=_params, help="Extra generator parameter (JSON value); repeatable.")
@click.option("--maps", type=click.IntRange(1, MAX_DATASET_MAPS), default=None, help="Number of maps.")
@click.option("--goals-per-map", type=click.IntRange(1, MAX_PER_MAP), default=None, help="Goals per map [1].")
@click.option("--starts-per-goal", type=click.IntRange(0, MAX_PER_MAP), default=None, help="Rover starts per goal [8].")
@click.option(
    "--start-band",
    nargs=2,
    type=FiniteFloat(),
    default=None,
    metavar="LOW HIGH",
    help="Keep starts whose optimal cost to the goal is in [LOW, HIGH].",
)
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=None, help="Dataset seed [0].")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes, or Ray workers of one CPU each [all CPUs; with --executor ray, all of the cluster's].")
@executor_options
@click.option("--out", "out", required=True, type=Folder(), help="New directory to write.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
def build_command(
    preset_name: str | None, generator: str | None, size: int | list[int] | None, params: dict, maps: int | None,
    goals_per_map: int | None, starts_per_goal: int | None, start_band: tuple[float, float] | None, seed: int | None,
    workers: int | None, executor: str, ray_address: str | None, out: str, progress: bool,
) -> None:
    """Generate maps, label every cell of every goal with the exact Dijkstra, and store them in OUT."""
    from compare.execution.ray_cluster import ClusterError
    from learned.datasets import DatasetConfig, DatasetError, build_dataset, preset
    from terrain import TerrainError

    extra = dict(params)
    if size is not None:
        extra["size"] = size
    chosen = {
        key: value
        for key, value in {"maps": maps, "goals_per_map": goals_per_map, "starts_per_goal": starts_per_goal, "seed": seed}.items()
        if value is not None
    }
    if start_band is not None:
        chosen["start_band"] = tuple(start_band)
    try:
        if preset_name is not None:
            if generator is not None:
                raise OneLineUsageError("give --preset or --generator, not both")
            base = preset(preset_name)
            config = preset(preset_name, params={**base.params, **extra}, **chosen)
        else:
            if generator is None:
                raise OneLineUsageError("give --preset NAME or --generator ID (see `compare list --terrain`)")
            if maps is None:
                raise OneLineUsageError("--maps is required with --generator")
            config = DatasetConfig(generator=generator, params=extra, **chosen)
        check_executor(executor, ray_address)
        with progress_bars(progress) as bars:
            if executor == "ray":
                from compare.execution.ray_dataset import build_on_ray

                data = build_on_ray(config, out, workers=workers, address=ray_address, progress=bars, preset_name=preset_name)
            else:
                data = build_dataset(config, out, workers=workers, progress=bars, preset_name=preset_name)
    except (DatasetError, TerrainError, ClusterError) as error:
        raise OneLineUsageError(str(error)) from None
    except KeyboardInterrupt:
        interrupted(f"no dataset was written to {out} (a build is whole or absent); run the command again to build it")
    counts = data.manifest["counts"]
    click.echo(
        f"wrote {counts['maps']} maps x {counts['goals_per_map']} goals ({config.generator}) to {out} "
        f"in {data.manifest['build_seconds']:.1f} s; split {data.manifest['split']['train']} train / {data.manifest['split']['test']} test"
    )


@dataset.command("info", cls=OneLineCommand)
@click.argument("directory", type=Folder())
@click.option("--verify", is_flag=True, help="Also hash every array against the manifest (reads everything).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def info_command(directory: str, verify: bool, as_json: bool) -> None:
    """Describe the dataset in DIRECTORY (reads its manifest and array headers only, unless --verify)."""
    from learned.datasets import DatasetError, describe, open_dataset

    try:
        data = open_dataset(directory)
        if verify:
            data.verify()
    except DatasetError as error:
        raise OneLineUsageError(str(error)) from None
    summary = describe(data)
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return
    console = Console()
    table = Table("field", "value", title=f"dataset {directory}", show_header=False)
    generator = summary["generator"]
    table.add_row("generator", f"{generator['id']}  {json.dumps(generator['params'])}")
    table.add_row("preset / seed", f"{summary['preset']} / {summary['seed']}")
    table.add_row("counts", ", ".join(f"{k} {v}" for k, v in summary["counts"].items()))
    table.add_row(
        "grid",
        f"{summary['grid']['shape']} cells, cell_px {summary['grid']['cell_px']}, m/cell {summary['grid']['meters_per_cell']}",
    )
    table.add_row("image", f"{summary['image']['shape']} channels {', '.join(summary['image']['channels'])}")
    table.add_row("split", f"{summary['split']['train']} train / {summary['split']['test']} test")
    table.add_row("version", f"format {summary['format_version']}, roverbench {summary['roverbench_version']}")
    table.add_row(
        "checksums", "verified (sha256 of every array)" if verify else "headers and sizes checked; --verify hashes all arrays"
    )
    console.print(table)
    arrays = Table("array", "dtype", "shape", "MiB", title="arrays")
    for name, entry in summary["arrays"].items():
        arrays.add_row(name, entry["dtype"], str(tuple(entry["shape"])), f"{entry['bytes'] / 2**20:.2f}")
    console.print(arrays)
