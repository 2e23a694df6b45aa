"""Dijkstra: one backward search from the goal serves every rover.

The search gives the exact cost-to-go of every cell and, from it, every
optimal action of every cell (all ties kept, as an 8-bit mask).  The learned
planners' expert labels come from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrain import Cell, Terrain
from terrain.moves import fixed_point_scale, path_cost

from .base import BudgetExhausted, Planner
from .kernels import run_budgeted
from .kernels.search import UNREACHED, dijkstra_expand, follow_actions, optimal_action_masks
from .plan import Budget, RoverPlan, Status


@dataclass(frozen=True, eq=False)
class CostToGo:
    """The exact solution of one goal on one map.

    ``integer`` holds the fixed-point costs the search compared
    (``UNREACHED`` where no path exists); ``cost`` is ``integer / scale``
    (inf where unreachable). ``action_mask`` bit a is set where action a is
    optimal; the goal and unreachable cells have no bit set.
    """

    goal: Cell
    integer: np.ndarray
    scale: float
    action_mask: np.ndarray
    expansions: int

    @property
    def cost(self) -> np.ndarray:
        out = self.integer.astype(np.float64) / self.scale
        out[self.integer == UNREACHED] = np.inf
        return out

    @property
    def reachable(self) -> np.ndarray:
        return self.integer != UNREACHED

    @property
    def canonical_action(self) -> np.ndarray:
        """The lowest-index optimal action per cell (paper-style label), -1 if none."""
        mask = self.action_mask.astype(np.int64)
        lowest = mask & -mask
        action = np.log2(np.maximum(lowest, 1)).astype(np.int8)
        return np.where(mask == 0, np.int8(-1), action)

    def path_from(self, start: Cell) -> np.ndarray | None:
        """An optimal cell path from ``start`` to the goal, or None if unreachable."""
        if not self.reachable[start]:
            return None
        return follow_actions(self.action_mask, start[0], start[1])


def cost_to_go(terrain: Terrain, goal: Cell, budget: Budget | None = None) -> CostToGo:
    """Run the backward search from ``goal`` over the whole map.

    Raises BudgetExhausted if ``budget`` ends before every reachable cell is settled.
    """
    cost = terrain.cost
    h, w = cost.shape
    n = h * w
    scale = fixed_point_scale(cost)
    dist = np.full(n, UNREACHED, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    tie = np.zeros(n, dtype=np.int64)
    heap = np.empty(n, dtype=np.int64)
    position = np.full(n, -1, dtype=np.int64)
    goal_index = goal[0] * w + goal[1]
    dist[goal_index] = 0
    heap[0] = goal_index
    position[goal_index] = 0
    size = 1

    def step(limit: int) -> tuple[bool, int]:
        nonlocal size
        size, used = dijkstra_expand(cost, scale, dist, closed, tie, heap, position, size, limit)
        return size == 0, used

    finished, expansions = run_budgeted(step, budget or Budget())
    if not finished:
        raise BudgetExhausted(f"Dijkstra settled {expansions} cells before the budget ended")
    integer = dist.reshape(h, w)
    return CostToGo(goal, integer, scale, optimal_action_masks(cost, scale, dist), expansions)


class DijkstraPlanner(Planner):
    """Exact: a backward search from the goal, then each rover follows optimal actions."""

    name = "dijkstra"
    tags = frozenset({"optimal"})
    description = "exact backward Dijkstra from the goal; all rovers share one search"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Field:
        return _Field(terrain, cost_to_go(terrain, goal, budget))

    def solve(self, state: _Field, start: Cell, budget: Budget, seed: int | None) -> RoverPlan:
        path = state.field.path_from(start)
        if path is None:
            return RoverPlan(start, Status.NO_PATH, message="the goal is not reachable from this start")
        return RoverPlan(start, Status.SOLVED, path, path_cost(state.terrain.cost, path))


@dataclass(frozen=True, eq=False)
class _Field:
    terrain: Terrain
    field: CostToGo

    @property
    def expansions(self) -> int:
        return self.field.expansions
