"""``compare report DIR``: a Markdown report with PNG figures, and one self-contained HTML page.

The report is rebuilt from the results store alone (aggregates are
recomputed in memory; the store is opened read-only), so it can be made on
another machine than the run, from an archived copy, and needs no planner code;
only a site suite's overview reads the site's files again, for its colour, and
falls back to the stored gray without them.  Both formats come from the same list of blocks.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compare.execution.runner import SAMPLE_MAPS, SAMPLE_ROVERS, figure_goal
from compare.presentation import figures, formats
from compare.presentation.site_overview import overview
from compare.results.store import Store
from compare.results.summary import (
    ALL,
    CONTENTION_FACTOR,
    OVERRUN_TOLERANCE,
    PAIRED_METRICS,
    QUERY_METRICS,
    SOLVED_METRICS,
    TASK_METRICS,
    Summary,
    summarize,
)
from learned.atomic import write_bytes, write_text
from planners import STATUSES
from planners.base import PREFIX_MOVES


@dataclass(frozen=True)
class Block:
    """One piece of the report: a heading, a paragraph, a table or a figure."""

    kind: str  # "h1", "h2", "p", "table", "figure"
    text: str = ""
    rows: tuple[tuple[str, ...], ...] = ()
    png: bytes = b""
    name: str = ""


def _table(header: list[str], rows: list[list[str]]) -> Block:
    return Block("table", rows=(tuple(header), *map(tuple, rows)))


def _experiment_blocks(store: Store, summary: Summary) -> list[Block]:
    e = summary.experiment
    facts = [
        ["command", f"`{e.command}`"],
        ["suite", f"{e.suite_id}: {json.dumps(e.suite)}"],
        ["seed / maps / rovers per goal", f"{e.seed} / {e.maps} / {', '.join(map(str, e.rovers))}"],
        ["budget per rover query", _budget_text(e.budget_s, e.budget_count)],
        ["map given to non-learned planners", e.map_mode + (" (costs estimated from the image by terrain.perceive)" if e.map_mode == "perceived" else " (the ground-truth cost grid)")],
        ["scored on", "the ground-truth cost grid, always"],
        ["created", e.created_at],
        ["versions", ", ".join(f"{k} {v}" for k, v in e.versions.items() if v)],
        ["host", f"{e.host.get('hostname')}: {e.host.get('cpu')}, {e.host.get('cpus')} CPUs, {e.host.get('platform')}"],
    ]  # fmt: skip
    invocations = [[str(i["id"]), f"`{i['command']}`", i["started_at"], i["finished_at"] or "-", i["outcome"], str(i["tasks_run"]),
                    str(i["workers"]), str(i["threads"] or "-")] for i in store.invocations()]  # fmt: skip
    planners = [[p["label"], p["name"], json.dumps(p["params"]), p["tags"] or "-", p["description"]] for p in store.planners()]
    return [
        Block("h2", "Experiment"),
        _table(["", ""], facts),
        Block("p", "Invocations of this experiment (a re-run of the same command resumes it):"),
        _table(["#", "command", "started", "finished", "outcome", "tasks run", "workers", "threads each"], invocations),
        Block("h2", "Planners"),
        _table(["label", "planner", "parameters", "tags", "description"], planners),
    ]


def _quality_rows(summary: Summary, family: str) -> list[list[str]]:
    rows = []
    for label in summary.planners:
        for k in summary.ks:
            success = summary.get(label, k, "success_rate", family)
            if success is None:
                continue
            rows.append([
                label, formats.map_seen(summary.map_seen.get(label)), str(k), str(success.n), formats.percent(success),
                formats.percent(summary.get(label, k, "optimal_rate", family)),
                formats.percent(summary.get(label, k, "shorter_rate", family)),
                formats.fixed(summary.get(label, k, "score", family)),
                formats.fixed(summary.get(label, k, "ratio_median", family)),
                formats.fixed(summary.get(label, k, "suboptimality_solved", family), 4),
                formats.percent(summary.get(label, k, "collision_rate", family)),
            ])  # fmt: skip
    return rows


def _outcome_blocks(summary: Summary) -> list[Block]:
    """How the queries ended, as each planner reported it: the share of each rover status (those that occur)."""
    seen = {status for counts in summary.outcomes.values() for status in counts}
    statuses = [status.value for status in STATUSES if status.value in seen]
    rows = []
    for (label, k), counts in summary.outcomes.items():
        total = sum(counts.values())
        if total:
            rows.append([label, str(k), str(total), *(f"{100 * counts[s] / total:.1f}" for s in statuses)])
    if not rows:
        return []
    return [
        Block("p", "Outcomes: the status each planner gave its queries, in % of them (`solved` counts before the "
                   "harness checks the path; docs/contract.md lists the statuses)."),  # fmt: skip
        _table(["planner", "K", "queries", *(f"{s} %" for s in statuses)], rows),
    ]


def _quality_blocks(summary: Summary) -> list[Block]:
    header = ["planner", "map seen", "K", "queries", "success %", "optimal %", "shorter %", "score", "median ratio"]
    header += ["suboptimality (solved)", "illegal path %"]
    blocks = [
        Block("h2", "Quality (all queries; failures count)"),
        Block("p", "Rates and scores are over every query, a failure counting as unsuccessful, not optimal, "
                   "score 0 and ratio infinite; optimal: the cost equals the exact 8-connected optimum (up to rounding); "
                   f"{formats.SHORTER_NOTE}; suboptimality (cost / optimum - 1) is the mean over the solved ones; "
                   "an illegal path is a returned path that breaks the move rule or enters an obstacle (the harness's "
                   "verdict; a rollout that stops before an obstacle returns a legal path and ends in `collision`, "
                   f"see Outcomes); {formats.MAP_SEEN_NOTE}. Brackets: 95 % cluster-bootstrap CI over maps."),  # fmt: skip
        _table(header, _quality_rows(summary, ALL)),
        *_outcome_blocks(summary),
    ]
    rows = []
    for label in summary.planners:
        if label == summary.baseline:
            continue
        for k in summary.ks:
            if summary.diff(label, k, "success_rate") is None:
                continue
            rows.append([
                label, str(k), formats.signed_percent(summary.diff(label, k, "success_rate")),
                formats.signed_percent(summary.diff(label, k, "optimal_rate")),
                formats.signed(summary.diff(label, k, "score")), formats.ratio(summary.diff(label, k, "total_time_ratio")),
            ])  # fmt: skip
    if rows:
        blocks += [
            Block("h2", f"Paired differences against {summary.baseline}"),
            Block("p", "Each planner minus the baseline on exactly the same queries (rates in percentage points); "
                       "time as the geometric mean of per-task ratios of setup + planning time."),  # fmt: skip
            _table(["planner", "K", "Δ success pp", "Δ optimal pp", "Δ score", "total time ratio"], rows),
        ]
    if summary.multi_family:
        blocks.append(Block("h2", "By map family"))
        for family in summary.families:
            blocks += [Block("p", f"**{family}** maps:"), _table(header, _quality_rows(summary, family))]
    return blocks


def _timing_blocks(summary: Summary) -> list[Block]:
    rows = []
    for label in summary.planners:
        for k in summary.ks:
            counts = summary.tasks.get((label, k))
            if not counts:
                continue
            rows.append([
                label, str(k), *(formats.timing(summary.get(label, k, m)) for m in ("setup_ms", "planning_ms", "total_ms", "per_rover_ms")),
                formats.timing(summary.get(label, k, "query_ms")), formats.first_moves_text(summary, label, k),
                formats.timing(summary.get(label, k, "init_s"), ci=False),
                formats.timing(summary.get(label, k, "expansions_per_task"), ci=False),
                formats.timing(summary.get(label, k, "peak_rss_mb"), ci=False),
                formats.timing(summary.get(label, k, "cuda_peak_mb"), ci=False),
                formats.timing(summary.get(label, k, "cpu_ms"), ci=False),
                formats.fixed(summary.get(label, k, "cpu_share"), 2),
                formats.percent(summary.get(label, k, "contended_rate")),
                summary.devices.get(label, "-"), ", ".join(f"{n} {s}" for s, n in sorted(counts.items())),
            ])  # fmt: skip
    shape = []
    for label in summary.planners:
        for k in summary.ks:
            if summary.get(label, k, "success_rate") is None:
                continue
            shape.append([label, str(k), *(formats.fixed(summary.get(label, k, m), 2) for m in SHAPE_METRICS)])
    header = ["planner", "K", "setup ms", "planning ms (K rovers)", "total ms", "per rover ms", "per query ms"]
    header += ["first 20 moves ms", "init s", "expansions", "peak RSS MB", "CUDA MB", "CPU ms", "CPU / wall", "waited for CPU %"]
    header += ["device", "tasks"]
    return [
        Block("h2", "Time and memory (per (map, goal) task)"),
        Block("p", "Medians over the tasks that returned a plan; init is paid once per fresh worker "
                   "(import, construction, weights, JIT, one warm-up call) and kept out of setup and planning."),  # fmt: skip
        Block("p", _TIMES_PER_QUERY),
        Block("p", _CONTENTION.format(threads=formats.threads_text(summary.threads))),
        _table(header, rows),
        Block("h2", "Path shape (solved queries only)"),
        Block("p", "These exist only for paths that reached the goal, so they are averaged over each planner's solved queries."),
        _table(["planner", "K", "length (cells)", "length (m)", "turning (rad)", "clearance (cells)"], shape),
    ]


_TIMES_PER_QUERY = (
    "Per query: (setup + planning) / K, the shared setup split over the rovers. First 20 moves: the time until every rover "
    f"of the task had its first {PREFIX_MOVES} moves (for K = 1 the grid competition's 20-step time): setup + the timed "
    "path prefix for planners tagged `path_prefix`; marked (whole) for the planners that return only whole paths, for "
    "which it is their total time, measured, not estimated."
)
_CONTENTION = (
    "Every planner had the same thread budget per worker: {threads}. CPU ms is the median CPU time the worker used during "
    "the planner's whole plan call (setup, planning, and the call's own input checks and result assembly, which "
    "dominate sub-millisecond tasks); CPU / wall is the median of that over the call's wall time; waited for CPU % "
    "counts the tasks "
    f"whose wall time exceeded {CONTENTION_FACTOR:g} x their CPU time: the planner waited for a CPU, so their times "
    "measure the machine's load more than the planner. Planners tagged `out_of_process` (OMPL) work in other "
    "processes, whose CPU time is not seen: '-'."
)
_SCENARIO_SCORING = (
    "problems sharing a goal are one task. Each path is scored against the exact optimum computed here; the optimal "
    "length each file states is stored beside it (queries.csv: `scenario_optimum`, `data_error`)."
)
_DATA_ERRORS = (
    "state an optimal length that differs from the exact optimum by more than the files' rounding explains (an edited "
    "file, or a map other than the one the file was made for). Their paths are scored against the exact optimum; the "
    "stated lengths are not used."
)
#: Rows of the data-error table in the report (all of them are in ``compare export --csv``'s queries.csv).
DATA_ERROR_ROWS = 50


def _scenario_blocks(store: Store, summary: Summary) -> list[Block]:
    """The scenario files a suite read, and every problem whose stated optimal length disagrees with the exact optimum."""
    maps = summary.experiment.suite.get("maps") if summary.experiment.suite.get("source") == "movingai-scenarios" else None
    if not maps:
        return []
    selection = summary.experiment.suite.get("selection", {})
    chosen = ", ".join(f"{name} {value}" for name, value in selection.items() if value is not None) or "every problem"
    families = {m["map_index"]: m["family"] for m in store.maps()}
    files = [[str(i), m["scenario"], m["map"], families.get(i, "-"), f"{m['problems']} of {m['of']}", m["scenario_sha256"][:12]]
             for i, m in enumerate(maps)]  # fmt: skip
    blocks = [
        Block("h2", "Scenario files"),
        Block("p", f"Problems run as stored ({chosen}); {_SCENARIO_SCORING}"),
        _table(["map", "scenario file", "map file", "family", "problems run", "sha256"], files),
    ]
    rows = summary.scenarios
    bad = np.flatnonzero(rows["data_error"] == 1) if rows else np.array([], dtype=int)
    if len(bad) == 0:
        blocks.append(Block("p", "Every stated optimal length agrees with the exact optimum (within the files' 8-decimal rounding "
                                 "and their value of sqrt(2)): no data error."))  # fmt: skip
        return blocks
    table = []
    for i in bad[:DATA_ERROR_ROWS].tolist():
        m = int(rows["map_index"][i])
        table.append([
            maps[m]["scenario"] if m < len(maps) else str(m), str(int(rows["scenario_index"][i])), str(int(rows["band"][i])),
            f"({int(rows['start_col'][i])}, {int(rows['start_row'][i])})", f"({int(rows['goal_col'][i])}, {int(rows['goal_row'][i])})",
            f"{rows['scenario_optimum'][i]:.8f}", f"{rows['optimum'][i]:.8f}",
        ])  # fmt: skip
    more = f" (the first {DATA_ERROR_ROWS} are listed)" if len(bad) > DATA_ERROR_ROWS else ""
    blocks += [
        Block("p", f"**Data errors: {len(bad)} problem(s)**{more} {_DATA_ERRORS}"),
        _table(["scenario file", "problem (0-based)", "bucket", "start (x, y)", "goal (x, y)", "stated", "exact"], table),
    ]
    return blocks


#: The columns of the path-shape table (the other solved-only metric, suboptimality, is a quality column).
SHAPE_METRICS = ("length_cells_solved", "length_m_solved", "smoothness_solved", "clearance_solved")


def _budget_text(seconds: float | None, count: int | None) -> str:
    parts = ([f"{seconds:g} s"] if seconds is not None else []) + ([f"{count} expansions"] if count is not None else [])
    return " and ".join(parts) or "none"


def _budget_blocks(store: Store, summary: Summary) -> list[Block]:
    """Time used against the time budget, per planner and K, with the overruns of planners that promise to honour it."""
    e = summary.experiment
    heading = Block("h2", "Budget (time used against it)")
    if e.budget_s is None:
        count = _budget_text(None, e.budget_count)
        return [heading, Block("p", f"No time budget ({count} per rover query): there is no time to compare with.")]
    declared = {p["label"]: "ignores_budget" in p["tags"].split(",") for p in store.planners()}
    rows = []
    for label in summary.planners:
        for k in summary.ks:
            use, over = summary.get(label, k, "budget_use"), summary.get(label, k, "over_budget_rate")
            if use is None or over is None:
                continue
            tasks = round(over.value * over.n)
            if declared.get(label):
                verdict = "no: tagged ignores_budget"
            else:
                verdict = f"**no: {tasks} task(s) over budget**" if tasks else "yes"
            rows.append([label, str(k), formats.fixed(use, 2), f"{tasks} of {over.n}", verdict])
    return [
        heading,
        Block(
            "p",
            f"Each rover query had {e.budget_s:g} s, so a task of K rovers may take (K + 1) x {e.budget_s:g} s: one budget "
            "per rover and one for the shared setup. A task is over budget when its setup + planning time exceeds that by more "
            f"than {OVERRUN_TOLERANCE - 1:.0%}. Planners tagged `ignores_budget` declare that they do not honour it; an overrun "
            "by any other planner breaks the contract (docs/contract.md).",
        ),
        _table(["planner", "K", "budget use (median)", "tasks over budget", "honours the budget"], rows),
    ]


def _sample_blocks(store: Store, summary: Summary) -> list[tuple[int, Block]]:
    """(map, figure) of the sample maps' path figures."""
    queries = store.query_rows()
    blocks = []
    for map_index in range(SAMPLE_MAPS):
        arrays = store.map_arrays(map_index)
        if "cost" not in arrays:
            continue
        goals = store.queries(map_index)
        goal = figure_goal(goals)
        from_file = goals[goal].stated is not None  # a scenario file's goal is drawn at its own K, others at the largest
        k = len(goals[goal].starts) if from_file else max(summary.ks, default=1)
        goal_queries = goals[goal].take(min(k, SAMPLE_ROVERS))
        stored = store.sample_paths(map_index, goal)
        paths = {label: rovers for (label, kk), rovers in stored.items() if kk == k}
        solved = {}
        for label in summary.planners:
            mask = (queries["label"] == label) & (queries["k"] == k) & (queries["map_index"] == map_index)
            mask &= queries["goal_index"] == goal
            if mask.any():
                rovers = queries["rover_index"][mask].astype(int)
                solved[label] = {int(r) for r, ok in zip(rovers, queries["success"][mask]) if ok == 1 and r < len(goal_queries.starts)}
        if not solved:
            continue
        family = _map_record(store, map_index).get("family", "")
        title = f"map {map_index} ({family}), goal {goal}, first {len(goal_queries.starts)} of K = {k} rovers"
        if from_file:
            title += " (its longest scenario problem)"
        if summary.experiment.map_mode == "perceived":
            title += "\nnon-learned planners planned on the perceived map; every path is judged on the true one drawn here"
        figure = figures.sample_paths(summary, arrays, goal_queries.starts, goal_queries.goal, paths, solved, title,
                                      _map_record(store, map_index).get("meters_per_cell"))  # fmt: skip
        blocks.append((map_index, Block("figure", title, png=figures.png_bytes(figure), name=f"paths_map{map_index}")))
    return blocks


