"""Path quality of the OMPL planners per time budget, against the 8-connected optimum and Theta*.

    python benchmarks/ompl_quality.py --sizes 64,256 --maps 4 --queries 20 --budgets 0.1,0.5,1,2 --markdown
    python benchmarks/ompl_quality.py --sizes 64 --budgets 1 --planners rrtstar rrtstar:k_nearest=true --markdown

Maps are ``grid-random-v1`` with 25 % obstacles, seeds 0 .. maps-1 per size,
with uniform cell costs and (``--costs``) with costs drawn from [1, 5] on the
same obstacles, where the planners minimise the line integral of the cost;
queries are random (start, goal) pairs of free cells in the map's largest
connected region, at least half the map side apart (octile), spread evenly
over the maps and shared by every planner and budget.  Every query is
solvable, so "solved" is the success rate.  Costs are divided by the
8-connected optimum (``planners.dijkstra.cost_to_go``; on a uniform map cost
= length) and by Theta*'s cost on the same query; medians are over the
solved queries.  Each plan gets ``Budget(seconds=b)`` and its own seed; its
wall time (setup + planning, worker start included) is reported too.

Validity checks per second are measured separately on the first uniform map of each
size, called from OMPL's C++ as planners call them (state checks in OMPL's
sampling loop; motion checks inside a 20 000-iteration RRT* solve, with the
time spent in the callback added up; see ``planners.ompl.worker.measure_rates``),
and per table row (state + motion checks per second of the rover's wall time).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csgraph

import planners
import terrain
from planners import Budget
from planners.dijkstra import cost_to_go
from planners.ompl.process import Job, run_jobs
from terrain import Terrain, move_graph
from terrain.geometry import cell_centre

PLANNERS = ["rrtstar", "informed_rrtstar", "bitstar", "prmstar", "fmt", "rrtconnect"]
#: Cell costs of each map kind: the obstacles are the same, only the free cells' costs differ.
COSTS = {"uniform": (1.0, 1.0), "weighted": (1.0, 5.0)}


def queries(map_: Terrain, count: int, rng: np.random.Generator) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Random solvable (start, goal) pairs at least half the map side apart."""
    _, labels = csgraph.connected_components(move_graph(map_.cost), directed=False)
    labels = labels.reshape(map_.shape)
    biggest = np.bincount(labels[map_.free]).argmax()
    cells = np.argwhere(map_.free & (labels == biggest))
    side = min(map_.shape)
    picked = []
    while len(picked) < count:
        a, b = cells[rng.choice(len(cells), size=2, replace=False)]
        dr, dc = abs(int(a[0]) - int(b[0])), abs(int(a[1]) - int(b[1]))
        if max(dr, dc) + (2**0.5 - 1) * min(dr, dc) >= side / 2:
            picked.append(((int(a[0]), int(a[1])), (int(b[0]), int(b[1]))))
    return picked


def build(spec: str, simplify: bool) -> planners.Planner:
    """A planner from a spec such as ``rrtstar`` or ``rrtstar:k_nearest=true:range=2``."""
    name, *settings = spec.split(":")
    params: dict = {"simplify": simplify}
    for setting in settings:
        key, _, value = setting.partition("=")
        try:
            params[key] = json.loads(value)
        except json.JSONDecodeError:
            params[key] = value
    return planners.make(name, **params)


def check_rates(map_: Terrain, start: tuple[int, int], goal: tuple[int, int], iterations: int) -> dict[str, float]:
    """Validity and cost callback speeds through OMPL on this map (see ``planners.ompl.worker.measure_rates``)."""
    rrtstar = planners.make("rrtstar")
    job = Job(
        "rates",
        np.array(map_.cost),
        cell_centre(goal),
        cell_centre(start),
        rrtstar.ompl_class,
        rrtstar.ompl_params(),
        rrtstar.margin,
        iterations=iterations,
        seed=0,
    )
    return run_jobs([job])[0].rates


