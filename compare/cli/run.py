"""``compare run``, ``compare report`` and ``compare export``: the harness's command line.

Every input error a user can fix ends with one line on stderr and exit code 2,
never a traceback: unknown planners or suites (with close matches), bad
planner parameters (naming the parameter), option values out of range, a
results directory that holds another experiment.
"""

from __future__ import annotations

import contextlib
import math
import os
import shlex
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import click
from click.core import ParameterSource
from rich.console import Console

from compare.cli.entry import INTERRUPTED
from compare.cli.executor_options import executor_options
from compare.suites.map_modes import MAP_MODES

if TYPE_CHECKING:
    from compare.execution.runner import RunConfig, RunOutcome
    from compare.suites.registry import Suite
    from compare.suites.scenario import Buckets

#: Kept here (not imported from the suite registry) so that loading the CLI stays fast; checked by the tests.
DEFAULT_SUITE = "grid64-v1"

DEFAULT_PLANNERS = "astar,dijkstra"
DEFAULT_BUDGET_S = 5.0


class OneLineUsageError(click.UsageError):
    """A usage error shown as a single ``error: ...`` line (exit code 2)."""

    def show(self, file: object = None) -> None:
        click.echo(f"error: {self.format_message()}", err=True)


class OneLineCommand(click.Command):
    """A command whose bad option values are reported on one line, without the usage text."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)
        except click.UsageError as error:
            raise OneLineUsageError(error.format_message(), ctx) from None


class FiniteFloat(click.FloatRange):
    """A float range that also refuses nan and the infinities (``FloatRange`` lets nan through every bound)."""

    name = "finite float"

    def convert(self, value: object, param: click.Parameter | None, ctx: click.Context | None) -> float:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


class Folder(click.Path):
    """A directory path that is not a file, and not the empty string, which would quietly mean the working directory."""

    def __init__(self, **options: object) -> None:
        super().__init__(file_okay=False, **options)

    def convert(self, value: object, param: click.Parameter | None, ctx: click.Context | None) -> object:
        if isinstance(value, str) and not value.strip():
            self.fail("an empty path names no directory", param, ctx)
        return super().convert(value, param, ctx)


#: Upper bounds of the command line's numbers: far beyond any sensible run, well inside what the clocks and SQLite hold.
MAX_BUDGET_S = 3600.0
MAX_TASK_TIMEOUT_S = 7 * 24 * 3600.0
MAX_SEED = 2**63 - 1
#: Well inside the int64 counters of the search kernels.
MAX_BUDGET_COUNT = 10**12


def fail(message: str) -> None:
    """Stop with a one-line error and exit code 2."""
    raise OneLineUsageError(message)


def _rovers(_ctx: click.Context, _param: click.Parameter, text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r} must be a comma-separated list of positive integers, e.g. 1,10,100") from None
    if not values or min(values) < 1:
        raise click.BadParameter(f"{text!r}: every rover count must be >= 1")
    if len(set(values)) != len(values):
        raise click.BadParameter(f"{text!r} repeats a rover count")
    return tuple(sorted(values))


def _buckets(_ctx: click.Context, _param: click.Parameter, text: str | None) -> Buckets | None:
    if text is None:
        return None
    from compare.suites.scenario import SelectionError, parse_buckets

    try:
        return parse_buckets(text)
    except SelectionError as error:
        raise click.BadParameter(str(error)) from None


def _default_out(suite: str, seed: int, maps: int, rovers: tuple[int, ...], budget: float | None, mode: str,
                 budget_count: int | None = None) -> Path:  # fmt: skip
    budgets = ("" if budget is None else f"_b{budget:g}") + ("" if budget_count is None else f"_n{budget_count}")
    return Path("results") / f"{suite}_s{seed}_m{maps}_k{'-'.join(map(str, rovers))}{budgets}_{mode}"


def _check_device(device: str | None) -> None:
    """The learned planners' rule (:func:`learned.planners.check_device`), checked before any task starts."""
    if device is None:
        return
    from learned.planners import check_device

    try:
        check_device(device)
    except ValueError as error:
        fail(f"--{error}")


def interrupted(kept: str) -> NoReturn:
    """End a command that Ctrl-C or SIGTERM stopped: one line saying what was kept, and exit code 130."""
    click.echo(f"interrupted: {kept}", err=True)
    sys.exit(INTERRUPTED)


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """While running, treat SIGTERM like Ctrl-C, so work in progress is kept and the invocation recorded as interrupted.

    Only in this process: a child forked meanwhile (a dataset build's workers)
    keeps the handler, and there SIGTERM must still end the process at once,
    as the pool that sends it expects.
    """
    installer = os.getpid()

    def handler(signum: int, frame: object) -> None:
        if os.getpid() != installer:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@click.command("run", cls=OneLineCommand)
