"""The Ray executor against the local one: per-task overhead at K = 1, 10, 100, and throughput with 1 and 2 workers.

    python benchmarks/ray_executor.py --suite grid64-v1 --planner dijkstra --maps 10 --rovers 1,10,100 --repeats 3

Every run is a fresh experiment through the ``Runner`` the CLI uses, with a
fresh executor; one local Ray instance (``--ray-cpus`` CPUs, default all of
them) is started once and joined by every Ray run, as ``--ray-address`` joins a
cluster.  Both figures count from the first finished task to the last, so the
one-off start-up (worker processes, Ray actors, planner imports) stays out:

* overhead per task (one worker): the steady wall time minus the planner's
  own time (setup + planning + initialisation, as its Plan and worker report
  them), divided by the tasks -- map generation, queries, dispatch, transfer,
  scoring and the SQLite commits;
* throughput: finished tasks per second of steady wall time, with 1 and 2
  workers, on a sweep whose tasks are mostly planning (``--throughput-planner``
  with a count budget), so that the driver's own work does not cap it;
* what the driver spends per task (maps and queries, scoring, the SQLite
  commit) and the pickled sizes of a task and its result (docs/scaling.md).

Medians over ``--repeats`` runs; ratios are Ray / local and 2 workers / 1 worker.
"""

from __future__ import annotations

import argparse
import logging
import os
import pickle
import platform
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

import ray

from compare.cli.specs import resolve_all
from compare.execution.executor import LocalProcessExecutor
from compare.execution.ray_executor import RayExecutor
from compare.execution.runner import RunConfig, Runner
from compare.suites.registry import get_suite

EXECUTORS = {"local": LocalProcessExecutor, "ray": RayExecutor}


def one_run(executor: str, workers: int, suite: str, planner: str, maps: int, k: int, budget: float | None, seed: int,
            out: Path) -> dict:  # fmt: skip
    config = RunConfig(get_suite(suite), (resolve_all(planner)[0],), maps, (k,), seed, budget, "oracle", workers, out)
    stamps: list[float] = []
    outcome = Runner(config, EXECUTORS[executor](workers), on_task=lambda key, status: stamps.append(time.perf_counter())).run()
    outcome.store.close()
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute("SELECT worker_pid, setup_s + planning_s + init_s FROM runs ORDER BY id").fetchall()  # as they finished
    # Steady state: from the moment every worker has delivered its first task (start-up and imports behind it) to the last task.
    first = max(next(i for i, (pid, _) in enumerate(rows) if pid == worker) for worker in {pid for pid, _ in rows})
    steady = stamps[-1] - stamps[first]
    tasks = len(stamps) - 1 - first
    return {
        "overhead_ms": 1e3 * (steady - sum(s for _, s in rows[first + 1 :])) / tasks,  # meaningful with one worker
        "tasks_per_s": tasks / steady,
    }


class _Sizes:
    """Wraps an executor and records the pickled size of every task and result passing through the driver."""

    def __init__(self, inner: LocalProcessExecutor) -> None:
        self.inner, self.workers, self.task_bytes, self.result_bytes = inner, inner.workers, [], []

    def _measured(self, tasks):
        for task in tasks:
            self.task_bytes.append(len(pickle.dumps(task)))
            yield task

    def run(self, tasks):
        for task, result in self.inner.run(self._measured(tasks)):
            self.result_bytes.append(len(pickle.dumps(result)))
            yield task, result

    def close(self) -> None:
        self.inner.close()


def driver_costs(suite: str, planner: str, maps: int, k: int, seed: int, out: Path) -> dict:
    """What the driver spends per task (maps and queries, scoring, the SQLite commit) and the bytes each task moves."""
    config = RunConfig(get_suite(suite), (resolve_all(planner)[0],), maps, (k,), seed, 5.0, "oracle", 1, out)
    executor = _Sizes(LocalProcessExecutor(1))
    outcome = Runner(config, executor).run()
    outcome.store.close()
    tasks = outcome.tasks_run
    return {"prepare_ms": 1e3 * outcome.prepare_s / tasks, "score_ms": 1e3 * outcome.score_s / tasks,
            "store_ms": 1e3 * outcome.store_s / tasks, "task_kib": statistics.median(executor.task_bytes) / 1024,
            "result_kib": statistics.median(executor.result_bytes) / 1024, "db_kib": (out / "results.sqlite").stat().st_size / 1024 / tasks}  # fmt: skip


