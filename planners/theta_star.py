"""Theta*: any-angle paths on the grid, the reference the sampling planners are compared with.

Theta* searches the 8-connected grid like A*, but a cell may take its
neighbour's parent as its own parent when the straight segment between them
is free, so paths turn only where an obstacle forces them to.  The
line-of-sight test is :func:`terrain.geometry.segment_blocked`: a segment
that touches an obstacle square, even at one corner point, is blocked.

A path is a polyline of cell centres in (x, y) (x = col + 0.5, y = row + 0.5).
Its cost is the line integral of the cell cost along it (see
:mod:`planners.kernels.theta`): the Euclidean length on a uniform map, and
for any path at least its length times the cheapest cell cost.  The
heuristic is the straight-line distance times the cheapest cell cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrain import Cell, Terrain
from terrain.geometry import polyline_cost
from terrain.moves import fixed_point_scale

from .base import Planner
from .kernels.drive import run_budgeted
from .kernels.search import FOUND, OUT_OF_BUDGET, UNREACHED, trace_parents
from .kernels.theta import euclidean_bound, theta_expand
from .plan import Budget, RoverPlan, Status


@dataclass(eq=False)
class _Workspace:
    """Per-(map, goal) constants and the arrays every rover's search reuses."""

    terrain: Terrain
    goal: int
    scale: float
    unit: float  # fixed-point cost of one cell width at the cheapest cell cost
    g: np.ndarray
    f: np.ndarray
    neg_g: np.ndarray
    parent: np.ndarray
    closed: np.ndarray
    heap: np.ndarray
    position: np.ndarray

    @classmethod
    def allocate(cls, terrain: Terrain, goal: Cell) -> _Workspace:
        n = terrain.cost.size
        scale = fixed_point_scale(terrain.cost)
        empty = [np.empty(n, dtype=np.int64) for _ in range(4)]
        return cls(
            terrain,
            goal[0] * terrain.shape[1] + goal[1],
            scale,
            scale * float(terrain.cost.min()),  # obstacles are inf: this is the cheapest free cell
            *empty,
            np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64),
        )

    def reset(self, start: int) -> None:
        self.g.fill(UNREACHED)
        self.f.fill(UNREACHED)
        self.neg_g.fill(0)
        self.closed.fill(False)
        self.position.fill(-1)
        w = self.terrain.shape[1]
        self.g[start] = 0
        self.f[start] = euclidean_bound(start // w, start % w, self.goal // w, self.goal % w, self.unit)
        self.parent[start] = start
        self.heap[0] = start
        self.position[start] = 0


class ThetaStarPlanner(Planner):
    """Any-angle: Theta* with an exact line-of-sight test; one search per rover."""

    name = "theta_star"
    tags = frozenset({"any_angle"})
    description = "Theta*: A* on the grid whose cells inherit a visible grandparent; waypoints in (x, y)"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Workspace:
        return _Workspace.allocate(terrain, goal)

    def solve(self, state: _Workspace, start: Cell, budget: Budget, seed: int | None) -> RoverPlan:
        cost = state.terrain.cost
        w = state.terrain.shape[1]
        start_index = start[0] * w + start[1]
        state.reset(start_index)
        size = 1
        outcome = FOUND

        def step(limit: int) -> tuple[bool, int]:
            nonlocal size, outcome
            outcome, size, used = theta_expand(
                cost, state.scale, state.goal, state.unit, state.g, state.f, state.neg_g, state.parent,
                state.closed, state.heap, state.position, size, limit,
            )  # fmt: skip
            return outcome != OUT_OF_BUDGET, used

        finished, expansions = run_budgeted(step, budget)
        if not finished:
            return RoverPlan(start, Status.TIMEOUT, expansions=expansions, message="budget ended before the goal")
        if outcome != FOUND:
            return RoverPlan(start, Status.NO_PATH, expansions=expansions, message="search exhausted: goal unreachable")
        cells = trace_parents(state.parent, start_index, state.goal, w, 0)
        points = np.ascontiguousarray(cells[:, ::-1] + 0.5)  # (row, col) -> cell centres (x, y)
        return RoverPlan(start, Status.SOLVED, points, polyline_cost(cost, points), expansions=expansions)