def _site_blocks(store: Store, summary: Summary, site: Path | None) -> list[Block]:
    """A site suite's overview: every stored path of every tile over the whole site (none for other suites)."""
    found = overview(store, summary, site)
    if found is None:
        return []
    drawn = [label for label in summary.planners if any(p.label == label for p in found.paths)]
    rovers = f"all K = {found.k}" if found.rovers_drawn == found.k else f"the first {found.rovers_drawn} of K = {found.k}"
    title = (
        f"{found.site_id}: {len(found.paths)} paths of {', '.join(drawn) or 'no planner'} on {found.tiles_drawn} of "
        f"{found.tiles} tiles ({rovers} rovers of each goal: the paths the run stores) over {found.background}"
    )
    if summary.experiment.map_mode == "perceived":
        title += "; non-learned planners planned on the perceived map, the obstacles drawn are the true ones"
    return [Block("figure", title, png=figures.png_bytes(figures.site_paths(found, summary.planners, title), palette=True),
                  name="site_paths")]


def _map_record(store: Store, map_index: int) -> dict:
    """The stored record of map ``map_index`` (family, scale, ...), or {} for a map the store does not hold."""
    return next((m for m in store.maps() if m["map_index"] == map_index), {})


def _value_map_blocks(store: Store) -> list[tuple[int, Block]]:
    """(map, figure) of every stored value map's figure."""
    entries: dict[tuple[int, int], list[tuple[str, np.ndarray]]] = {}
    for label, map_index, goal_index, values in store.value_maps():
        entries.setdefault((map_index, goal_index), []).append((label, values))
    blocks = []
    for (map_index, goal_index), found in sorted(entries.items()):
        arrays = store.map_arrays(map_index)
        if "cost" not in arrays:
            continue
        goal = store.queries(map_index)[goal_index].goal
        title = f"value maps, map {map_index}, goal {goal_index}"
        figure = figures.value_maps(found, arrays, goal, title, _map_record(store, map_index).get("meters_per_cell"))
        blocks.append((map_index, Block("figure", title, png=figures.png_bytes(figure), name=f"values_map{map_index}")))
    return blocks