@click.option("--planners", "planner_list", default=DEFAULT_PLANNERS, show_default=True,
              help="Comma-separated planners, each with optional parameters: astar,rrtstar:range=2,goal_bias=0.1.")  # fmt: skip
@click.option("--suite", "suite_name", default=DEFAULT_SUITE, show_default=True,
              help="Suite id (see `compare list --suites`), a MovingAI .scen file or a directory of them, "
                   "a site directory (an orbital image and its DEM, cut into tiles), "
                   "or an expert dataset directory (its test split).")  # fmt: skip
@click.option("--buckets", callback=_buckets, default=None,
              help="Scenario suites: the buckets to run, as slices: 7, 10:20 (10 to 19), 50:, :5, or a list 0:3,10 [default: all].")  # fmt: skip
@click.option("--max-problems", type=click.IntRange(min=1), default=None,
              help="Scenario suites: at most N problems per scenario file, spread evenly over its buckets [default: all].")  # fmt: skip
@click.option("--maps", type=click.IntRange(min=1), default=None, help="Number of maps [default: the suite's].")
@click.option("--rovers", callback=_rovers, default=None,
              help="Rovers per goal; a list (1,10,100,1000) runs the multi-rover sweep [default: the suite's].")  # fmt: skip
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=None, help="Suite instance: maps, queries and planner seeds [default: the suite's].")
@click.option("--budget", type=FiniteFloat(0, MAX_BUDGET_S, min_open=True), default=DEFAULT_BUDGET_S, show_default=True,
              help="Seconds per rover query (planners.Budget); with --budget-count, only if given.")  # fmt: skip
@click.option("--budget-count", type=click.IntRange(1, MAX_BUDGET_COUNT), default=None,
              help="Expansions (iterations, samples, in each planner's unit) per rover query: the reproducible budget.")  # fmt: skip
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Tasks at once: worker processes, or Ray workers of --threads CPUs each [default: half the CPUs; "
                   "with --ray-address, the cluster's CPUs divided by --threads].")  # fmt: skip
@click.option("--threads", type=click.IntRange(1, 1024), default=1, show_default=True,
              help="Threads each worker's planner may use (torch, numba, OpenMP), the same for every planner; "
                   "recorded with the run.")  # fmt: skip
@executor_options
@click.option("--device", default=None, help="Device for planners that take one (auto, cpu, cuda, cuda:N, mps).")
@click.option("--map", "map_mode", type=click.Choice(MAP_MODES), default=None,
              help="What non-learned planners see: the true cost grid (oracle) or one estimated from the image (perceived); "
                   "learned planners read the image either way [default: the suite's].")  # fmt: skip
@click.option("--baseline", default=None, help="Planner the paired differences compare with [default: the experiment's first planner, the first listed when it began].")
@click.option("--task-timeout", type=FiniteFloat(0, MAX_TASK_TIMEOUT_S, min_open=True), default=None,
              help="Seconds before a task's worker is killed [default: 60 + 3 x budget x (K + 2)].")  # fmt: skip
@click.option("--retry-failed", is_flag=True, help="Run again the tasks of these planners that failed (crashed, timed out, raised).")
@click.option("--out", type=Folder(path_type=Path), default=None,
              help="Experiment directory [default: results/<suite>_s<seed>_m<maps>_k<rovers>_b<budget>_<map>].")  # fmt: skip
def run_command(planner_list: str, suite_name: str, buckets: Buckets | None, max_problems: int | None, maps: int | None,
                rovers: tuple[int, ...] | None, seed: int | None, budget: float, budget_count: int | None, workers: int | None,
                threads: int, executor: str, ray_address: str | None, device: str | None, map_mode: str | None, baseline: str | None,
                task_timeout: float | None, retry_failed: bool, out: Path | None) -> None:  # fmt: skip
    """Plan the suite's queries with every planner and score them; re-running the same command resumes."""
    from compare.cli.console import print_summary
    from compare.results.summary import summarize

    if budget_count is not None and click.get_current_context().get_parameter_source("budget") is ParameterSource.DEFAULT:
        budget = None  # a count budget alone: no wall clock decides a result, so the run is reproducible
    config = _config(planner_list, suite_name, maps, rovers, seed, budget, workers, device, map_mode, baseline, task_timeout, out,
                     budget_count, buckets, max_problems)  # fmt: skip
    console = Console()
    if not console.is_terminal:
        console = Console(width=160)  # a log or a pipe: keep table rows on one line
    outcome = _execute(config, retry_failed, executor, ray_address, workers, threads)
    summary = summarize(outcome.store, baseline)
    outcome.store.close()
    print_summary(console, summary)
    console.print(f"{outcome.tasks_run} tasks run, {outcome.tasks_skipped} resumed, in {outcome.wall_s:.1f} s; results in {config.out}", highlight=False)
    console.print(f"report: compare report {shlex.quote(str(config.out))}", highlight=False)