def median_of(repeats: int, *args: object) -> dict:
    runs = []
    for repeat in range(repeats):
        with tempfile.TemporaryDirectory() as directory:
            runs.append(one_run(*args, Path(directory) / f"r{repeat}"))
    return {key: statistics.median(r[key] for r in runs) for key in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--suite", default="grid64-v1")
    parser.add_argument("--planner", default="dijkstra")
    parser.add_argument("--maps", type=int, default=10)
    parser.add_argument("--rovers", default="1,10,100")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--throughput-planner", default="rrtstar:iterations=3000",
                        help="a planner whose tasks are mostly planning (run with a count budget, no wall-time budget)")
    parser.add_argument("--throughput-maps", type=int, default=12)
    parser.add_argument("--throughput-rovers", type=int, default=4)
    parser.add_argument("--ray-cpus", type=int, default=os.cpu_count())
    args = parser.parse_args()
    rovers = [int(v) for v in args.rovers.split(",")]
    ray.init(num_cpus=args.ray_cpus, include_dashboard=False, logging_level=logging.WARNING)
    load = os.getloadavg()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, Ray {ray.__version__}; "
          f"suite {args.suite}, planner {args.planner}, {args.maps} maps, medians of {args.repeats} runs; "
          f"load average at start {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}")  # fmt: skip
    print()
    print("Overhead per task, one worker (steady state: wall time not spent in the planner, per task)")
    print()
    print("| K (rovers per task) | tasks | local | ray | ray / local |")
    print("|---:|---:|---:|---:|---:|")
    tasks = args.maps * get_suite(args.suite).goals_per_map
    for k in rovers:
        local, on_ray = (median_of(args.repeats, name, 1, args.suite, args.planner, args.maps, k, 5.0, args.seed) for name in EXECUTORS)
        print(f"| {k} | {tasks} | {local['overhead_ms']:.2f} ms | {on_ray['overhead_ms']:.2f} ms | "
              f"{on_ray['overhead_ms'] / local['overhead_ms']:.2f} |")  # fmt: skip
    print()
    print(f"Throughput: {args.throughput_planner}, K = {args.throughput_rovers}, {args.throughput_maps} maps, no wall-time budget "
          "(finished tasks per second once every worker has finished its first task)")  # fmt: skip
    print()
    print("| executor | 1 worker | 2 workers | 2 / 1 |")
    print("|---|---:|---:|---:|")
    for name in EXECUTORS:
        one, two = (median_of(args.repeats, name, w, args.suite, args.throughput_planner, args.throughput_maps, args.throughput_rovers,
                              None, args.seed)["tasks_per_s"] for w in (1, 2))  # fmt: skip
        print(f"| {name} | {one:.1f} /s | {two:.1f} /s | {two / one:.2f} |")
    print()
    print("What the driver does per task (local executor, one worker): maps + queries + optima, scoring, the SQLite commit; "
          "pickled task and result; results file growth")  # fmt: skip
    print()
    print("| K | prepare | score | commit | driver total | driver ceiling | task | result | results file |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in rovers:
        with tempfile.TemporaryDirectory() as directory:
            c = driver_costs(args.suite, args.planner, args.maps, k, args.seed, Path(directory) / "sizes")
        total = c["prepare_ms"] + c["score_ms"] + c["store_ms"]
        print(f"| {k} | {c['prepare_ms']:.2f} ms | {c['score_ms']:.2f} ms | {c['store_ms']:.2f} ms | {total:.2f} ms | "
              f"{1e3 / total:.0f} tasks/s | {c['task_kib']:.1f} KiB | {c['result_kib']:.1f} KiB | {c['db_kib']:.1f} KiB |")  # fmt: skip
    load = os.getloadavg()
    print()
    print(f"# load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}")
    ray.shutdown()


if __name__ == "__main__":
    main()
