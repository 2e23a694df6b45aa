"""D* Lite repairs against our compiled A* from scratch, and the discovery drive on a large map.

    python benchmarks/incremental.py --size 256 --maps 5 --repeats 60 --nav-size 1024 --seed 0

Part 1 (repairs): on ``grid-random-v1`` maps with 25 % obstacles the rover
starts at the free cell of the largest region nearest the NW corner, the goal
is the one nearest the SE corner.  ``--repeats`` times per map the rover
drives 1-3 cells along its current plan, then ``--edits`` random cells within
``--radius`` cells of it flip (free <-> obstacle; the rover's own cell and the
goal never do).  D* Lite repairs its session (``update`` + ``plan``, timed
together); A* plans from scratch on the same edited map (``plan``: setup and
search, timed; building the Terrain is not).  Both costs are checked equal.

Part 2 (navigation): the same kind of map at ``--nav-size``; the rover senses
within ``--sense`` cells, assumes unknown cells free and replans whenever it
sees a change (:func:`compare.suites.navigation.navigate`), once with D* Lite and
once with A* from scratch.

Times are wall clock; the tables give medians over all repairs and ratios of
the medians (A* over D* Lite).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np
from scipy.sparse import csgraph

import planners
import terrain
from compare.suites.navigation import navigate
from planners.dstar_lite import DStarLite
from terrain import Terrain, move_graph


def corner_query(map_: Terrain) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start, goal): the free cells of the largest region nearest the NW and the SE corner."""
    _, labels = csgraph.connected_components(move_graph(map_.cost), directed=False)
    labels = labels.reshape(map_.shape)
    cells = np.argwhere(map_.free & (labels == np.bincount(labels[map_.free]).argmax()))
    h, w = map_.shape
    start = cells[np.argmin(cells.sum(axis=1))]
    goal = cells[np.argmin((h - 1 - cells[:, 0]) + (w - 1 - cells[:, 1]))]
    return (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))


