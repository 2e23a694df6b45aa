"""``compare export``: CSV tables, and OMPL benchmark logs for Planner Arena.

CSV: ``queries.csv`` (one row per planner x query), ``runs.csv`` (one row
per task), ``aggregates.csv`` and ``paired.csv`` -- the store's tables joined
into flat, self-explaining columns.  A query's ``optimal`` and ``shorter``
(below the 8-connected optimum) are derived from its cost and optimum, as the
aggregates are, so every results file exports them by the same rule.

OMPL benchmark log (the text format ``ompl_benchmark_statistics.py`` turns
into the database Planner Arena plots).  The mapping, one log per rover count K:

* an OMPL *experiment* is our experiment at one K; an OMPL *run* is one of
  our queries (map, goal, rover), in the same order for every planner, so
  runs are paired across planners.  OMPL runs are usually repeated attempts at
  one problem; here they range over the suite's problems, which Planner
  Arena's per-planner distributions and averages handle the same way;
* ``time`` is the query's share of its task, (setup + planning) / K, the
  amortised multi-rover time; a task killed at its time limit gives
  limit / K, a crashed or raising one no time;
* ``solved`` is our success (a legal path reaching the goal), ``correct
  solution`` our path validity, ``approximate solution`` always 0;
* ``solution length`` is the path length in cell widths, ``best cost`` its
  ground-truth cost, ``optimality ratio`` cost / exact optimum,
  ``suboptimality`` that ratio - 1 (the grid competition's measure);
* ``first moves time`` is the task's time until every rover had its first 20
  moves (setup + the timed prefix of a ``path_prefix`` planner, else setup +
  planning): for K = 1 the grid competition's 20-step time;
* ``status`` is an enum of our statuses, ``memory`` the task's peak RSS in MB.
"""

from __future__ import annotations

import csv
import json
import math
import sqlite3
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from compare.execution.tasks import DONE, TIME_LIMIT
from compare.results.metrics import optimum_flags
from compare.results.store import Store
from compare.results.summary import Summary, aggregate_rows, paired_rows
from learned.atomic import replacing, write_text

STATUSES = ("solved", "no_path", "timeout", "collision", "loop", "step_limit", "invalid", "no_plan", "error", "crashed",
            "time_limit")  # fmt: skip

#: ``suboptimality`` is ratio - 1; the scenario columns are empty for sampled suites (and in files of schema 1).
_QUERIES_SQL = """
SELECT p.label AS planner, r.k, r.map_index, m.family, r.goal_index, x.rover_index, q.goal_row, q.goal_col,
       q.start_row, q.start_col, q.band, q.optimum, x.status, x.success, x.valid, x.cost, x.ratio,
       x.ratio - 1 AS suboptimality, x.optimal, x.collisions, x.length_cells, x.length_m, x.smoothness, x.clearance,
       x.expansions, x.samples, x.message, {scenario}
FROM results x JOIN runs r ON r.id = x.run_id JOIN planners p ON p.id = r.planner_id
JOIN maps m ON m.map_index = r.map_index
JOIN queries q ON q.map_index = r.map_index AND q.goal_index = r.goal_index AND q.rover_index = x.rover_index
{scenario_join}
ORDER BY p.position, r.k, r.map_index, r.goal_index, x.rover_index
"""
_SCENARIO_COLUMNS = ("scenario_index", "scenario_optimum", "data_error")
#: ``query_s`` = (setup + planning) / K; ``first20_s`` = setup + prefix, or setup + planning without a timed prefix.
_RUNS_SQL = """
SELECT p.label AS planner, r.k, r.map_index, m.family, r.goal_index, r.status, r.message, r.seed, r.setup_s,
       r.planning_s, {prefix} AS prefix_s, (r.setup_s + r.planning_s) / r.k AS query_s,
       r.setup_s + COALESCE({prefix}, r.planning_s) AS first20_s, r.init_s, r.setup_expansions, r.expansions, r.samples,
       r.peak_rss_bytes, r.rss_method, r.cuda_peak_bytes, r.device, r.worker_pid, r.worker_s, r.invocation_id, r.finished_at,
       {call} AS call_s, {cpu} AS cpu_s
FROM runs r JOIN planners p ON p.id = r.planner_id JOIN maps m ON m.map_index = r.map_index
ORDER BY p.position, r.k, r.map_index, r.goal_index
"""