def _figure_blocks(store: Store, summary: Summary, site: Path | None) -> list[Block]:
    blocks = [Block("h2", "Figures")]
    if summary.planners and summary.ks:
        k = max(summary.ks)
        split = " per map family" if summary.multi_family else ""
        caption = f"success, optimal and shorter-than-optimum rates and score at K = {k}{split}"
        blocks.append(Block("figure", caption, png=figures.png_bytes(figures.quality_bars(summary, k)), name="quality"))
    if len(summary.ks) >= 2:
        blocks.append(Block("figure", "planning time against the number of rovers", png=figures.png_bytes(figures.scaling(summary)), name="scaling"))
    else:
        blocks.append(Block("p", "Run with a list of rover counts (e.g. `--rovers 1,10,100,1000`) for the multi-rover scaling figure."))
    blocks += _site_blocks(store, summary, site)
    values = _value_map_blocks(store)
    per_map = sorted(_sample_blocks(store, summary) + values, key=lambda item: item[0])  # each map's paths, then its values
    blocks += [block for _, block in per_map]
    if not values:
        blocks.append(Block("p", "No planner in this experiment exposes `value_map(terrain, goal)`, so there are no value-map figures."))
    return blocks


def _failure_blocks(summary: Summary) -> list[Block]:
    rows = [[label, status, str(count), message] for label, reasons in summary.failures.items() for status, message, count in reasons]
    if not rows:
        return [Block("h2", "Failed tasks"), Block("p", "None: every task returned a plan.")]
    return [Block("h2", "Failed tasks"), _table(["planner", "status", "tasks", "reason"], rows)]