def _config(planner_list: str, suite_name: str, maps: int | None, rovers: tuple[int, ...] | None, seed: int | None,
            budget: float | None, workers: int | None, device: str | None, map_mode: str | None, baseline: str | None,
            task_timeout: float | None, out: Path | None, budget_count: int | None = None, buckets: Buckets | None = None,
            max_problems: int | None = None) -> RunConfig:  # fmt: skip
    """The run's configuration, with the suite's defaults filled in; bad names and parameters stop here."""
    import planners
    from compare.cli.specs import resolve_all
    from compare.execution.runner import HarnessError, RunConfig, check_limits, command_line, default_harness_workers
    from compare.suites.registry import FixedProblems, UnknownSuiteError, get_suite, rover_counts
    from learned.storage import DatasetError
    from terrain import TerrainError

    try:
        suite = get_suite(suite_name)
        specs = resolve_all(planner_list)
    except (UnknownSuiteError, TerrainError, planners.UnknownPlannerError, planners.PlannerConfigError) as error:
        fail(str(error))
    suite, selection = _selected(suite, suite_name, buckets, max_problems)
    fixed = isinstance(suite, FixedProblems)
    if fixed and rovers is not None:
        fail(f"--rovers does not apply to {suite_name}: its scenario problems are planned as stored, "
             "one task per goal with every problem that shares it (K = 1 where each problem has its own goal)")  # fmt: skip
    _check_device(device)
    labels = [spec.label for spec in specs]
    if baseline is not None and baseline not in labels:
        fail(f"--baseline {baseline!r} is not among the planners of this run ({', '.join(labels)})")
    maps = maps or suite.default_maps
    if fixed:
        rovers = rover_counts(suite, min(maps, suite.max_maps))  # more maps than there are is refused below
    rovers = rovers or (suite.rovers_per_goal,)
    seed = suite.default_seed if seed is None else seed
    map_mode = map_mode or suite.default_map_mode
    out = out or _default_out(suite.id, seed, maps, rovers, budget, map_mode, budget_count)
    command = command_line(planner_list, suite_name, maps, None if fixed else rovers, seed, budget, map_mode, out, budget_count,
                           selection)  # fmt: skip
    workers = workers or default_harness_workers()
    config = RunConfig(suite, tuple(specs), maps, rovers, seed, budget, map_mode, workers, out, command,
                       task_timeout, device=device, budget_count=budget_count)  # fmt: skip
    try:
        check_limits(config)
    except (HarnessError, DatasetError) as error:  # DatasetError: a damaged map of a --suite dataset
        fail(str(error))
    return config


def _selected(suite: Suite, suite_name: str, buckets: Buckets | None, max_problems: int | None) -> tuple[Suite, tuple[str, ...]]:
    """The suite with the problems ``--buckets`` / ``--max-problems`` keep, and those options' words for the stored command."""
    if buckets is None and max_problems is None:
        return suite, ()
    from compare.suites.scenario import ScenarioSuite, SelectionError

    if not isinstance(suite, ScenarioSuite):
        fail(f"--buckets and --max-problems select MovingAI scenario problems; --suite {suite_name} is not a .scen file "
             "or a directory of them")  # fmt: skip
    try:
        suite = ScenarioSuite(suite.source, buckets, max_problems)
    except SelectionError as error:
        fail(str(error))
    words = (("--buckets", buckets.text()) if buckets is not None else ()) + (
        ("--max-problems", str(max_problems)) if max_problems is not None else ()
    )
    return suite, words


