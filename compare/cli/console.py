"""What ``compare run`` prints at the end: the results tables (its progress bar is :mod:`compare.cli.progress`)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from compare.presentation import formats
from compare.results.summary import ALL, CONTENTION_FACTOR, Summary


def _two_lines(text: str) -> str:
    """Put a ``value [low, high]`` cell's interval on a second, dimmed line."""
    value, _, interval = text.partition(" [")
    return f"{value}\n[dim][{interval}[/dim]" if interval else value


def _table(title: str, columns: list[str], caption: str | None = None) -> Table:
    """A results table; a planner name too long for a narrow terminal folds onto a second line rather than being cut."""
    table = Table(title=title, title_justify="left", show_lines=False, caption=caption, caption_justify="left")
    for i, name in enumerate(columns):
        table.add_column(name, justify="left" if i == 0 else "right", overflow="fold" if i == 0 else "ellipsis")
    return table


def quality_table(summary: Summary, family: str = ALL) -> Table:
    """Success, optimality and score per (planner, K) over all queries, failures included."""
    base = summary.baseline
    where = f" - {family} maps" if family != ALL else ""
    table = _table(
        f"{summary.experiment.suite_id}{where}: quality over all queries (failures count; 95 % CI below each value)",
        ["planner", "K", "queries", "success %", "optimal %", "shorter %", "score", "median ratio", "subopt (solved)"]
        + [f"Δ score vs {base}"],
        caption=f"{map_seen_caption(summary)}. {formats.SHORTER_NOTE}." if family == ALL else None,
    )
    for label in summary.planners:
        for k in summary.ks:
            success = summary.get(label, k, "success_rate", family)
            if success is None:
                continue
            table.add_row(
                label, str(k), str(success.n), _two_lines(formats.percent(success)),
                _two_lines(formats.percent(summary.get(label, k, "optimal_rate", family))),
                _two_lines(formats.percent(summary.get(label, k, "shorter_rate", family))),
                _two_lines(formats.fixed(summary.get(label, k, "score", family))),
                formats.fixed(summary.get(label, k, "ratio_median", family), ci=False),
                formats.fixed(summary.get(label, k, "suboptimality_solved", family), 4, ci=False),
                "baseline" if label == base else _two_lines(formats.signed(summary.diff(label, k, "score", family))),
            )  # fmt: skip
    return table


def map_seen_caption(summary: Summary) -> str:
    """Which map each planner planned on, grouped (``Summary.map_seen``), and that every path is judged on the true one."""
    groups: dict[str, list[str]] = {}
    for label in summary.planners:
        groups.setdefault(formats.map_seen(summary.map_seen.get(label)), []).append(label)
    seen = "; ".join(f"{', '.join(labels)} on the {words}" for words, labels in groups.items())
    return f"Planned {seen}; every path is judged on the true map"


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
                formats.first_moves_text(summary, label, k),
                "baseline" if label == base else _two_lines(formats.ratio(summary.diff(label, k, "total_time_ratio"))),
                formats.timing(summary.get(label, k, "init_s"), ci=False),
                formats.timing(summary.get(label, k, "peak_rss_mb"), ci=False),
                summary.devices.get(label, "-"), f"[red]{failed}[/red]" if failed else "0",
            )  # fmt: skip
    return table


def print_summary(console: Console, summary: Summary) -> None:
    """Quality and timing tables, per-family quality when the suite mixes families, and why tasks failed."""
    console.print(quality_table(summary))
    if summary.multi_family:
        for family in summary.families:
            console.print(quality_table(summary, family))
    console.print(timing_table(summary))
    _print_contention(console, summary)
    for label, reasons in summary.failures.items():
        for status, message, count in reasons[:3]:
            console.print(f"[red]{label}[/red]: {count} task(s) {status}: {message}", highlight=False, soft_wrap=True)
    if summary.data_errors:
        console.print(
            f"[red]data error[/red]: {summary.data_errors} scenario problem(s) state an optimal length that differs from the exact "
            "optimum (paths are scored against the exact one); compare report lists them", highlight=False, soft_wrap=True,
        )  # fmt: skip


def _print_contention(console: Console, summary: Summary) -> None:
    """Flag the planners some of whose tasks waited for a CPU: their times measure the machine's load."""
    for label in summary.planners:
        for k in summary.ks:
            contended = summary.get(label, k, "contended_rate")
            if contended is not None and contended.value > 0:
                share = summary.get(label, k, "cpu_share")
                console.print(
                    f"[yellow]{label}[/yellow] K={k}: {100 * contended.value:.0f} % of its tasks took over "
                    f"{CONTENTION_FACTOR:g} x their CPU time (they waited for a CPU: the machine was busy); "
                    f"median CPU / wall of its calls {share.value:.2f}",
                    highlight=False, soft_wrap=True,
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