def _definitions() -> list[Block]:
    rows = [[name, statistic, text] for name, (statistic, text, _) in (QUERY_METRICS | SOLVED_METRICS | TASK_METRICS).items()]
    rows += [[f"paired {name}", "mean" if name != "total_time_ratio" else "geometric mean", text] for name, text in PAIRED_METRICS.items()]
    return [Block("h2", "Metric definitions"), Block("p", "Exact definitions: docs/metrics.md."), _table(["metric", "statistic", "meaning"], rows)]


def build(store: Store, baseline: str | None = None, site: Path | None = None) -> list[Block]:
    """Every block of the report of one stored experiment (``site``: where a site suite's files are, for colour)."""
    summary = summarize(store, baseline, save=False)
    return [
        Block("h1", f"roverbench comparison: {summary.experiment.suite_id}"),
        *_scenario_blocks(store, summary),
        *_quality_blocks(summary),
        *_timing_blocks(summary),
        *_budget_blocks(store, summary),
        *_figure_blocks(store, summary, site),
        *_failure_blocks(summary),
        *_experiment_blocks(store, summary),
        *_definitions(),
    ]


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: list[Block], figure_dir: str) -> str:
    out = []
    for block in blocks:
        if block.kind == "h1":
            out.append(f"# {block.text}")
        elif block.kind == "h2":
            out.append(f"## {block.text}")
        elif block.kind == "p":
            out.append(block.text)
        elif block.kind == "table":
            header, *rows = block.rows
            out.append("\n".join(["| " + " | ".join(map(_md_cell, header)) + " |", "|" + "---|" * len(header)]
                                 + ["| " + " | ".join(map(_md_cell, row)) + " |" for row in rows]))  # fmt: skip
        elif block.kind == "figure":
            out.append(f"![{_md_cell(block.text)}]({figure_dir}/{block.name}.png)")
    return "\n\n".join(out) + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:0.88em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
