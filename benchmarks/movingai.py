"""Jump-point search against our A* and pyastar2d on MovingAI benchmark maps and their scenarios.

    python benchmarks/movingai.py --dir ../shared/movingai --min-bucket 50 --repeats 3

Every problem of the chosen buckets is one query (K = 1) on its map, run as
a user runs it: ``planner.plan(map, goal, start)``, its setup included;
``jps`` reuses the map-sized arrays and the jump table its previous query on
the same map left (as it does for any caller who plans on one map
repeatedly).  The tools take turns query by query, so that a drift in the
machine's speed during the run (on a shared VM, 20 % between runs of a few
minutes) falls on all of them alike.  A query's
time is the best of ``--repeats`` runs; the table gives medians over a map's
problems.  Our planners must return the scenario's optimal length (within
the file's rounding, ``terrain.movingai.agrees_with_file``): a mismatch is
counted and printed.  pyastar2d solves an easier problem (a diagonal step
costs 1, corners may be cut), so its lengths are not checked; it gets the
obstacle map as float32 weights, built once per map (not timed).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from functools import partial
from pathlib import Path

import numpy as np
import pyastar2d

import planners
import terrain
from terrain.movingai import agrees_with_file, check_scenarios

MAPS = ("random512-25-0", "32room_000", "Berlin_0_512")


def best_time(query, repeats: int) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeats):
        started = time.perf_counter()
        result = query()
        best = min(best, time.perf_counter() - started)
    return best, result


def problems(directory: Path, name: str, min_bucket: int, max_problems: int | None):
    """The map and its scenario problems of buckets >= min_bucket (evenly thinned to ``max_problems``)."""
    world = terrain.load_movingai(directory / f"{name}.map")
    scenarios = terrain.read_scenarios(directory / f"{name}.map.scen")
    check_scenarios(world, scenarios)
    chosen = scenarios.select(scenarios.buckets >= min_bucket)
    if max_problems is not None and len(chosen) > max_problems:
        chosen = chosen.select(np.linspace(0, len(chosen) - 1, max_problems).round().astype(np.int64))
    return world, chosen


def run(directory: Path, names: list[str], min_bucket: int, max_problems: int | None, repeats: int) -> list[dict]:
    jps, astar = planners.make("jps"), planners.make("astar")
    warm = terrain.Terrain.from_obstacles(np.zeros((8, 8), dtype=bool))
    for planner in (jps, astar):
        planner.plan(warm, (7, 7), (0, 0))  # load the compiled kernels
    rows, measured = [], []
    for name in names:
        world, chosen = problems(directory, name, min_bucket, max_problems)
        weights = np.where(world.free, 1.0, np.inf).astype(np.float32)
        times: dict[str, list[float]] = {"jps": [], "astar": [], "pyastar2d": []}
        lengths: dict[str, list[float]] = {"jps": [], "astar": []}
        expansions: dict[str, list[int]] = {"jps": [], "astar": []}
        for start, goal in zip(chosen.starts.tolist(), chosen.goals.tolist()):
            start, goal = tuple(start), tuple(goal)
            for tool, planner in (("jps", jps), ("astar", astar)):
                seconds, plan = best_time(partial(planner.plan, world, goal, start), repeats)
                times[tool].append(seconds)
                lengths[tool].append(plan[0].cost)
                expansions[tool].append(plan[0].expansions)
            seconds, _ = best_time(partial(pyastar2d.astar_path, weights, start, goal, allow_diagonal=True), repeats)
            times["pyastar2d"].append(seconds)
        wrong = {tool: int((~agrees_with_file(np.array(values), chosen.optimal)).sum()) for tool, values in lengths.items()}
        measured.append((len(chosen), times, expansions, wrong))
        rows.append(summary_row(name, min_bucket, *measured[-1]))
        print_row(rows[-1])
    if len(names) > 1:  # the medians over every problem of every map, as one benchmark set
        rows.append(summary_row("all maps", min_bucket, *pooled(measured)))
        print_row(rows[-1])
    return rows


def pooled(measured: list[tuple[int, dict, dict, dict]]) -> tuple[int, dict, dict, dict]:
    """Every map's (problems, times, expansions, not optimal) as one set: counts summed, per-query lists joined."""

    def joined(part: int) -> dict:
        return {tool: sum((m[part][tool] for m in measured), []) for tool in measured[0][part]}

    wrong = {tool: sum(m[3][tool] for m in measured) for tool in measured[0][3]}
    return sum(m[0] for m in measured), joined(1), joined(2), wrong