def _queries_sql(store: Store) -> str:
    if not store.has_table("scenario_queries"):
        return _QUERIES_SQL.format(scenario=", ".join(f"NULL AS {c}" for c in _SCENARIO_COLUMNS), scenario_join="")
    join = ("LEFT JOIN scenario_queries s ON s.map_index = r.map_index AND s.goal_index = r.goal_index"
            " AND s.rover_index = x.rover_index")  # fmt: skip
    return _QUERIES_SQL.format(scenario=", ".join(f"s.{c}" for c in _SCENARIO_COLUMNS), scenario_join=join)


_AGGREGATE_COLUMNS = ("planner", "k", "family", "metric", "value", "ci_low", "ci_high", "n")
_PAIRED_COLUMNS = ("planner", "baseline", "k", "family", "metric", "value", "ci_low", "ci_high", "n")


def _write_csv(path: Path, header: Iterable[str], rows: Iterable[Iterable[object]]) -> None:
    with replacing(path) as scratch, scratch.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)


def _table_rows(rows: list[tuple], order: tuple[int, ...]) -> list[tuple]:
    """Rows as the store's tables hold them: NaN as empty (SQL NULL), sorted like ``ORDER BY``."""
    cleaned = [tuple(None if isinstance(v, float) and math.isnan(v) else v for v in row) for row in rows]
    return sorted(cleaned, key=lambda row: tuple(row[i] for i in order))


def _query_table(cursor: sqlite3.Cursor) -> tuple[list[str], list[tuple]]:
    """queries.csv's header and rows, with ``optimal`` and, after it, ``shorter`` derived from cost and optimum."""
    header = [d[0] for d in cursor.description]
    rows = cursor.fetchall()
    at = {name: header.index(name) for name in ("success", "cost", "optimum", "optimal")}

    def column(name: str) -> np.ndarray:
        return np.array([np.nan if row[at[name]] is None else row[at[name]] for row in rows], dtype=np.float64)

    optimal, shorter = optimum_flags(column("success") == 1, column("cost"), column("optimum"))
    i = at["optimal"]
    table = [(*row[:i], int(o), int(s), *row[i + 1 :]) for row, o, s in zip(rows, optimal.tolist(), shorter.tolist())]
    return [*header[: i + 1], "shorter", *header[i + 1 :]], table


def export_csv(store: Store, summary: Summary, out: Path) -> list[Path]:
    """queries.csv and runs.csv from the store, aggregates.csv and paired.csv from ``summary``, in ``out``.

    The aggregates come from the summary computed for this export, not from the
    store's tables, so an experiment on a read-only medium exports as well.
    """
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(out / "queries.csv", *_query_table(store.db.execute(_queries_sql(store))))
    added = {name: store.column_or_null("runs", f"{name}_s", "r") for name in ("call", "cpu")}
    cursor = store.db.execute(_RUNS_SQL.format(prefix=store.prefix_column(), **added))
    _write_csv(out / "runs.csv", [d[0] for d in cursor.description], cursor)
    written = [out / "queries.csv", out / "runs.csv"]
    _write_csv(out / "aggregates.csv", _AGGREGATE_COLUMNS, _table_rows(aggregate_rows(summary), (0, 1, 2, 3)))
    _write_csv(out / "paired.csv", _PAIRED_COLUMNS, _table_rows(paired_rows(summary), (0, 2, 3, 4)))
    return [*written, out / "aggregates.csv", out / "paired.csv"]


def _value(x: object) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return ""
    return f"{x:.9g}" if isinstance(x, float) else str(x)


_PROPERTIES = (
    ("time", "REAL"), ("solved", "BOOLEAN"), ("correct solution", "BOOLEAN"), ("approximate solution", "BOOLEAN"),
    ("solution length", "REAL"), ("best cost", "REAL"), ("optimality ratio", "REAL"), ("solution smoothness", "REAL"),
    ("solution clearance", "REAL"), ("collisions", "INTEGER"), ("expansions", "INTEGER"), ("status", "ENUM"), ("memory", "REAL"),
    ("suboptimality", "REAL"), ("first moves time", "REAL"),
)  # fmt: skip


