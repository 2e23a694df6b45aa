"""What ``compare run`` prints: a progress bar while it works, the results table at the end."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from compare.presentation import formats
from compare.results.summary import ALL, Summary


def progress_bar(console: Console) -> Progress:
    """Tasks done out of all tasks of the experiment (resumed ones count as done)."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("tasks"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[note]}"),
        console=console,
        disable=not console.is_terminal,
    )


def _two_lines(text: str) -> str:
    """Put a ``value [low, high]`` cell's interval on a second, dimmed line."""
    value, _, interval = text.partition(" [")
    return f"{value}\n[dim][{interval}[/dim]" if interval else value


def _table(title: str, columns: list[str]) -> Table:
    table = Table(title=title, title_justify="left", show_lines=False)
    for i, name in enumerate(columns):
        table.add_column(name, justify="left" if i == 0 else "right")
    return table


def quality_table(summary: Summary, family: str = ALL) -> Table:
    """Success, optimality and score per (planner, K) over all queries, failures included."""
    base = summary.baseline
    where = f" - {family} maps" if family != ALL else ""
    table = _table(
        f"{summary.experiment.suite_id}{where}: quality over all queries (failures count; 95 % CI below each value)",
        ["planner", "K", "queries", "success %", "optimal %", "score", "median ratio", "subopt (solved)", f"Δ score vs {base}"],
    )
    for label in summary.planners:
        for k in summary.ks:
            success = summary.get(label, k, "success_rate", family)
            if success is None:
                continue
            table.add_row(
                label, str(k), str(success.n), _two_lines(formats.percent(success)),
                _two_lines(formats.percent(summary.get(label, k, "optimal_rate", family))),
                _two_lines(formats.fixed(summary.get(label, k, "score", family))),
                formats.fixed(summary.get(label, k, "ratio_median", family), ci=False),
                formats.fixed(summary.get(label, k, "suboptimality_solved", family), 4, ci=False),
                "baseline" if label == base else _two_lines(formats.signed(summary.diff(label, k, "score", family))),
            )  # fmt: skip
    return table


def timing_table(summary: Summary) -> Table:
    """Median times per (planner, K) over the tasks that returned a plan, and failed tasks."""
    base = summary.baseline
    table = _table(
        f"{summary.experiment.suite_id}: time per (map, goal) task, medians (95 % CI below)",
        ["planner", "K", "setup ms", "plan ms, K rovers", "ms per query", "first 20 moves ms", f"total vs {base}"]
        + ["init s", "peak MB", "device", "failed tasks"],
    )
    for label in summary.planners:
        for k in summary.ks:
            counts = summary.tasks.get((label, k))
            if not counts:
                continue
            failed = sum(n for status, n in counts.items() if status != "done")
            table.add_row(
                label, str(k), _two_lines(formats.timing(summary.get(label, k, "setup_ms"))),
                _two_lines(formats.timing(summary.get(label, k, "planning_ms"))),
                _two_lines(formats.timing(summary.get(label, k, "query_ms"))),
                first_moves_text(summary, label, k),
                "baseline" if label == base else _two_lines(formats.ratio(summary.diff(label, k, "total_time_ratio"))),
                formats.timing(summary.get(label, k, "init_s"), ci=False),
                formats.timing(summary.get(label, k, "peak_rss_mb"), ci=False),
                summary.devices.get(label, "-"), f"[red]{failed}[/red]" if failed else "0",
            )  # fmt: skip
    return table


def first_moves_text(summary: Summary, label: str, k: int) -> str:
    """The time to the first moves, marked ``(whole)`` where the planner gives whole paths only (it is then its total time)."""
    text = formats.timing(summary.get(label, k, "first20_ms"), ci=False)
    return text if label in summary.prefix_planners or text == formats.MISSING else f"{text} (whole)"


def print_summary(console: Console, summary: Summary) -> None:
    """Quality and timing tables, per-family quality when the suite mixes families, and why tasks failed."""
    console.print(quality_table(summary))
    if summary.multi_family:
        for family in summary.families:
            console.print(quality_table(summary, family))
    console.print(timing_table(summary))
    for label, reasons in summary.failures.items():
        for status, message, count in reasons[:3]:
            console.print(f"[red]{label}[/red]: {count} task(s) {status}: {message}", highlight=False, soft_wrap=True)
    if summary.data_errors:
        console.print(
            f"[red]data error[/red]: {summary.data_errors} scenario problem(s) state an optimal length that differs from the exact "
            "optimum (paths are scored against the exact one); compare report lists them", highlight=False, soft_wrap=True,
        )  # fmt: skip


def suites_table() -> Table:
    """The registered suites: what each holds and whether it can run here."""
    from compare.suites.registry import available_suites

    table = Table("suite", "maps x goals x rovers", "sampling", "map", "families (generator)", "description", title="suites")
    for suite in available_suites().values():
        record = suite.record()
        families = ", ".join(f"{f['label']} ({f['generator']})" for f in record.get("families", []))
        reason = suite.unavailable_reason()
        description = f"[red]unavailable: {reason}[/red]" if reason else suite.description
        table.add_row(
            suite.id, f"{suite.default_maps} x {suite.goals_per_map} x {suite.rovers_per_goal}",
            record.get("sampling", {}).get("rule", ""), suite.default_map_mode, families, description,
        )  # fmt: skip
    return table