def run(args: argparse.Namespace) -> dict:
    rng = np.random.default_rng(args.seed)
    budgets = [float(b) for b in args.budgets.split(",")]
    names = args.planners
    records, rates = [], {}
    for size, costs in [(int(s), c) for s in args.sizes.split(",") for c in args.costs.split(",")]:
        maps = [
            terrain.make("grid-random-v1", size=size, density=0.25, cost_range=COSTS[costs], seed=seed)
            for seed in range(args.maps)
        ]
        if costs == "uniform":
            rates[size] = check_rates(maps[0], *queries(maps[0], 1, np.random.default_rng(args.seed))[0], args.rate_iterations)
            print(f"{size}²: " + ", ".join(f"{k} {v:,.3g}" for k, v in rates[size].items()), flush=True)
        per_map = [args.queries // args.maps + (i < args.queries % args.maps) for i in range(args.maps)]
        theta = planners.make("theta_star")
        for map_index, (map_, count) in enumerate(zip(maps, per_map)):
            for start, goal in queries(map_, count, rng):
                optimum = float(cost_to_go(map_, goal).cost[start])
                reference = theta.plan(map_, goal, start)[0]
                query_seed = int(rng.integers(1 << 31))
                for name in names:
                    planner = build(name, args.simplify)
                    for budget in budgets:
                        started = time.perf_counter()
                        plan = planner.plan(map_, goal, start, budget=Budget(seconds=budget), seed=query_seed)
                        wall = time.perf_counter() - started
                        rover = plan[0]
                        records.append(
                            {
                                "size": size,
                                "costs": costs,
                                "map_seed": map_index,
                                "start": start,
                                "goal": goal,
                                "seed": query_seed,
                                "planner": name,
                                "budget_s": budget,
                                "status": rover.status.value,
                                "cost": rover.cost if rover.solved else None,
                                "optimum_8": optimum,
                                "theta_star": reference.cost if reference.solved else None,
                                "iterations": rover.expansions,
                                "checks": rover.samples,
                                "wall_s": wall,
                            }
                        )
            print(f"{size}² {costs} map {map_index}: {count} queries done", flush=True)
    return {"records": records, "rates": rates}


def summary(records: list[dict]) -> list[dict]:
    """One row per (size, costs, planner, budget): success rate and median ratios over solved queries."""
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault((record["size"], record["costs"], record["planner"], record["budget_s"]), []).append(record)
    rows = []
    for (size, costs, name, budget), group in groups.items():
        solved = [r for r in group if r["status"] == "solved"]
        to_optimum = [r["cost"] / r["optimum_8"] for r in solved]
        to_theta = [r["cost"] / r["theta_star"] for r in solved if r["theta_star"]]
        rows.append(
            {
                "size": size,
                "costs": costs,
                "planner": name,
                "budget_s": budget,
                "queries": len(group),
                "solved": len(solved) / len(group),
                "median_vs_8": statistics.median(to_optimum) if solved else float("nan"),
                "worst_vs_8": max(to_optimum) if solved else float("nan"),
                "median_vs_theta": statistics.median(to_theta) if to_theta else float("nan"),
                "median_iterations": statistics.median(r["iterations"] for r in group),
                "median_wall_s": statistics.median(r["wall_s"] for r in group),
                # PRM*'s roadmap checks happen in setup and are not in the rover's counters
                "checks_per_s": float("nan")
                if name == "prmstar"
                else sum(r["checks"] for r in group) / sum(r["wall_s"] for r in group),
            }
        )
    return rows


def theta_rows(records: list[dict]) -> dict[int, float]:
    """Median Theta* length over the 8-connected optimum, per size on the uniform maps (the any-angle reference line)."""
    seen = {(r["size"], r["map_seed"], tuple(r["start"]), tuple(r["goal"])): r for r in records if r["costs"] == "uniform"}
    out: dict[int, list[float]] = {}
    for (size, *_), r in seen.items():
        if r["theta_star"]:
            out.setdefault(size, []).append(r["theta_star"] / r["optimum_8"])
    return {size: statistics.median(v) for size, v in out.items()}


def markdown(rows: list[dict], rates: dict, theta: dict[int, float]) -> str:
    lines = [
        "| map | planner | budget | solved | median cost / 8-conn. opt. | worst | median cost / Theta* | median iterations | median wall | checks / s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['size']}²{'' if row['costs'] == 'uniform' else ' ' + row['costs']} | {row['planner']} | {row['budget_s']:g} s | {row['solved']:.0%} ({row['queries']}) | "
            f"{row['median_vs_8']:.3f} | {row['worst_vs_8']:.3f} | {row['median_vs_theta']:.3f} | "
            f"{row['median_iterations']:,.0f} | {row['median_wall_s']:.2f} s | {_count(row['checks_per_s'])} |"
        )
    lines += [
        "",
        "| map | Theta* / 8-conn. opt. (median) | state checks / s | RRT* iterations / s | motion checks / s | µs per motion check | share of solve time in motion checks | cost evaluations / s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for size, rate in rates.items():
        lines.append(
            f"| {size}² | {theta.get(size, float('nan')):.3f} | {rate['state_checks_per_s']:,.0f} | {rate['iterations_per_s']:,.0f} | "
            f"{rate['motion_checks_per_s']:,.0f} | {rate['motion_check_us']:.2f} | {rate['motion_check_share']:.0%} | "
            f"{rate['cost_evaluations_per_s']:,.0f} |"
        )
    return "\n".join(lines)


def _count(value: float) -> str:
    return "—" if value != value else f"{value:,.0f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256", help="comma-separated map sides")
    parser.add_argument("--maps", type=int, default=4, help="maps per size")
    parser.add_argument("--queries", type=int, default=20, help="queries per size, spread over the maps")
    parser.add_argument("--budgets", default="0.1,0.5,1,2", help="comma-separated time budgets in seconds")
    parser.add_argument("--costs", default="uniform,weighted", help=f"comma-separated map kinds: {', '.join(COSTS)}")
    parser.add_argument(
        "--planners", nargs="+", default=PLANNERS, help="planner specs: a name, or name:param=value[:param=value] (JSON values)"
    )
    parser.add_argument("--simplify", action="store_true", help="run the planners with simplify=True")
    parser.add_argument(
        "--rate-iterations", type=int, default=20_000, help="RRT* iterations (and state checks) of the rate measurement"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the query and planner seeds")
    parser.add_argument("--out", type=Path, help="write the records and the summary as JSON here")
    parser.add_argument("--markdown", action="store_true", help="print the result as Markdown tables at the end")
    args = parser.parse_args()
    result = run(args)
    rows = summary(result["records"])
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "machine": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "args": vars(args) | {"out": str(args.out)},
        }
        args.out.write_text(
            json.dumps({"meta": meta, "rates": result["rates"], "summary": rows, "records": result["records"]}, indent=2)
        )
    for row in rows:
        print(row, flush=True)
    if args.markdown:
        print(markdown(rows, result["rates"], theta_rows(result["records"])))


if __name__ == "__main__":
    main()