def workspace_times(directory: Path, names: list[str], repeats: int) -> dict[str, float]:
    """Median ms of making ``jps``'s per-map workspace (arrays and jump table): what a first query on a map adds."""
    from planners.jps import _Workspace

    medians = {}
    for name in names:
        world = terrain.load_movingai(directory / f"{name}.map")
        _Workspace.allocate(world)  # compile and load the table kernel first
        medians[name] = statistics.median(best_time(partial(_Workspace.allocate, world), 1)[0] for _ in range(repeats)) * 1e3
        print(f"{name:<16} jps workspace and jump table {medians[name]:.1f} ms (median of {repeats})", flush=True)
    return medians


def summary_row(name: str, min_bucket: int, problems: int, times: dict, expansions: dict, wrong: dict) -> dict:
    """Medians of per-query times and expansions, and the ratios the targets are stated in."""
    medians = {tool: statistics.median(values) for tool, values in times.items()}
    return {
        "map": name,
        "problems": problems,
        "buckets": f">= {min_bucket}",
        "median_ms": {tool: value * 1e3 for tool, value in medians.items()},
        "median_expansions": {tool: statistics.median(values) for tool, values in expansions.items()},
        "not_optimal": wrong,
        "jps_over_pyastar2d": medians["jps"] / medians["pyastar2d"],
        "astar_over_jps": medians["astar"] / medians["jps"],
    }


def print_row(row: dict) -> None:
    ms, wrong = row["median_ms"], row["not_optimal"]
    print(
        f"{row['map']:<16} n={row['problems']:<5} jps {ms['jps']:7.3f} ms  astar {ms['astar']:7.3f} ms  "
        f"pyastar2d {ms['pyastar2d']:7.3f} ms  jps/pyastar2d {row['jps_over_pyastar2d']:.3f}  "
        f"astar/jps {row['astar_over_jps']:.2f}  not optimal: jps {wrong['jps']}, astar {wrong['astar']}",
        flush=True,
    )


def markdown_table(rows: list[dict]) -> str:
    """The rows as the table docs/performance.md shows."""
    lines = [
        "| map | problems | jps | astar | pyastar2d | jps / pyastar2d | astar / jps | not optimal (jps, astar) |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in rows:
        ms = row["median_ms"]
        lines.append(
            f"| {row['map']} | {row['problems']} | {ms['jps']:.3f} ms | {ms['astar']:.3f} ms | {ms['pyastar2d']:.3f} ms | "
            f"{row['jps_over_pyastar2d']:.3f} | {row['astar_over_jps']:.2f} | {row['not_optimal']['jps']}, {row['not_optimal']['astar']} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--dir",
        type=Path,
        default=Path(__file__).resolve().parents[2] / "shared" / "movingai",
        help="folder of .map and .map.scen files",
    )
    parser.add_argument("--maps", default=",".join(MAPS), help="comma-separated map names (without .map)")
    parser.add_argument("--min-bucket", type=int, default=50, help="smallest scenario bucket to run")
    parser.add_argument("--max-problems", type=int, help="at most this many problems per map, evenly spread (a quick check)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per query; its time is the best")
    parser.add_argument("--out", type=Path, help="write the rows as JSON here")
    parser.add_argument("--markdown", action="store_true", help="print the result as a Markdown table at the end")
    parser.add_argument("--setup-only", action="store_true", help="only time jps's once-per-map workspace (median of --repeats)")
    args = parser.parse_args()
    if args.setup_only:
        workspace_times(args.dir, args.maps.split(","), args.repeats)
        return
    rows = run(args.dir, args.maps.split(","), args.min_bucket, args.max_problems, args.repeats)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "machine": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "args": vars(args) | {"out": str(args.out), "dir": str(args.dir)},
        }
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    if args.markdown:
        print(markdown_table(rows))


if __name__ == "__main__":
    main()
