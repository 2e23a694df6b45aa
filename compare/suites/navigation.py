"""A rover that discovers its map while it drives: sense, report, replan, move one cell.

The rover knows only what it has sensed: every cell within ``radius`` cells
(Euclidean, centre to centre) of a cell it has stood on.  Every other cell
is assumed free at ``unknown_cost`` (the free-space assumption).  At each cell
the rover senses; when what it sees differs from what it assumed, it replans
on its updated belief; then it takes the next step of its plan.  It stops at
the goal, when its belief proves the goal unreachable (NO_PATH: unknown cells
are assumed free, so this is proof on the true map too), or after
``max_steps`` moves.

Two ways to replan run on the same scenario: ``"dstar_lite"`` repairs one
D* Lite session; ``"astar"`` runs our compiled A* from scratch on the whole
belief each time.  Both are exact on the belief, so the difference is the
planning work, not the plan quality.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planners.astar import AStarPlanner
from planners.dstar_lite import DStarLite
from planners.plan import RoverPlan, Status
from terrain import Cell, Terrain, TerrainError, as_cell
from terrain.moves import path_cost

REPLANNERS = ("dstar_lite", "astar")


@dataclass(frozen=True, eq=False)
class NavigationResult:
    """What one drive did: where the rover went and what planning cost.

    ``path`` holds the cells travelled, start first; ``cost`` is its cost on
    the true map.  ``search_expansions`` and ``search_seconds`` have one
    entry per search, the first (full) one included; ``replans`` counts the
    searches after the first.
    """

    replanner: str
    status: Status
    path: np.ndarray
    cost: float
    search_expansions: tuple[int, ...]
    search_seconds: tuple[float, ...]

    @property
    def replans(self) -> int:
        return len(self.search_expansions) - 1

    @property
    def expansions(self) -> int:
        return sum(self.search_expansions)

    @property
    def planning_seconds(self) -> float:
        return sum(self.search_seconds)


class _Sensor:
    """Reveals the true cost of every cell within a radius of the rover."""

    def __init__(self, truth: np.ndarray, radius: float) -> None:
        reach = int(math.floor(radius))
        dr, dc = np.mgrid[-reach : reach + 1, -reach : reach + 1]
        inside = dr**2 + dc**2 <= radius**2
        self._truth = truth
        self._dr = dr[inside]
        self._dc = dc[inside]

    def sense(self, belief: np.ndarray, cell: Cell) -> tuple[np.ndarray, np.ndarray]:
        """Correct ``belief`` around ``cell``; returns the cells that changed and their true costs."""
        h, w = belief.shape
        rows = self._dr + cell[0]
        cols = self._dc + cell[1]
        keep = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        rows, cols = rows[keep], cols[keep]
        truth = self._truth[rows, cols]
        changed = belief[rows, cols] != truth
        cells = np.stack([rows[changed], cols[changed]], axis=1)
        belief[rows[changed], cols[changed]] = truth[changed]
        return cells, truth[changed]


class _Repairing:
    """One D* Lite session for the whole drive."""

    def __init__(self, belief: np.ndarray, goal: Cell, max_cost: float) -> None:
        self._belief = belief
        self._goal = goal
        self._max_cost = max_cost
        self._session: DStarLite | None = None

    def replan(self, position: Cell, cells: np.ndarray, costs: np.ndarray) -> tuple[RoverPlan, float]:
        if self._session is None:
            known = Terrain(self._belief)
            started = time.perf_counter()
            self._session = DStarLite(known, self._goal, position, max_cost=self._max_cost)
        else:
            started = time.perf_counter()
            self._session.move_to(position)
            self._session.update(cells, costs)
        plan = self._session.plan()
        return plan, time.perf_counter() - started


class _FromScratch:
    """A fresh A* on the whole belief at every replan (building the Terrain is not timed)."""

    def __init__(self, belief: np.ndarray, goal: Cell) -> None:
        self._belief = belief
        self._goal = goal
        self._planner = AStarPlanner()

    def replan(self, position: Cell, cells: np.ndarray, costs: np.ndarray) -> tuple[RoverPlan, float]:
        known = Terrain(self._belief)
        started = time.perf_counter()
        plan = self._planner.plan(known, self._goal, position)[0]
        return plan, time.perf_counter() - started


def navigate(
    terrain: Terrain,
    start: Cell,
    goal: Cell,
    *,
    radius: float = 5.0,
    unknown_cost: float = 1.0,
    replanner: str = "dstar_lite",
    max_steps: int | None = None,
) -> NavigationResult:
    """Drive from ``start`` to ``goal`` on the true map ``terrain``, seeing it only within ``radius``.

    ``radius`` is at least 1.5 cells, so the cells of the next move (and the
    two beside a diagonal one) are always sensed before the rover takes it:
    every travelled step is legal on the true map.  ``max_steps`` defaults to
    10 moves per map cell.
    """
    if not isinstance(terrain, Terrain):
        raise TypeError(f"terrain must be a terrain.Terrain; got {type(terrain).__name__}")
    start, goal = as_cell(start, "start"), as_cell(goal, "goal")
    for what, cell in (("start", start), ("goal", goal)):
        if not terrain.is_free(cell):
            where = "on an obstacle" if terrain.contains(cell) else "outside the map"
            raise TerrainError(f"{what} {cell} is {where}")
    if not (math.isfinite(radius) and radius >= 1.5):
        raise ValueError(f"radius must be a finite number >= 1.5 cells (the next move must be sensed); got {radius!r}")
    if not (math.isfinite(unknown_cost) and unknown_cost >= 1.0):
        raise ValueError(f"unknown_cost must be a finite cost >= 1; got {unknown_cost!r}")
    if replanner not in REPLANNERS:
        raise ValueError(f"replanner must be one of {', '.join(REPLANNERS)}; got {replanner!r}")
    max_steps = 10 * terrain.cost.size if max_steps is None else max_steps
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer; got {max_steps!r}")

    belief = np.full(terrain.shape, float(unknown_cost))
    sensor = _Sensor(terrain.cost, radius)
    max_cost = max(float(unknown_cost), float(terrain.cost[terrain.free].max()))
    planner = _Repairing(belief, goal, max_cost) if replanner == "dstar_lite" else _FromScratch(belief, goal)
    position = start
    travelled = [start]
    plan, seconds = planner.replan(position, *sensor.sense(belief, position))
    expansions, timings = [plan.expansions], [seconds]
    step = 0
    while position != goal and plan.solved and len(travelled) <= max_steps:
        step += 1
        position = (int(plan.path[step, 0]), int(plan.path[step, 1]))
        travelled.append(position)
        cells, costs = sensor.sense(belief, position)
        if len(cells):
            plan, seconds = planner.replan(position, cells, costs)
            expansions.append(plan.expansions)
            timings.append(seconds)
            step = 0
    if position == goal:
        status = Status.SOLVED
    elif not plan.solved:
        status = plan.status
    else:
        status = Status.STEP_LIMIT
    path = np.array(travelled, dtype=np.int64)
    return NavigationResult(replanner, status, path, path_cost(terrain.cost, path), tuple(expansions), tuple(timings))