def edit_near(
    rng: np.random.Generator, cost: np.ndarray, centre, radius: float, count: int, keep
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` distinct cells within ``radius`` of ``centre`` (never those in ``keep``), flipped."""
    h, w = cost.shape
    reach = int(radius)
    dr, dc = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    inside = dr**2 + dc**2 <= radius**2
    rows, cols = dr[inside] + centre[0], dc[inside] + centre[1]
    ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    cells = np.stack([rows[ok], cols[ok]], axis=1)
    cells = cells[[tuple(cell) not in keep for cell in cells.tolist()]]
    picked = cells[rng.choice(len(cells), size=min(count, len(cells)), replace=False)]
    flipped = np.where(np.isfinite(cost[picked[:, 0], picked[:, 1]]), np.inf, 1.0)
    return picked, flipped


def repairs(size: int, maps: int, repeats: int, edits: int, radius: float, seed: int) -> dict[str, list[float]]:
    samples: dict[str, list[float]] = {
        "dstar_expansions": [],
        "dstar_seconds": [],
        "astar_expansions": [],
        "astar_seconds": [],
        "no_path": [],
    }
    astar = planners.make("astar")
    for m in range(maps):
        map_ = terrain.make("grid-random-v1", size=size, density=0.25, seed=seed + m)
        start, goal = corner_query(map_)
        rng = np.random.default_rng([seed, m])
        session = DStarLite(map_, goal, start)
        plan = session.plan()
        for _ in range(repeats):
            if plan.solved and len(plan.path) > 1:
                session.move_to(tuple(int(v) for v in plan.path[min(int(rng.integers(1, 4)), len(plan.path) - 1)]))
            rover = session.start
            if rover == goal:
                break
            cells, costs = edit_near(rng, session.cost, rover, radius, edits, {rover, goal})
            started = time.perf_counter()
            session.update(cells, costs)
            plan = session.plan()
            dstar_seconds = time.perf_counter() - started
            edited = Terrain(session.cost)
            started = time.perf_counter()
            fresh = astar.plan(edited, goal, rover)[0]
            astar_seconds = time.perf_counter() - started
            if fresh.status != plan.status or (plan.solved and not math.isclose(fresh.cost, plan.cost, rel_tol=1e-9)):
                raise AssertionError(f"map {m}: D* Lite {plan.status}/{plan.cost} but A* {fresh.status}/{fresh.cost}")
            samples["dstar_expansions"].append(plan.expansions)
            samples["dstar_seconds"].append(dstar_seconds)
            samples["astar_expansions"].append(fresh.expansions)
            samples["astar_seconds"].append(astar_seconds)
            samples["no_path"].append(float(not plan.solved))
    return samples


def warm_up() -> None:
    """Load every compiled kernel once so that no timing includes numba's cache load."""
    map_ = terrain.make("grid-random-v1", size=12, density=0.2, seed=0)
    start, goal = corner_query(map_)
    session = DStarLite(map_, goal, start)
    session.plan()
    session.update([start], [2.0])
    session.plan()
    planners.make("astar").plan(map_, goal, start)
    navigate(map_, start, goal, radius=2.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="side of the repair maps")
    parser.add_argument("--maps", type=int, default=5, help="repair maps")
    parser.add_argument("--repeats", type=int, default=60, help="repairs per map")
    parser.add_argument("--edits", type=int, default=10, help="cells flipped per repair")
    parser.add_argument("--radius", type=float, default=10.0, help="edits fall within this many cells of the rover")
    parser.add_argument("--nav-size", type=int, default=1024, help="side of the navigation map (0: skip)")
    parser.add_argument("--sense", type=float, default=10.0, help="sensor radius of the navigating rover, in cells")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first map and of the edits")
    args = parser.parse_args()
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(
        f"# {platform.machine()}, {os.cpu_count()} cores, load average {load}, python {platform.python_version()}, {vars(args)}"
    )
    warm_up()

    samples = repairs(args.size, args.maps, args.repeats, args.edits, args.radius, args.seed)
    n = len(samples["dstar_seconds"])
    medians = {key: statistics.median(values) for key, values in samples.items()}
    print(f"\n## repairs: {args.size}x{args.size}, 25% obstacles, {args.edits} flips within {args.radius:g} cells, {n} repairs")
    print(f"{'':<22}{'D* Lite repair':>16}{'A* from scratch':>18}{'ratio':>9}")
    ratio_x = medians["astar_expansions"] / max(medians["dstar_expansions"], 1)
    ratio_t = medians["astar_seconds"] / medians["dstar_seconds"]
    print(f"{'median expansions':<22}{medians['dstar_expansions']:>16.0f}{medians['astar_expansions']:>18.0f}{ratio_x:>8.1f}x")
    print(
        f"{'median time (ms)':<22}{medians['dstar_seconds'] * 1e3:>16.3f}{medians['astar_seconds'] * 1e3:>18.3f}{ratio_t:>8.1f}x"
    )
    print(f"repairs that ended in NO_PATH: {int(sum(samples['no_path']))} of {n}")

    if args.nav_size:
        map_ = terrain.make("grid-random-v1", size=args.nav_size, density=0.25, seed=args.seed)
        start, goal = corner_query(map_)
        print(f"\n## navigation: {args.nav_size}x{args.nav_size}, 25% obstacles, sensor radius {args.sense:g}, {start} -> {goal}")
        print(
            f"{'replanner':<12}{'status':>9}{'steps':>7}{'cost':>10}{'replans':>9}{'expansions':>12}{'median/replan':>15}{'planning s':>12}{'drive s':>9}"
        )
        for replanner in ("dstar_lite", "astar"):
            started = time.perf_counter()
            result = navigate(map_, start, goal, radius=args.sense, replanner=replanner)
            wall = time.perf_counter() - started
            per = statistics.median(result.search_expansions[1:]) if result.replans else 0
            print(
                f"{replanner:<12}{result.status.value:>9}{len(result.path) - 1:>7}{result.cost:>10.1f}{result.replans:>9}"
                f"{result.expansions:>12}{per:>15.0f}{result.planning_seconds:>12.2f}{wall:>9.2f}"
            )


if __name__ == "__main__":
    main()