def _execute(config: RunConfig, retry_failed: bool, executor: str, ray_address: str | None, workers: int | None,
             threads: int = 1) -> RunOutcome:  # fmt: skip
    """Run the configuration with a progress bar; input problems found on the way end as one-line errors."""
    from dataclasses import replace

    from compare.cli.progress import task_bar
    from compare.execution.ray_cluster import ClusterError
    from compare.execution.runner import HarnessError, Runner
    from compare.execution.selection import open_executor
    from compare.results.store import StoreError
    from compare.suites.queries import QuerySamplingError
    from compare.suites.registry import SuiteUnavailableError
    from learned.storage import DatasetError
    from terrain import TerrainError

    errors = Console(stderr=True)
    running = False
    devices = [str(config.device or "")] + [str(spec.params.get("device", "")) for spec in config.specs]
    if executor == "ray" and any(device.startswith("cuda") for device in devices):
        fail("--executor ray runs planners on CPUs (each Ray worker holds --threads CPUs and no GPU); use --executor local for CUDA")
    try:
        pool = open_executor(executor, workers, ray_address, threads)
    except ClusterError as error:
        fail(str(error))
    except KeyboardInterrupt:
        interrupted("no task had started")
    config = replace(config, workers=pool.workers, threads=threads)
    try:
        with pool, task_bar(errors) as bar:
            progress = bar.add_task("compare", total=None, note="")

            def advance(key: object, status: str) -> None:
                bar.advance(progress)
                bar.update(progress, note=f"{key.planner} map {key.map_index}")

            runner = Runner(config, pool, on_task=advance)
            first = runner.store.experiment().versions
            if first != runner.versions:
                changed = ", ".join(f"{k} {first.get(k)} -> {v}" for k, v in runner.versions.items() if first.get(k) != v)
                errors.print(f"note: versions changed since this experiment began ({changed})", highlight=False, soft_wrap=True)
            if retry_failed:
                forgotten = runner.store.forget_failed([spec.label for spec in config.specs])
                errors.print(f"retrying {forgotten} failed task(s)", highlight=False)
            todo, total = runner.pending()
            bar.update(progress, total=total, completed=total - len(todo))
            if len(todo) < total:
                errors.print(f"resuming {config.out}: {total - len(todo)} of {total} tasks already done", highlight=False, soft_wrap=True)
            running = True
            return runner.run()
    except (HarnessError, StoreError, SuiteUnavailableError, QuerySamplingError, TerrainError, DatasetError) as error:
        fail(f"{error} (the tasks finished so far are saved in {config.out})" if running else str(error))
    except KeyboardInterrupt:
        interrupted(f"finished tasks are saved in {config.out}; run the same command again to resume")


@click.command("report", cls=OneLineCommand)
@click.argument("directory", type=Folder(path_type=Path))
@click.option("--baseline", default=None, help="Planner the paired differences compare with [default: the first of the run].")
@click.option("--to", "target", type=Folder(path_type=Path), default=None,
              help="Output folder, e.g. for a read-only experiment [default: DIR].")
@click.option("--site", type=Folder(path_type=Path), default=None,
              help="Directory of a site suite's image and DEM, for the site overview in colour [default: the run's --suite "
                   "directory, from here; without it the overview uses the stored gray].")  # fmt: skip
def report_command(directory: Path, baseline: str | None, target: Path | None, site: Path | None) -> None:
    """Write DIR/report.md (with DIR/figures/*.png) and a self-contained DIR/report.html (or into --to)."""
    from compare.presentation.report import write_report
    from compare.results.store import StoreError

    try:
        _check_baseline(directory, baseline)
        markdown, page = write_report(directory, baseline, target, site)
    except StoreError as error:
        fail(str(error))
    except OSError as error:
        fail(_unwritable(target or directory, error))
    click.echo(f"wrote {markdown} and {page}")


def _unwritable(folder: Path, error: OSError) -> str:
    return f"cannot write into {folder} ({error.strerror or error}); pass --to with a writable folder"


@click.command("export", cls=OneLineCommand)
@click.argument("directory", type=Folder(path_type=Path))
@click.option("--csv", "as_csv", is_flag=True, help="CSV tables: queries, runs, aggregates, paired.")
@click.option("--ompl", "as_ompl", is_flag=True, help="OMPL benchmark logs (one per K) for ompl_benchmark_statistics.py / Planner Arena.")
@click.option("--to", "target", type=Folder(path_type=Path), default=None, help="Output folder [default: DIR/export].")
def export_command(directory: Path, as_csv: bool, as_ompl: bool, target: Path | None) -> None:
    """Export a stored experiment as CSV and/or OMPL benchmark logs."""
    from compare.presentation.export import export_csv, export_ompl
    from compare.results.store import Store, StoreError
    from compare.results.summary import summarize

    if not (as_csv or as_ompl):
        fail("say what to export: --csv, --ompl, or both")
    try:
        store = Store.open_existing(directory)
    except StoreError as error:
        fail(str(error))
    target = target or directory / "export"
    try:
        summary = summarize(store, save=False)  # the store is only read: it may be archived read-only
        written = (export_csv(store, summary, target) if as_csv else []) + (export_ompl(store, target) if as_ompl else [])
    except OSError as error:
        fail(_unwritable(target, error))
    finally:
        store.close()
    for path in written:
        click.echo(f"wrote {path}")


def _check_baseline(directory: Path, baseline: str | None) -> None:
    if baseline is None:
        return
    from compare.results.store import Store

    store = Store.open_existing(directory)
    try:
        labels = [p["label"] for p in store.planners()]
    finally:
        store.close()
    if baseline not in labels:
        fail(f"--baseline {baseline!r} is not a planner of this experiment ({', '.join(labels)})")
