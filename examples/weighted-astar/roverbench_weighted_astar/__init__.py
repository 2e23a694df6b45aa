"""Weighted A*, written the way a third party would add a planner to roverbench.

It uses only the public pieces: the ``Planner`` base class, the ``Budget`` it
is handed, and the move rule in ``terrain.moves``.  Inflating the heuristic by
``weight`` >= 1 trades optimality for speed: the cost found is at most
``weight`` times the optimum, so the planner is *not* tagged ``optimal``.
Plain Python and ``heapq``: clear, not fast.
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np

from planners import Budget, Planner, RoverPlan, Status
from terrain import ACTION_DELTAS, Terrain
from terrain.moves import move_allowed, move_cost, path_cost


class WeightedAStar(Planner):
    """A* with the octile heuristic multiplied by ``weight``."""

    name = "weighted_astar"
    tags = frozenset()
    description = "weighted A* (plugin example): cost <= weight x optimum"

    def __init__(self, *, weight: float = 1.5) -> None:
        if not weight >= 1.0:
            raise ValueError(f"weight must be >= 1; got {weight!r}")
        self.weight = weight

    def solve(self, state, start, budget: Budget, seed) -> RoverPlan:
        terrain: Terrain = state.terrain
        goal = state.goal
        cheapest = float(terrain.cost.min())  # obstacles are inf
        deadline = budget.deadline()

        def heuristic(cell: tuple[int, int]) -> float:
            dr, dc = abs(cell[0] - goal[0]), abs(cell[1] - goal[1])
            return self.weight * cheapest * (abs(dr - dc) + math.sqrt(2.0) * min(dr, dc))

        best = {start: 0.0}
        parent = {start: start}
        frontier = [(heuristic(start), 0.0, start)]
        expansions = 0
        closed = set()
        while frontier:
            if expansions >= budget.max_expansions or time.perf_counter() >= deadline:
                return RoverPlan(start, Status.TIMEOUT, expansions=expansions)
            _, cost, cell = heapq.heappop(frontier)
            if cell in closed:
                continue
            if cell == goal:
                path = [cell]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                cells = np.array(path[::-1], dtype=np.int64)
                return RoverPlan(start, Status.SOLVED, cells, path_cost(terrain.cost, cells), expansions=expansions)
            closed.add(cell)
            expansions += 1
            for action, (dr, dc) in enumerate(ACTION_DELTAS.tolist()):
                if not move_allowed(terrain.cost, cell[0], cell[1], action):
                    continue
                neighbour = (cell[0] + dr, cell[1] + dc)
                candidate = cost + move_cost(terrain.cost, cell, neighbour)
                if candidate < best.get(neighbour, math.inf):
                    best[neighbour] = candidate
                    parent[neighbour] = cell
                    heapq.heappush(frontier, (candidate + heuristic(neighbour), candidate, neighbour))
        return RoverPlan(start, Status.NO_PATH, expansions=expansions, message="search exhausted")
