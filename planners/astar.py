"""A*: one forward search per rover, with an admissible, consistent octile heuristic.

The heuristic is the octile distance times the map's smallest cell cost, in
the same integer units as the moves (so it is consistent exactly, not just up
to rounding).  Ties in f = g + h go to the larger g, then to the lower cell
index, which makes the expansion order, and the path, deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrain import Cell, Terrain
from terrain.moves import edge_weight, fixed_point_scale, path_cost

from .base import Planner
from .kernels import run_budgeted
from .kernels.search import FOUND, OUT_OF_BUDGET, UNREACHED, astar_expand, octile, trace_parents
from .plan import Budget, RoverPlan, Status


@dataclass(eq=False)
class _Workspace:
    """Per-(map, goal) constants and arrays reused by every rover's search."""

    terrain: Terrain
    goal: int
    scale: float
    unit_orth: int
    unit_diag: int
    g: np.ndarray
    f: np.ndarray
    neg_g: np.ndarray
    parent: np.ndarray
    closed: np.ndarray
    heap: np.ndarray
    position: np.ndarray

    @classmethod
    def allocate(cls, terrain: Terrain, goal: Cell) -> _Workspace:
        cost = terrain.cost
        n = cost.size
        scale = fixed_point_scale(cost)
        cheapest = float(cost[np.isfinite(cost)].min())
        return cls(
            terrain,
            goal[0] * cost.shape[1] + goal[1],
            scale,
            int(edge_weight(cheapest, cheapest, 0, scale)),
            int(edge_weight(cheapest, cheapest, 4, scale)),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64),
        )

    def reset(self, start: int) -> None:
        self.g.fill(UNREACHED)
        self.neg_g.fill(0)
        self.f.fill(UNREACHED)
        self.closed.fill(False)
        self.position.fill(-1)
        w = self.terrain.shape[1]
        goal_r, goal_c = divmod(self.goal, w)
        start_r, start_c = divmod(start, w)
        self.g[start] = 0
        self.f[start] = octile(start_r, start_c, goal_r, goal_c, self.unit_orth, self.unit_diag)
        self.parent[start] = start
        self.heap[0] = start
        self.position[start] = 0


class AStarPlanner(Planner):
    """Exact: forward A* per rover on the 8-connected move rule."""

    name = "astar"
    tags = frozenset({"optimal"})
    description = "exact A*, octile heuristic scaled by the cheapest cell; one search per rover"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Workspace:
        return _Workspace.allocate(terrain, goal)

    def solve(self, state: _Workspace, start: Cell, budget: Budget, seed: int | None) -> RoverPlan:
        w = state.terrain.shape[1]
        start_index = start[0] * w + start[1]
        state.reset(start_index)
        size = 1
        outcome = FOUND

        def step(limit: int) -> tuple[bool, int]:
            nonlocal size, outcome
            outcome, size, used = astar_expand(
                state.terrain.cost, state.scale, state.goal, state.unit_orth, state.unit_diag,
                state.g, state.f, state.neg_g, state.parent, state.closed, state.heap, state.position,
                size, limit,
            )  # fmt: skip
            return outcome != OUT_OF_BUDGET, used

        finished, expansions = run_budgeted(step, budget)
        if not finished:
            return RoverPlan(start, Status.TIMEOUT, expansions=expansions, message="budget ended before the goal")
        if outcome != FOUND:
            return RoverPlan(start, Status.NO_PATH, expansions=expansions, message="search exhausted: goal unreachable")
        path = trace_parents(state.parent, start_index, state.goal, w)
        return RoverPlan(start, Status.SOLVED, path, path_cost(state.terrain.cost, path), expansions=expansions)
