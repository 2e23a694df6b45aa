"""A learned planner's timings on a quiet machine and beside busy processes, through the harness.

    python benchmarks/learned_under_load.py --busy 2 --repeats 3 --json load.json

Runs ``compare run --planners PLANNER --suite SUITE --rovers 1 --workers 1
--threads T`` in ``--repeats`` pairs: once on the quiet machine, then once
with ``--busy`` processes spinning on the CPU meanwhile (each a Python loop
that never sleeps), every run into a fresh directory.  Quiet and loaded runs
alternate so that a drift in the machine's own speed (a shared host) falls on
both alike.  For each run it reads the store: the median setup time (for a
learned planner, one forward pass), the median CPU time of the timed calls
(setup + planning), their median CPU / wall share and the share of tasks the
harness flagged as having waited for a CPU; and, from ``/proc/stat`` where
there is one, the share of the machine's CPU time the hypervisor stole while
the run ran.  It prints every run, the median of the quiet runs' medians, the
loaded runs' median, and their ratio.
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


def cpu_ticks() -> tuple[int, int] | None:
    """The machine's (stolen, total) CPU ticks so far, from ``/proc/stat`` (Linux only)."""
    try:
        fields = [int(value) for value in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    steal = fields[7] if len(fields) > 7 else 0
    return steal, sum(fields[:8])  # user nice system idle iowait irq softirq steal (guest time is within user)


def one_run(args: argparse.Namespace, out: Path) -> dict[str, float]:
    command = [sys.executable, "-m", "compare", "run", "--planners", args.planner, "--suite", args.suite, "--maps",
               str(args.maps), "--rovers", "1", "--workers", "1", "--threads", str(args.threads), "--out", str(out)]  # fmt: skip
    before = cpu_ticks()
    subprocess.run(command, check=True, capture_output=True)
    after = cpu_ticks()
    stolen = (after[0] - before[0]) / max(1, after[1] - before[1]) if before and after else float("nan")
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
        "steal_share": stolen,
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
                runs["loaded"].append(one_run(args, Path(scratch) / f"loaded{repeat}"))
    quiet = statistics.median(r["setup_ms"] for r in runs["quiet"])
    quiet_cpu = statistics.median(r["cpu_ms"] for r in runs["quiet"])
    print(f"{args.planner} on {args.suite}, {args.maps} maps, K = 1, 1 worker, {args.threads} thread(s); "
          f"{multiprocessing.cpu_count()} CPUs, {args.busy} busy processes in the loaded runs")  # fmt: skip
    for kind, results in runs.items():
        for r in results:
            print(f"  {kind:6s} setup median {r['setup_ms']:7.2f} ms ({r['setup_ms'] / quiet:4.2f} x quiet)   "
                  f"call CPU median {r['cpu_ms']:7.2f} ms ({r['cpu_ms'] / quiet_cpu:4.2f} x quiet)   "
                  f"CPU/wall {r['cpu_share']:4.2f}   waited for CPU {100 * r['waited_rate']:5.1f} % of {r['tasks']} tasks   "
                  f"stolen {100 * r['steal_share']:4.1f} %")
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
