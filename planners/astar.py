"""A*: one forward search per rover, with an admissible, consistent octile heuristic.

The heuristic is the octile distance times the map's smallest cell cost, in
the same integer units as the moves (so it is consistent exactly, not just up
to rounding).  Ties in f = g + h go to the larger g, then to the lower cell
index, which makes the expansion order, and the path, deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from terrain import Cell, Terrain
from terrain.moves import edge_weight, fixed_point_scale, padded_cost, padded_offsets, path_costs

from .base import Planner
from .kernels.drive import HeapSearch
from .kernels.search import EXHAUSTED, OUT_OF_BUDGET, UNREACHED, astar_expand, octile, reset_touched, trace_parents
from .plan import CODE, Budget, RoverBatch, Status


class SearchCells:
    """What a forward search's workspace does between rovers; A* and JPS share it.

    The workspace holds the padded flat map's ``offsets``, the ``goal`` index,
    the move units and the arrays ``g``, ``parent``, ``closed`` and ``touched``.
    """

    def reset(self, start: int) -> None:
        """Undo the previous rover's search on the cells it touched, then seed ``start``."""
        reset_touched(self.g, self.closed, self.touched)
        self.touched[0] = 1
        self.touched[1] = start
        self.g[start] = 0
        self.parent[start] = start

    def index(self, cell: Cell) -> int:
        return (cell[0] + 1) * int(self.offsets[1]) + cell[1] + 1

    def heuristic(self, cell: int) -> int:
        width = int(self.offsets[1])
        return int(octile(cell // width, cell % width, self.goal // width, self.goal % width, self.unit_orth, self.unit_diag))


def search_each(starts: np.ndarray, search: Callable[[Cell, Budget], tuple[int, int, np.ndarray]], budget: Budget,
                cost: np.ndarray) -> RoverBatch:  # fmt: skip
    """One ``search(start, budget) -> (outcome, expansions, path)`` per rover, the paths costed together in one
    compiled pass; A* and JPS share it."""
    k = len(starts)
    codes = np.full(k, CODE[Status.SOLVED])
    expansions = np.zeros(k, dtype=np.int64)
    paths = []
    messages = {}
    for i, (r, c) in enumerate(starts.tolist()):
        outcome, expansions[i], path = search((r, c), budget)
        if outcome == OUT_OF_BUDGET:
            codes[i], messages[i] = CODE[Status.TIMEOUT], "budget ended before the goal"
        elif outcome == EXHAUSTED:
            codes[i], messages[i] = CODE[Status.NO_PATH], "search exhausted: goal unreachable"
        paths.append(path)
    offsets = np.zeros(k + 1, dtype=np.int64)
    np.cumsum([len(path) for path in paths], out=offsets[1:])
    cells = np.concatenate(paths) if paths else np.empty((0, 2), dtype=np.int64)
    costs = path_costs(cost, cells, offsets)
    costs[codes != CODE[Status.SOLVED]] = np.inf
    return RoverBatch.build(starts, codes, costs, offsets, cells, expansions, messages=messages)


@dataclass(eq=False)
class _Workspace(SearchCells):
    """Per-(map, goal) constants and the arrays every rover's search reuses."""

    terrain: Terrain
    padded: np.ndarray
    offsets: np.ndarray
    goal: int
    scale: float
    unit_orth: int
    unit_diag: int
    g: np.ndarray
    parent: np.ndarray
    closed: np.ndarray
    touched: np.ndarray  # [count, cell, cell, ...]: the cells the last search set

    @classmethod
    def allocate(cls, terrain: Terrain, goal: Cell) -> _Workspace:
        padded = padded_cost(terrain.cost)
        scale = fixed_point_scale(terrain.cost)
        cheapest = float(terrain.cost.min())  # obstacles are inf, so this is the cheapest free cell
        width = terrain.shape[1] + 2
        return cls(
            terrain,
            padded,
            padded_offsets(terrain.shape[1]),
            (goal[0] + 1) * width + goal[1] + 1,
            scale,
            int(edge_weight(cheapest, cheapest, 0, scale)),
            int(edge_weight(cheapest, cheapest, 4, scale)),
            np.full(padded.size, UNREACHED, dtype=np.int64),
            np.empty(padded.size, dtype=np.int64),
            np.zeros(padded.size, dtype=np.bool_),
            np.zeros(padded.size + 1, dtype=np.int64),
        )



class AStarPlanner(Planner):
    """Exact: forward A* per rover on the 8-connected move rule."""

    name = "astar"
    tags = frozenset({"optimal"})
    description = "exact A*, octile heuristic scaled by the cheapest cell; one search per rover"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Workspace:
        return _Workspace.allocate(terrain, goal)

    def solve_batch(self, state: _Workspace, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        """One search per rover; the paths are then costed together in one compiled pass."""
        return search_each(starts, partial(self._search, state), budget, state.terrain.cost)

    @staticmethod
    def _search(state: _Workspace, start: Cell, budget: Budget) -> tuple[int, int, np.ndarray]:
        """(outcome, expansions, path) of one rover's search; the path is empty unless the goal was found."""
        start_index = state.index(start)
        state.reset(start_index)
        search = HeapSearch(state.padded.size // 16)
        search.push(start_index, state.heuristic(start_index), 0)
        kernel = partial(
            astar_expand, state.padded, state.offsets, state.scale, state.goal, state.unit_orth, state.unit_diag,
            state.g, state.parent, state.closed, state.touched,
        )  # fmt: skip
        outcome, expansions = search.run(kernel, budget)
        if outcome in (OUT_OF_BUDGET, EXHAUSTED):
            return outcome, expansions, _NO_CELLS
        return outcome, expansions, trace_parents(state.parent, start_index, state.goal, int(state.offsets[1]), 1)


_NO_CELLS = np.empty((0, 2), dtype=np.int64)
