"""Harness overhead per query: the wall time of ``compare run`` that is not the planner's own time.

    python benchmarks/harness_overhead.py --suite grid64-v1 --planner dijkstra --maps 10 --rovers 1,10,100 --repeats 3

Each repeat is a fresh experiment (new results file, new worker) run through
the same ``Runner`` the CLI uses, with one worker.  The planner's own time is
what its ``Plan`` reports (setup + planning) plus its initialisation in the
worker (import, construction, warm-up call); everything else is overhead:
map generation, query sampling with the exact expert, dispatch and
inter-process transfer, worker bookkeeping, scoring on the ground truth and
the SQLite commits.  Two figures per K:

* ``total``: all overhead, worker start-up included, divided by the queries;
* ``steady``: from the first finished task to the last, i.e. without the
  one-off start-up, divided by the queries of those tasks.

Phases timed inside the main process (``prepare``: maps, queries and optima;
``score``; ``store``) are shown per query too; the rest is dispatch, IPC and
the worker's own bookkeeping.  Medians over repeats.
"""

from __future__ import annotations

import argparse
import platform
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

import planners
from compare.execution.runner import RunConfig, Runner
from compare.suites.registry import get_suite


def one_run(suite_id: str, planner: str, maps: int, k: int, seed: int, out: Path) -> dict:
    config = RunConfig(get_suite(suite_id), (planners.spec(planner),), maps, (k,), seed, 5.0, "oracle", 1, out)
    stamps: list[float] = []
    runner = Runner(config, on_task=lambda key, status: stamps.append(time.perf_counter()))
    started = time.perf_counter()
    outcome = runner.run()
    outcome.store.close()
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute("SELECT setup_s + planning_s, init_s FROM runs ORDER BY id").fetchall()
    planner_s = sum(s for s, _ in rows) + sum(i for _, i in rows)
    queries = outcome.queries_run
    rest = rows[1:]
    steady_wall = stamps[-1] - stamps[0]
    steady_planner = sum(s for s, _ in rest) + sum(i for _, i in rest)
    return {
        "total_ms": 1e3 * (outcome.wall_s - planner_s) / queries,
        "steady_ms": 1e3 * (steady_wall - steady_planner) / (queries - k) if len(rows) > 1 else float("nan"),
        "prepare_ms": 1e3 * outcome.prepare_s / queries,
        "score_ms": 1e3 * outcome.score_s / queries,
        "store_ms": 1e3 * outcome.store_s / queries,
        "planner_ms": 1e3 * planner_s / queries,
        "wall_s": outcome.wall_s,
        "queries": queries,
        "first_result_s": stamps[0] - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--suite", default="grid64-v1")
    parser.add_argument("--planner", default="dijkstra")
    parser.add_argument("--maps", type=int, default=10)
    parser.add_argument("--rovers", default="1,10,100")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}; suite {args.suite}, "
          f"planner {args.planner}, {args.maps} maps, one worker, medians of {args.repeats} runs")  # fmt: skip
    print("| K | queries | overhead/query total | overhead/query steady | prepare | score | store | planner/query | wall | first result |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in (int(v) for v in args.rovers.split(",")):
        runs = []
        for repeat in range(args.repeats):
            with tempfile.TemporaryDirectory() as directory:
                runs.append(one_run(args.suite, args.planner, args.maps, k, args.seed, Path(directory) / f"r{repeat}"))
        m = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
        print(f"| {k} | {m['queries']:.0f} | {m['total_ms']:.3f} ms | {m['steady_ms']:.3f} ms | {m['prepare_ms']:.3f} ms | "
              f"{m['score_ms']:.3f} ms | {m['store_ms']:.3f} ms | {m['planner_ms']:.3f} ms | {m['wall_s']:.2f} s | {m['first_result_s']:.2f} s |")  # fmt: skip


if __name__ == "__main__":
    main()