td:first-child,th:first-child{text-align:left}th{background:#f2f2f2}figure{margin:1em 0}img{max-width:100%}
figcaption{font-size:0.85em;color:#555}code{background:#f5f5f5;padding:0 3px}"""


def _inline(text: str) -> str:
    """Escape, then render the two Markdown marks the report uses: `code` and **bold**."""
    parts = html.escape(text).split("`")
    text = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    parts = text.split("**")
    return "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))


def to_html(blocks: list[Block]) -> str:
    title = next((b.text for b in blocks if b.kind == "h1"), "roverbench report")
    out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for block in blocks:
        if block.kind in ("h1", "h2"):
            out.append(f"<{block.kind}>{html.escape(block.text)}</{block.kind}>")
        elif block.kind == "p":
            out.append(f"<p>{_inline(block.text)}</p>")
        elif block.kind == "table":
            header, *rows = block.rows
            head = "".join(f"<th>{_inline(c)}</th>" for c in header)
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in rows)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif block.kind == "figure":
            data = base64.b64encode(block.png).decode("ascii")
            out.append(f"<figure><img alt='{html.escape(block.text)}' src='data:image/png;base64,{data}'><figcaption>{html.escape(block.text)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)


def write_report(directory: Path, baseline: str | None = None, out: Path | None = None, site: Path | None = None) -> tuple[Path, Path]:
    """Write report.md (+ figures/*.png) and report.html into ``out`` (default: the experiment's ``directory``).

    The store is only read, so an experiment on a read-only medium reports into another ``out``; ``site``
    says where a site suite's files are (default: where the run's ``--suite`` named).
    """
    store = Store.open_existing(directory)
    try:
        blocks = build(store, baseline, site)
    finally:
        store.close()
    out = directory if out is None else out
    figure_dir = out / "figures"
    figure_dir.mkdir(parents=True, exist_ok=True)
    for block in blocks:
        if block.kind == "figure":
            write_bytes(figure_dir / f"{block.name}.png", block.png)
    markdown, page = out / "report.md", out / "report.html"
    write_text(markdown, to_markdown(blocks, "figures"))
    write_text(page, to_html(blocks))
    return markdown, page
