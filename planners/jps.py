"""Jump-point search: exact A* on uniform-cost maps, expanding only jump points.

The search is :mod:`planners.kernels.jps` (Harabor & Grastien's JPS for the
no-corner-cutting rule, with straight jumps looked up in a per-map table and
diagonal cells kept off the queue); the octile heuristic, the integer costs and the
tie-breaking are A*'s (:mod:`planners.astar`), so the cost is the same
optimum.  Pruning symmetric paths is only sound when every free cell costs
the same, so on any other map ``setup`` raises ValueError (in the harness: a
task error with that message) rather than return a worse path.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from weakref import WeakKeyDictionary, ref

import numpy as np

from terrain import Cell, Terrain
from terrain.moves import edge_weight, fixed_point_scale, padded_offsets, uniform_cost

from .astar import SearchCells, search_each
from .base import Planner
from .kernels.drive import HeapSearch
from .kernels.jps import START, jps_expand, jump_path, max_pushes, straight_jumps
from .kernels.search import EXHAUSTED, OUT_OF_BUDGET, UNREACHED
from .plan import Budget, RoverBatch


@dataclass(eq=False)
class _Workspace(SearchCells):
    """Per-map constants and the arrays every search on the map reuses (the goal is set per call).

    It holds the map only weakly (``owner``), so that :data:`_SPARE` does not
    keep maps alive.
    """

    owner: ref[Terrain]
    cost: np.ndarray
    free: np.ndarray  # padded flat map, 1 = free
    jumps: np.ndarray  # (cells, 4): straight jump distances, kernels.jps.straight_jumps
    room: int  # kernels.jps.max_pushes of the map
    offsets: np.ndarray
    goal: int
    unit_orth: int
    unit_diag: int
    g: np.ndarray
    parent: np.ndarray
    arrived: np.ndarray
    closed: np.ndarray
    touched: np.ndarray  # [count, cell, cell, ...]: the jump points the last search set
    pending: np.ndarray  # the search's stack of jump points at the least f (kernels.jps.jps_expand)

    @classmethod
    def allocate(cls, terrain: Terrain) -> _Workspace:
        common = uniform_cost(terrain.cost)
        if common == 0.0:
            free_costs = terrain.cost[terrain.free]
            raise ValueError(
                f"jps needs a uniform-cost map (every free cell the same cost); this map's free cells cost "
                f"{free_costs.min():g} to {free_costs.max():g}: use astar or dijkstra on weighted maps"
            )
        h, w = terrain.shape
        free = np.zeros((h + 2, w + 2), dtype=np.uint8)
        free[1:-1, 1:-1] = terrain.free
        scale = fixed_point_scale(terrain.cost)
        size = free.size
        offsets = padded_offsets(w)
        # int16 holds every distance on maps below 32 767 cells a side, at half int32's cache footprint.
        jumps = np.empty((size, 4), dtype=np.int16 if max(h, w) + 2 < np.iinfo(np.int16).max else np.int32)
        straight_jumps(free.ravel(), offsets, jumps)
        return cls(
            ref(terrain),
            terrain.cost,
            free.ravel(),
            jumps,
            max_pushes((h, w)),
            offsets,
            -1,  # the goal: set per call by setup
            int(edge_weight(common, common, 0, scale)),
            int(edge_weight(common, common, 4, scale)),
            # Every array is written here (np.full), so that its memory pages are mapped now, once per map,
            # and not one page fault at a time inside the first queries' searches.
            np.full(size, UNREACHED, dtype=np.int64),
            np.full(size, -1, dtype=np.int32),  # parent: int32 keeps the working set small (cells < 2**31)
            np.full(size, START, dtype=np.int8),
            np.full(size, False),
            np.full(size + 1, 0, dtype=np.int32),
            np.full(size, -1, dtype=np.int32),
        )

    def reset(self, start: int) -> None:
        super().reset(start)
        self.arrived[start] = START


class JumpPointPlanner(Planner):
    """Exact on uniform-cost maps: A* over jump points, one search per rover; refuses weighted maps."""

    name = "jps"
    tags = frozenset({"optimal", "uniform_costs"})
    description = "exact jump-point search (no corner cutting), uniform-cost maps only; one search per rover"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Workspace:
        """The map's workspace, taken from :data:`_SPARE` when the last call left one; raises ValueError on a
        map whose free cells do not all cost the same."""
        state = _SPARE.pop(terrain, None) or _Workspace.allocate(terrain)
        state.goal = state.index(goal)
        return state

    def solve_batch(self, state: _Workspace, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        """One search per rover, the full cell paths costed together; the workspace is then left for the map's next call."""
        batch = search_each(starts, partial(self._search, state), budget, state.cost)
        owner = state.owner()
        if owner is not None:
            _SPARE[owner] = state
        return batch

    @staticmethod
    def _search(state: _Workspace, start: Cell, budget: Budget) -> tuple[int, int, np.ndarray]:
        """(outcome, expansions, path) of one rover's search; the path is empty unless the goal was found."""
        start_index = state.index(start)
        state.reset(start_index)
        search = HeapSearch(2 * state.room)
        search.push(start_index, state.heuristic(start_index), 0)
        kernel = partial(
            jps_expand, state.free, state.jumps, state.offsets, state.goal, state.unit_orth, state.unit_diag,
            state.g, state.parent, state.arrived, state.closed, state.touched, state.pending, state.room,
        )  # fmt: skip
        outcome, expansions = search.run(kernel, budget)
        if outcome in (OUT_OF_BUDGET, EXHAUSTED):
            return outcome, expansions, _NO_CELLS
        return outcome, expansions, jump_path(state.parent, start_index, state.goal, int(state.offsets[1]))


_NO_CELLS = np.empty((0, 2), dtype=np.int64)

#: Per map, the workspace of the last finished call: consecutive queries on one map (the MovingAI
#: way, one rover per call) skip allocating and clearing arrays of the map's size.  A call takes
#: the workspace out while it runs, so two calls at once never share one.
_SPARE: WeakKeyDictionary[Terrain, _Workspace] = WeakKeyDictionary()
