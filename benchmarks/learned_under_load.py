"""A learned planner's timings on a quiet machine and beside busy processes, through the harness.

    python benchmarks/learned_under_load.py --busy 2 --repeats 3 --json load.json

Runs ``compare run --planners PLANNER --suite SUITE --rovers 1 --workers 1
--threads T`` ``--repeats`` times on the quiet machine, then as many times
with ``--busy`` processes spinning on the CPU meanwhile (each a Python loop
that never sleeps), every run into a fresh directory.  For each run it reads
the store: the median setup time (for a learned planner, one forward pass), the median
CPU time of the timed calls (setup + planning), their median CPU / wall
share and the share of tasks the harness flagged as having waited for a CPU.  It prints the median of the
quiet runs' medians, each loaded run's, and their ratio.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import sqlite3
import statistics
import subprocess
import sys
import tempfile
from contextlib import closing, contextmanager
from pathlib import Path


def _spin() -> None:
    while True:
        pass


@contextmanager
def busy(processes: int):
    """``processes`` CPU-bound processes for the duration."""
    spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(processes)]
    for spinner in spinners:
        spinner.start()
    try:
        yield
    finally:
        for spinner in spinners:
            spinner.kill()
            spinner.join()


def one_run(args: argparse.Namespace, out: Path) -> dict[str, float]:
    command = [sys.executable, "-m", "compare", "run", "--planners", args.planner, "--suite", args.suite, "--maps",
               str(args.maps), "--rovers", "1", "--workers", "1", "--threads", str(args.threads), "--out", str(out)]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True)
    with closing(sqlite3.connect(out / "results.sqlite")) as db:
        rows = db.execute("SELECT setup_s, call_s, cpu_s FROM runs WHERE status = 'done'").fetchall()
    setup = [r[0] for r in rows]
    share = [r[2] / r[1] for r in rows if r[2] is not None]
    return {
        "setup_ms": 1e3 * statistics.median(setup),
        "cpu_ms": 1e3 * statistics.median(r[2] for r in rows if r[2] is not None),
        "cpu_share": statistics.median(share),
        "waited_rate": sum(r[1] > 2 * r[2] for r in rows if r[2] is not None) / len(rows),
        "tasks": len(rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--planner", default="dbcnn-coord-ctx")
    parser.add_argument("--suite", default="grid64-v1")
    parser.add_argument("--maps", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--busy", type=int, default=2, help="CPU-bound processes beside the loaded runs")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {"quiet": [], "loaded": []}
    with tempfile.TemporaryDirectory() as scratch:
        for repeat in range(args.repeats):
            runs["quiet"].append(one_run(args, Path(scratch) / f"quiet{repeat}"))
        with busy(args.busy):
            for repeat in range(args.repeats):
                runs["loaded"].append(one_run(args, Path(scratch) / f"loaded{repeat}"))
    quiet = statistics.median(r["setup_ms"] for r in runs["quiet"])
    quiet_cpu = statistics.median(r["cpu_ms"] for r in runs["quiet"])
    print(f"{args.planner} on {args.suite}, {args.maps} maps, K = 1, 1 worker, {args.threads} thread(s); "
          f"{multiprocessing.cpu_count()} CPUs, {args.busy} busy processes in the loaded runs")  # fmt: skip
    for kind, results in runs.items():
        for r in results:
            print(f"  {kind:6s} setup median {r['setup_ms']:7.2f} ms ({r['setup_ms'] / quiet:4.2f} x quiet)   "
                  f"call CPU median {r['cpu_ms']:7.2f} ms ({r['cpu_ms'] / quiet_cpu:4.2f} x quiet)   "
                  f"CPU/wall {r['cpu_share']:4.2f}   waited for CPU {100 * r['waited_rate']:5.1f} % of {r['tasks']} tasks")
    loaded = statistics.median(r["setup_ms"] for r in runs["loaded"])
    loaded_cpu = statistics.median(r["cpu_ms"] for r in runs["loaded"])
    print(f"median of the runs' medians: setup (wall) quiet {quiet:.2f} ms, loaded {loaded:.2f} ms, ratio {loaded / quiet:.2f}; "
          f"call CPU time quiet {quiet_cpu:.2f} ms, loaded {loaded_cpu:.2f} ms, ratio {loaded_cpu / quiet_cpu:.2f}")
    if args.json:
        record = {"machine": {"python": platform.python_version(), "cpus": multiprocessing.cpu_count()}, "args": vars(args),
                  "runs": runs}  # fmt: skip
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
