"""Many rovers sharing one goal: what each planner pays per rover once its shared work is done.

    python benchmarks/many_rovers.py --rovers 1,10,100,1000,10000,100000 --repeats 5

One map (``grid-rects-v1`` 64x64, and a ``mars-synth-v1`` 128-px image
planned as 32x32 cells), one goal, the same K starts for every planner (drawn
uniformly, with repeats, from the free cells that reach the goal), one thread
for numba and torch, one process.  For each planner and K, medians over
repeats of:

* ``total``: the wall time of the whole ``planner.plan`` call;
* ``setup``: the shared work the Plan reports (backward search, forward pass);
* ``planning``: the per-rover work the Plan reports, for all K rovers;
* ``other``: total - setup - planning (input checks, seeds, result assembly
  outside the timed phases);
* ``per rover``: planning / K;
* for learned planners, ``beyond rollout``: (planning - the compiled rollout
  on the same greedy actions) / K, i.e. what building the results costs.

A* plans one search per rover, so it runs only up to ``--astar-max`` rovers.
The script uses only the public Plan API, so it also runs against an older
checkout (``PYTHONPATH=that/checkout``) for a before/after table from one
machine.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
import torch

import planners
import terrain
from learned.rollout import rollout

LEARNED = ("dbcnn-coord-ctx", "dbcnn")


def scene(kind: str, seed: int) -> tuple[terrain.Terrain, tuple[int, int], np.ndarray]:
    """The map, a goal in its largest region, and the cells rovers may start from."""
    if kind == "grid":
        world = terrain.make("grid-rects-v1", size=64, seed=seed)
    else:
        world = terrain.make("mars-synth-v1", size=128, cell_px=4, seed=seed)
    region = np.argwhere(terrain.largest_region(world.free))
    goal = tuple(int(v) for v in region[len(region) // 2])
    return world, goal, region


def measure(planner: planners.Planner, world: terrain.Terrain, goal: tuple[int, int], starts: np.ndarray, repeats: int) -> dict:
    planner.plan(world, goal, starts[:2])  # warm up: weights loaded, kernels compiled
    rows = []
    plan = None
    for _ in range(repeats):
        plan = None  # free the last plan's arrays before the clock starts, not inside the timed call
        started = time.perf_counter()
        plan = planner.plan(world, goal, starts)
        total = time.perf_counter() - started
        rows.append((total, plan.setup_seconds, plan.planning_seconds))
    total, setup, planning = (statistics.median(column) for column in zip(*rows))
    out = {"total": total, "setup": setup, "planning": planning, "other": total - setup - planning,
           "solved": float(np.mean([status == "solved" for status in plan.statuses]))}  # fmt: skip
    if "learned" in planner.tags:
        actions = planner.setup(world, goal, None, None).actions
        rollout_times = []
        for _ in range(repeats):
            started = time.perf_counter()
            rollout(world.cost, actions, goal, starts)
            rollout_times.append(time.perf_counter() - started)
        out["rollout"] = statistics.median(rollout_times)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rovers", default="1,10,100,1000,10000,100000")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--maps", default="grid,mars")
    parser.add_argument("--astar-max", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    import numba

    numba.set_num_threads(1)
    ks = [int(v) for v in args.rovers.split(",")]
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, torch {torch.__version__}, "
          f"one thread, medians of {args.repeats}")  # fmt: skip
    print("| map | planner | K | total | setup | planning | other | per rover | beyond rollout, per rover | solved |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for kind in args.maps.split(","):
        world, goal, region = scene(kind, args.seed)
        rng = np.random.default_rng(args.seed)
        for name in ("dijkstra", "astar", *LEARNED):
            planner = planners.make(name)
            for k in ks:
                if name == "astar" and k > args.astar_max:
                    continue
                starts = region[rng.integers(0, len(region), size=k)]
                row = measure(planner, world, goal, starts, args.repeats)
                beyond = f"{1e6 * (row['planning'] - row['rollout']) / k:.3f} µs" if "rollout" in row else "—"
                print(f"| {kind} {world.shape[0]}² | `{name}` | {k:,} | {1e3 * row['total']:.3f} ms | {1e3 * row['setup']:.3f} ms | "
                      f"{1e3 * row['planning']:.3f} ms | {1e3 * row['other']:.3f} ms | {1e6 * row['planning'] / k:.3f} µs | "
                      f"{beyond} | {100 * row['solved']:.1f} % |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
