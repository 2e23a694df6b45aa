"""The ``compare`` command line.

Errors a user can fix (unknown names, bad parameters, bad files) end with a
one-line message and exit code 2, never a traceback; an interruption (Ctrl-C,
SIGTERM) ends with one line and exit code 130.
"""

from __future__ import annotations

import click
from rich.console import Console
from rich.table import Table

from compare.cli.dataset import dataset
from compare.cli.reproduce import reproduce_group
from compare.cli.run import OneLineUsageError, export_command, interrupted, report_command, run_command, sigterm_interrupts
from compare.cli.train import train_command
from planners.versions import roverbench_version


class _Commands(click.Group):
    """The command group: Ctrl-C or SIGTERM ends any command with one line and exit code 130, not click's "Aborted!".

    Commands that keep work say where it is and how to resume
    (:func:`compare.cli.run.interrupted`) before this fallback is reached.
    """

    def invoke(self, ctx: click.Context) -> object:
        try:
            with sigterm_interrupts():
                return super().invoke(ctx)
        except KeyboardInterrupt:
            interrupted("nothing was left half-written")


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(roverbench_version(), "--version", "-V", prog_name="roverbench")
def cli() -> None:
    """roverbench: classical and learned planetary-rover planners, compared on identical maps."""


@cli.command("list")
@click.option("--terrain", "show_terrain", is_flag=True, help="List terrain generators instead of planners.")
@click.option("--suites", "show_suites", is_flag=True, help="List benchmark suites instead of planners.")
def list_command(show_terrain: bool, show_suites: bool) -> None:
    """List the registered planners with their tags (or the terrain generators, or the suites)."""
    if show_terrain and show_suites:
        raise OneLineUsageError("give --terrain or --suites, not both")
    console = Console()
    if show_suites:
        from compare.cli.console import suites_table

        console.print(suites_table())
        return
    if show_terrain:
        import terrain

        table = Table("generator", "description", title="terrain generators")
        for id, description in terrain.available_generators().items():
            table.add_row(id, description)
        console.print(table)
        return
    import planners

    table = Table("planner", "tags", "source", "description", title="planners")
    for info in planners.available().values():
        if info.error:
            table.add_row(info.name, ", ".join(sorted(info.tags)), info.source, f"[red]unavailable: {info.error}[/red]")
        else:
            table.add_row(info.name, ", ".join(sorted(info.tags)), info.source, info.description)
    console.print(table)


cli.add_command(train_command)
cli.add_command(dataset)
cli.add_command(run_command)
cli.add_command(report_command)
cli.add_command(export_command)
cli.add_command(reproduce_group)


def main(prog_name: str | None = None) -> None:
    """Console-script entry point."""
    cli.main(prog_name=prog_name or "compare")