def _ompl_runs(store: Store, planner_id: int, k: int) -> list[list[str]]:
    rows = store.db.execute(
        "SELECT r.status, r.setup_s, r.planning_s, r.worker_s, r.peak_rss_bytes, x.success, x.valid, x.length_cells, x.cost,"
        " x.ratio, x.smoothness, x.clearance, x.collisions, x.expansions, x.status, " + store.prefix_column() + " FROM results x"
        " JOIN runs r ON r.id = x.run_id WHERE r.planner_id = ? AND r.k = ? ORDER BY r.map_index, r.goal_index, x.rover_index",
        (planner_id, k),
    )
    out = []
    for (task_status, setup, planning, worker, rss, success, valid, length, cost, ratio, turning, clearance, collisions, expansions,
         status, prefix) in rows:  # fmt: skip
        first = None
        if task_status == DONE:
            time = (setup + planning) / k
            first = setup + (planning if prefix is None else prefix)
        elif task_status == TIME_LIMIT:
            time = worker / k
        else:
            time = None
        memory = rss / 2**20 if rss is not None else None
        suboptimality = ratio - 1.0 if ratio is not None else None
        values = (time, success, valid, 0, length, cost, ratio, turning, clearance, collisions, expansions, STATUSES.index(status), memory,
                  suboptimality, first)  # fmt: skip
        out.append([_value(v) for v in values])
    return out


def ompl_log(store: Store, k: int) -> str:
    """The OMPL benchmark log of the experiment at K = k (see the module docstring for the mapping)."""
    e = store.experiment()
    planners = store.planners()
    runs = {p["id"]: _ompl_runs(store, p["id"], k) for p in planners}
    runs = {pid: r for pid, r in runs.items() if r}
    total = store.db.execute("SELECT COALESCE(SUM(worker_s), 0) FROM runs WHERE k = ?", (k,)).fetchone()[0]
    version = e.versions.get("roverbench") or "0.0.0"
    lines = [
        f"roverbench version {version}",
        f"Experiment {e.suite_id}_K{k}",
        "4 experiment properties",
        f"suite VARCHAR(128) = {e.suite_id}",
        f"rovers_per_goal INTEGER = {k}",
        f"maps INTEGER = {e.maps}",
        f"map_mode VARCHAR(16) = {e.map_mode}",
        f"Running on {e.host.get('hostname', 'unknown')}",
        f"Starting at {e.created_at}",
        "<<<|",
        f"roverbench suite {json.dumps(e.suite)}; command: {e.command}; one run = one query (map, goal, rover)",
        "|>>>",
        "<<<|",
        f"{e.host.get('cpu', '')}, {e.host.get('cpus', '')} CPUs",
        "|>>>",
        f"{e.seed} is the random seed",
        f"{e.budget_s if e.budget_s is not None else 0:g} seconds per run",
        "0 MB per run",
        f"{max((len(r) for r in runs.values()), default=0)} runs per planner",
        f"{total:.6g} seconds spent to collect the data",
        "1 enum types",
        "status|" + "|".join(STATUSES),
        f"{len(runs)} planners",
    ]
    for planner in planners:
        if planner["id"] not in runs:
            continue
        params = planner["params"]
        lines += [planner["label"], f"{len(params) + 1} common properties", f"planner = {planner['name']}"]
        lines += [f"{key} = {value}" for key, value in sorted(params.items())]
        lines.append(f"{len(_PROPERTIES)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in _PROPERTIES]
        lines.append(f"{len(runs[planner['id']])} runs")
        lines += ["".join(f"{v}; " for v in row) for row in runs[planner["id"]]]
        lines.append(".")
    return "\n".join(lines) + "\n"


def export_ompl(store: Store, out: Path) -> list[Path]:
    """One OMPL benchmark log per rover count K, in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    ks = [row[0] for row in store.db.execute("SELECT DISTINCT k FROM runs ORDER BY k")]
    written = []
    for k in ks:
        path = out / f"{store.experiment().suite_id}_K{k}.log"
        write_text(path, ompl_log(store, k))
        written.append(path)
    return written
