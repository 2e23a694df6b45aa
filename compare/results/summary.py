"""Aggregates of a stored experiment: every metric per (planner, K, map family), with 95 % CIs.

Quality metrics are taken over *all* queries, failures included (a failed
query is unsuccessful, not optimal, scores 0 and has an infinite optimality
ratio).  Whether a query is optimal, or shorter than the 8-connected optimum,
is derived from its stored cost and optimum, so files of every version read
back with today's rule.  Path-shape metrics exist only for a path that reached the goal, so
they are averaged over the solved queries and named ``*_solved``.  Times are
medians over the tasks that returned a plan.  Paired differences compare each
planner with the baseline on exactly the queries (or tasks) both have.
docs/metrics.md has the definitions.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from compare.execution.tasks import DONE
from compare.results.metrics import optimum_flags
from compare.results.stats import Estimate, cluster_geometric_mean, cluster_mean, cluster_median, resample_weights
from compare.results.store import Experiment, Store
from compare.suites.map_modes import map_seen
from planners.base import PREFIX_MOVES

ALL = "all"
#: A task is over its time budget when setup + planning exceeds (K + 1) x budget_s by more than this factor
#: (docs/contract.md: each rover gets the budget, the shared setup one more; the margin absorbs clock and start-up noise).
OVERRUN_TOLERANCE = 1.1
#: A task waited for a CPU when the wall time of its planner's call exceeds this many times the CPU time it used.
CONTENTION_FACTOR = 2.0

#: name -> (statistic, what it is, unit); the order is the order of tables.
QUERY_METRICS = {
    "success_rate": ("mean", "fraction of queries solved with a legal path to the goal", ""),
    "optimal_rate": ("mean", "fraction of queries solved at the optimum cost (equal up to rounding)", ""),
    "shorter_rate": ("mean", "fraction of queries solved below the 8-connected optimum (any-angle paths; not optimal)", ""),
    "score": ("mean", "optimum / cost per query, 0 when it failed (SPL-style)", ""),
    "ratio_median": ("median", "median of cost / optimum, failures counted as infinite", ""),
    "collision_rate": ("mean", "fraction of queries whose returned path breaks the move rule or touches an obstacle", ""),
    "expansions_per_rover": ("mean", "expansions (or iterations) per rover, setup excluded", ""),
}
SOLVED_METRICS = {
    "length_cells_solved": ("mean", "path length in cell widths, solved queries", "cells"),
    "length_m_solved": ("mean", "path length in metres, solved queries (maps with a known scale)", "m"),
    "smoothness_solved": ("mean", "total absolute heading change, solved queries", "rad"),
    "clearance_solved": ("mean", "smallest centre distance to an obstacle cell, solved queries", "cells"),
    "suboptimality_solved": ("mean", "cost / optimum - 1, solved queries (the grid competition's suboptimality)", ""),
}
TASK_METRICS = {
    "setup_ms": ("median", "once-per-(map, goal) setup time", "ms"),
    "planning_ms": ("median", "planning time for all K rovers together", "ms"),
    "total_ms": ("median", "setup + planning for all K rovers", "ms"),
    "per_rover_ms": ("median", "planning time per rover (planning / K)", "ms"),
    "query_ms": ("median", "time per query: (setup + planning) / K, the shared setup split over the K rovers", "ms"),
    "first20_ms": (
        "median",
        f"until every rover had its first {PREFIX_MOVES} moves: setup + prefix (path_prefix planners) or setup + planning",
        "ms",
    ),
    "init_s": ("median", "initialisation of a fresh worker (import, construction, warm-up call)", "s"),
    "expansions_per_task": ("mean", "expansions of setup and all rovers of a task", ""),
    "peak_rss_mb": ("max", "peak resident memory of a worker during a task", "MB"),
    "cuda_peak_mb": ("max", "peak CUDA memory allocated during a task", "MB"),
    "cpu_ms": ("median", "CPU time of the planner's whole plan call (every thread of its worker; setup, planning and "
               "the call's own overhead): unlike wall time it hardly grows when other processes compete for the CPU",
               "ms"),  # fmt: skip
    "cpu_share": ("median", "CPU time over wall time of the planner's timed call (about 1 for one busy thread; "
                  "far below 1: it waited for a CPU)", ""),  # fmt: skip
    "contended_rate": ("mean", f"fraction of tasks whose timed call took over {CONTENTION_FACTOR:g} x its CPU time "
                       "(the planner waited for a CPU: its times measure the machine's load)", ""),  # fmt: skip
    "budget_use": ("median", "setup + planning over the task's time budget, (K + 1) x budget (above 1: over it)", ""),
    "over_budget_rate": ("mean", f"fraction of tasks over (K + 1) x budget by more than {OVERRUN_TOLERANCE - 1:.0%}", ""),
}
PAIRED_METRICS = {
    "success_rate": "difference in success rate (planner - baseline), same queries",
    "optimal_rate": "difference in optimal rate, same queries",
    "score": "difference in score, same queries",
    "total_time_ratio": "geometric mean of total-time ratios (planner / baseline), same tasks",
}


@dataclass
class Summary:
    """Aggregates of one experiment, keyed by (planner, k, family, metric)."""

    experiment: Experiment
    planners: list[str]
    ks: list[int]
    families: list[str]
    baseline: str
    aggregates: dict[tuple[str, int, str, str], Estimate] = field(default_factory=dict)
    paired: dict[tuple[str, int, str, str], Estimate] = field(default_factory=dict)
    tasks: dict[tuple[str, int], Counter] = field(default_factory=dict)
    #: how the queries ended, by rover status (``planners.Status`` values), per (planner, k)
    outcomes: dict[tuple[str, int], Counter] = field(default_factory=dict)
    devices: dict[str, str] = field(default_factory=dict)
    #: what each planner planned on: the run's map mode, or the image (``compare.suites.map_modes.map_seen``)
    map_seen: dict[str, str] = field(default_factory=dict)
    failures: dict[str, list[tuple[str, str, int]]] = field(default_factory=dict)
    #: planners whose tasks timed a path prefix (the others' first moves come with the whole path)
    prefix_planners: set[str] = field(default_factory=set)
    #: the queries read from problem files, with the files' optima and data-error flags (Store.scenario_rows)
    scenarios: dict[str, np.ndarray] = field(default_factory=dict)
    #: threads per worker of the invocations that recorded it (older files did not)
    threads: list[int] = field(default_factory=list)

    @property
    def data_errors(self) -> int:
        """Scenario problems whose stated optimum disagrees with the exact one."""
        return int(np.sum(self.scenarios["data_error"] == 1)) if self.scenarios else 0

    def get(self, planner: str, k: int, metric: str, family: str = ALL) -> Estimate | None:
        return self.aggregates.get((planner, k, family, metric))

    def diff(self, planner: str, k: int, metric: str, family: str = ALL) -> Estimate | None:
        return self.paired.get((planner, k, family, metric))

    @property
    def multi_family(self) -> bool:
        return len(self.families) > 1


def _query_values(q: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    success = q["success"] == 1
    optimal, shorter = optimum_flags(success, q["cost"], q["optimum"])
    with np.errstate(divide="ignore"):
        score = np.where(success, 1.0 / q["ratio"], 0.0)
    return {
        "success_rate": success.astype(float),
        "optimal_rate": optimal.astype(float),
        "shorter_rate": shorter.astype(float),
        "score": score,
        "ratio_median": np.where(success, q["ratio"], np.inf),
        "collision_rate": (q["collisions"] > 0).astype(float),
        "expansions_per_rover": q["expansions"],
        "length_cells_solved": q["length_cells"],
        "length_m_solved": q["length_m"],
        "smoothness_solved": q["smoothness"],
        "clearance_solved": q["clearance"],
        "suboptimality_solved": np.where(success, q["ratio"] - 1.0, np.nan),
    }


def total_seconds(r: dict[str, np.ndarray]) -> np.ndarray:
    """A task's time: its planner's shared setup plus the planning of all of its rovers."""
    return r["setup_s"] + r["planning_s"]


def _task_values(r: dict[str, np.ndarray], budget_s: float | None) -> dict[str, np.ndarray]:
    total = total_seconds(r)
    used = total / ((r["k"] + 1) * budget_s) if budget_s else np.full(len(r["k"]), np.nan)
    return {
        "setup_ms": r["setup_s"] * 1e3,
        "planning_ms": r["planning_s"] * 1e3,
        "total_ms": total * 1e3,
        "per_rover_ms": r["planning_s"] / r["k"] * 1e3,
        "query_ms": total / r["k"] * 1e3,
        "first20_ms": (r["setup_s"] + np.where(np.isnan(r["prefix_s"]), r["planning_s"], r["prefix_s"])) * 1e3,
        "init_s": np.where(r["init_s"] > 0, r["init_s"], np.nan),
        "expansions_per_task": r["expansions"],
        "peak_rss_mb": r["peak_rss_bytes"] / 2**20,
        "cuda_peak_mb": r["cuda_peak_bytes"] / 2**20,
        "cpu_ms": r["cpu_s"] * 1e3,
        "cpu_share": r["cpu_s"] / r["call_s"],
        "contended_rate": np.where(np.isnan(r["cpu_s"]), np.nan, r["call_s"] > CONTENTION_FACTOR * r["cpu_s"]),
        "budget_use": used,
        "over_budget_rate": np.where(np.isnan(used), np.nan, used > OVERRUN_TOLERANCE),
    }


def _estimate(statistic: str, values: np.ndarray, cluster: np.ndarray, weights: np.ndarray) -> Estimate | None:
    keep = ~np.isnan(values)
    values, cluster = values[keep], cluster[keep]
    if values.size == 0:
        return None
    if statistic == "max":
        return Estimate(float(values.max()), None, None, int(values.size))
    if statistic == "median":
        return cluster_median(values, cluster, weights)
    return cluster_mean(values, cluster, weights)


def _pair_index(a: dict[str, np.ndarray], b: dict[str, np.ndarray], fields: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Positions in a and b of the rows with equal ``fields`` (non-negative integers; each combination unique in its side).

    Each row's fields are packed into one int64 key, each given the bits its
    largest value needs (exact, and fast to sort); records, much slower to
    sort, only where they would need more than 63 bits.
    """
    widths = [max(int(a[name].max(initial=0)), int(b[name].max(initial=0))).bit_length() for name in fields]

    def keys(rows: dict[str, np.ndarray]) -> np.ndarray:
        if sum(widths) > 63:
            key = np.empty(len(rows[fields[0]]), dtype=[(name, np.int64) for name in fields])
            for name in fields:
                key[name] = rows[name]
            return key
        key = np.zeros(len(rows[fields[0]]), dtype=np.int64)
        for name, width in zip(fields, widths):
            key = (key << width) | rows[name].astype(np.int64)
        return key

    _, ia, ib = np.intersect1d(keys(a), keys(b), assume_unique=True, return_indices=True)
    return ia, ib


