"""Our compiled A* and Dijkstra against peer libraries, on the same maps and queries.

    python benchmarks/classical.py --sizes 64,256,1024 --maps 3 --repeats 5

Maps are ``grid-random-v1`` with 25 % obstacles; the query joins the free
cells of the largest region nearest two opposite corners.  Times are wall
clock, medians over maps x repeats; graph construction for scipy and networkx
is not counted.  Peers that solve a different problem are marked:

* pyastar2d: a diagonal step costs the same as a straight one, corners may be cut;
* scikit-image MCP_Geometric: corners may be cut;
* scipy, networkx: run on our move graph (the same problem);
* pathfinding: the same problem on uniform maps (``only_when_no_obstacle``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import networkx as nx
import numpy as np
import pyastar2d
from pathfinding.core.diagonal_movement import DiagonalMovement
from pathfinding.core.grid import Grid
from pathfinding.finder.a_star import AStarFinder
from scipy.sparse import csgraph
from skimage.graph import MCP_Geometric

import planners
import terrain
from planners.dijkstra import cost_to_go
from terrain import Terrain, move_graph

SAME = "same problem"


def corner_query(map_: Terrain) -> tuple[tuple[int, int], tuple[int, int]]:
    """Free cells of the largest connected region nearest the NW and SE corners."""
    _, labels = csgraph.connected_components(move_graph(map_.cost), directed=False)
    labels = labels.reshape(map_.shape)
    biggest = np.bincount(labels[map_.free]).argmax()
    cells = np.argwhere(map_.free & (labels == biggest))
    h, w = map_.shape
    start = cells[np.argmin(cells.sum(axis=1))]
    goal = cells[np.argmin((h - 1 - cells[:, 0]) + (w - 1 - cells[:, 1]))]
    return (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))


def timed(function: Callable[[], object], repeats: int) -> tuple[list[float], object]:
    times, result = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return times, result


def single_query_tools(map_: Terrain, start, goal, slow: bool):
    """(tool, note, setup, query) tuples; setup is not timed, query returns a cost."""
    astar = planners.make("astar")
    yield "roverbench astar", SAME, lambda: None, lambda _: astar.plan(map_, goal, start)[0].cost
    weights = np.where(map_.free, 1.0, np.inf).astype(np.float32)
    yield (
        "pyastar2d",
        "diagonal costs 1, cuts corners",
        lambda: None,
        lambda _: len(pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)) - 1,
    )
    if not slow:
        return
    h, w = map_.shape

    def octile(u, v):
        dr, dc = abs(u // w - v // w), abs(u % w - v % w)
        return abs(dr - dc) + math.sqrt(2) * min(dr, dc)

    yield (
        "networkx astar",
        SAME,
        lambda: nx.from_scipy_sparse_array(move_graph(map_.cost), create_using=nx.DiGraph),
        lambda graph: nx.astar_path_length(graph, start[0] * w + start[1], goal[0] * w + goal[1], heuristic=octile),
    )
    matrix = map_.free.astype(np.int64)
    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)

    def pathfinding_query(grid):
        grid.cleanup()
        path, _ = finder.find_path(grid.node(start[1], start[0]), grid.node(goal[1], goal[0]), grid)
        return terrain.path_cost(map_.cost, np.array([(node.y, node.x) for node in path]))

    yield "pathfinding astar", SAME + " (uniform maps)", lambda: Grid(matrix=matrix), pathfinding_query


def all_cells_tools(map_: Terrain, goal):
    h, w = map_.shape
    yield "roverbench dijkstra (field + action masks)", SAME, lambda: None, lambda _: cost_to_go(map_, goal).action_mask
    yield (
        "scipy csgraph.dijkstra",
        SAME,
        lambda: move_graph(map_.cost),
        lambda graph: csgraph.dijkstra(graph, indices=goal[0] * w + goal[1]),
    )
    yield (
        "skimage MCP_Geometric",
        "cuts corners",
        lambda: MCP_Geometric(np.where(map_.free, 1.0, np.inf), fully_connected=True),
        lambda mcp: mcp.find_costs([goal]),
    )


def run(sizes: list[int], maps: int, repeats: int, slow_repeats: int, slow_max: int) -> list[dict]:
    rows = []
    warm = terrain.make("grid-random-v1", size=16, seed=0)
    planners.make("astar").plan(warm, (0, 0), (0, 0))  # load the compiled kernels
    cost_to_go(warm, (0, 0))
    for size in sizes:
        samples: dict[tuple[str, str, str], list[float]] = {}
        for seed in range(maps):
            map_ = terrain.make("grid-random-v1", size=size, density=0.25, seed=seed)
            start, goal = corner_query(map_)
            jobs = [("single query", t) for t in single_query_tools(map_, start, goal, slow=size <= slow_max)]
            jobs += [("all cells from the goal", t) for t in all_cells_tools(map_, goal)]
            for task, (tool, note, setup, query) in jobs:
                prepared = setup()
                slow_tool = tool.startswith(("networkx", "pathfinding"))
                times, _ = timed(lambda q=query, p=prepared: q(p), slow_repeats if slow_tool else repeats)
                samples.setdefault((task, tool, note), []).extend(times)
                del prepared
        ours = {task: statistics.median(t) for (task, tool, _), t in samples.items() if tool.startswith("roverbench")}
        for (task, tool, note), times in samples.items():
            median = statistics.median(times)
            rows.append(
                {"size": size, "task": task, "tool": tool, "note": note, "median_s": median, "runs": len(times), "ours_over_peer": ours[task] / median}
            )
            print(f"{size:>5}  {task:<24} {tool:<44} {median * 1e3:>10.2f} ms  ours/peer {ours[task] / median:8.3f}  ({note}; n={len(times)})", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256,1024", help="comma-separated map sides")
    parser.add_argument("--maps", type=int, default=3, help="maps per size")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per map for fast tools")
    parser.add_argument("--slow-repeats", type=int, default=1, help="timed runs per map for networkx and pathfinding")
    parser.add_argument("--slow-max", type=int, default=1024, help="largest map side on which the slow peers run")
    parser.add_argument("--out", type=Path, help="write the rows as JSON here")
    parser.add_argument("--markdown", action="store_true", help="print the result as a Markdown table at the end")
    args = parser.parse_args()
    rows = run([int(s) for s in args.sizes.split(",")], args.maps, args.repeats, args.slow_repeats, args.slow_max)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(), "args": vars(args) | {"out": str(args.out)}}
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    if args.markdown:
        print(markdown_table(rows))


def markdown_table(rows: list[dict]) -> str:
    """The rows as the table docs/performance.md shows."""
    lines = ["| map | task | tool | median | ours / peer | runs | problem |", "|---|---|---|---:|---:|---:|---|"]
    for row in rows:
        lines.append(
            f"| {row['size']}² | {row['task']} | {row['tool']} | {row['median_s'] * 1e3:.2f} ms | "
            f"{row['ours_over_peer']:.3f} | {row['runs']} | {row['note']} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