def _select(rows: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    return {name: column[mask] for name, column in rows.items()}


def summarize(store: Store, baseline: str | None = None, save: bool = True) -> Summary:
    """Compute every aggregate from the stored results; ``save`` writes them back to the store's tables.

    Report and export pass ``save=False``: they read an experiment, possibly an archived, read-only one.
    """
    experiment = store.experiment()
    records = store.planners()
    labels = [p["label"] for p in records]
    maps = store.maps()
    families = sorted({m["family"] for m in maps}, key=[m["family"] for m in maps].index)
    queries, runs = store.query_rows(), store.run_rows()
    ks = sorted({int(k) for k in runs["k"]}) if len(runs["k"]) else list(experiment.rovers)
    chosen = baseline if baseline is not None else (labels[0] if labels else "")
    summary = Summary(experiment, labels, ks, families, chosen, scenarios=store.scenario_rows())
    summary.threads = sorted({i["threads"] for i in store.invocations() if i["threads"] is not None})
    summary.map_seen = {p["label"]: map_seen(experiment.map_mode, p["tags"].split(",")) for p in records}
    groups = [(ALL, [m["map_index"] for m in maps])]
    if len(families) > 1:
        groups += [(f, [m["map_index"] for m in maps if m["family"] == f]) for f in families]
    qvalues, tvalues = _query_values(queries), _task_values(runs, experiment.budget_s)
    for family, members in groups:
        position = np.full(max([m["map_index"] for m in maps], default=0) + 1, -1)
        position[members] = np.arange(len(members))
        weights = resample_weights(len(members), experiment.seed)
        in_q = np.isin(queries["map_index"], members)
        in_t = np.isin(runs["map_index"], members)
        for label in labels:
            for k in ks:
                q_mask = in_q & (queries["label"] == label) & (queries["k"] == k)
                t_mask = in_t & (runs["label"] == label) & (runs["k"] == k)
                q_cluster = position[queries["map_index"][q_mask].astype(int)]
                done = t_mask & (runs["status"] == DONE)
                t_cluster = position[runs["map_index"][done].astype(int)]
                for metric, (statistic, _, _) in (QUERY_METRICS | SOLVED_METRICS).items():
                    estimate = _estimate(statistic, qvalues[metric][q_mask], q_cluster, weights)
                    if estimate is not None:
                        summary.aggregates[(label, k, family, metric)] = estimate
                for metric, (statistic, _, _) in TASK_METRICS.items():
                    estimate = _estimate(statistic, tvalues[metric][done], t_cluster, weights)
                    if estimate is not None:
                        summary.aggregates[(label, k, family, metric)] = estimate
                if family == ALL:
                    summary.tasks[(label, k)] = Counter(runs["status"][t_mask].tolist())
                    summary.outcomes[(label, k)] = Counter(queries["status"][q_mask].tolist())
                if label != chosen:
                    _paired(summary, label, k, family, queries, runs, q_mask, in_q, in_t, qvalues, position, weights)
    for label in labels:
        mine = runs["label"] == label
        devices = Counter(d for d in runs["device"][mine].tolist() if d)
        summary.devices[label] = ", ".join(sorted(devices)) or "-"
        if np.any(mine & (runs["status"] == DONE) & ~np.isnan(runs["prefix_s"])):
            summary.prefix_planners.add(label)
        failed = mine & (runs["status"] != DONE)
        reasons = Counter(zip(runs["status"][failed].tolist(), runs["message"][failed].tolist()))
        summary.failures[label] = [(status, message, count) for (status, message), count in reasons.most_common()]
    if save:
        store.write_summary(aggregate_rows(summary), paired_rows(summary))
    return summary


def _paired(summary: Summary, label: str, k: int, family: str, queries: dict, runs: dict, q_mask: np.ndarray,
            in_q: np.ndarray, in_t: np.ndarray, qvalues: dict, position: np.ndarray, weights: np.ndarray) -> None:  # fmt: skip
    base_q = in_q & (queries["label"] == summary.baseline) & (queries["k"] == k)
    mine, theirs = _select(queries, q_mask), _select(queries, base_q)
    ia, ib = _pair_index(mine, theirs, ("map_index", "goal_index", "rover_index"))
    cluster = position[mine["map_index"][ia].astype(int)]
    for metric in ("success_rate", "optimal_rate", "score"):
        if len(ia):
            difference = qvalues[metric][q_mask][ia] - qvalues[metric][base_q][ib]
            summary.paired[(label, k, family, metric)] = cluster_mean(difference, cluster, weights)
    done = runs["status"] == DONE
    mine_t = _select(runs, in_t & done & (runs["label"] == label) & (runs["k"] == k))
    base_t = _select(runs, in_t & done & (runs["label"] == summary.baseline) & (runs["k"] == k))
    ia, ib = _pair_index(mine_t, base_t, ("map_index", "goal_index"))
    total_a = total_seconds(mine_t)[ia]
    total_b = total_seconds(base_t)[ib]
    keep = (total_a > 0) & (total_b > 0)
    if keep.any():
        cluster = position[mine_t["map_index"][ia][keep].astype(int)]
        summary.paired[(label, k, family, "total_time_ratio")] = cluster_geometric_mean(total_a[keep] / total_b[keep], cluster, weights)


def aggregate_rows(summary: Summary) -> list[tuple]:
    """Rows of the ``aggregates`` table (docs/results-schema.md)."""
    return [(p, k, f, m, e.value, e.low, e.high, e.n) for (p, k, f, m), e in summary.aggregates.items()]


def paired_rows(summary: Summary) -> list[tuple]:
    """Rows of the ``paired`` table."""
    return [(p, summary.baseline, k, f, m, e.value, e.low, e.high, e.n) for (p, k, f, m), e in summary.paired.items()]
