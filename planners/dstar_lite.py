"""D* Lite: an exact search that repairs itself when the rover moves and the map changes.

``plan(...)`` works as for any planner: a fresh D* Lite search per rover.  The
incremental use goes through a :class:`DStarLite` session (or
``DStarLitePlanner().session(...)``)::

    search = DStarLite(known_map, goal, start)
    search.plan()                      # the first, full search
    search.move_to(next_cell)          # the rover moved
    search.update(cells, new_costs)    # what it sensed (inf = obstacle)
    search.plan()                      # the repaired optimal path, or NO_PATH

Costs are the fixed-point integers of :mod:`terrain.moves`, in the keys too;
the integer scale is fixed when the session starts, and an update that would
overflow it is refused with a clear error.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from terrain import Cell, Terrain, TerrainError, as_cell
from terrain.moves import INTEGER_COST_LIMIT, edge_weight, fixed_point_scale, padded_cost, padded_offsets, path_cost

from .base import Planner
from .kernels.drive import run_budgeted
from .kernels.dstar import DONE, apply_cell_changes, compute_shortest_path, greedy_path, heuristic, rekey
from .kernels.search import UNREACHED
from .plan import Budget, RoverPlan, Status


class DStarLite:
    """An incremental D* Lite search for one goal on a map that changes under a moving rover.

    The session owns a copy of the map; ``update`` changes that copy, never
    the Terrain it started from.  Every ``plan`` answer is optimal for the
    map as it stands, with the exact integer costs of :mod:`terrain.moves`.
    ``max_cost`` is the largest cell cost later updates may bring (default:
    the map's own); it sets the fixed-point scale, which a session keeps.
    """

    def __init__(self, terrain: Terrain, goal: Cell, start: Cell, *, max_cost: float | None = None) -> None:
        if not isinstance(terrain, Terrain):
            raise TypeError(f"terrain must be a terrain.Terrain; got {type(terrain).__name__}")
        self._shape = terrain.shape
        goal = self._inside(as_cell(goal, "goal"), "goal")
        if not terrain.is_free(goal):
            raise TerrainError(f"goal {goal} is on an obstacle")
        self._width = terrain.shape[1] + 2
        self._padded = padded_cost(terrain.cost)
        self._offsets = padded_offsets(terrain.shape[1])
        self._max_cost = float(terrain.cost[terrain.free].max())
        if max_cost is not None:
            if not (math.isfinite(float(max_cost)) and float(max_cost) >= 1.0):
                raise ValueError(f"max_cost must be a finite number >= 1; got {max_cost!r}")
            self._max_cost = max(self._max_cost, float(max_cost))
        self._scale = fixed_point_scale(np.broadcast_to(self._max_cost, terrain.shape))
        self._floor = float(terrain.cost.min())  # obstacles are inf: this is the cheapest free cell
        self._set_units()
        n = self._padded.size
        self._g = np.full(n, UNREACHED, dtype=np.int64)
        self._rhs = np.full(n, UNREACHED, dtype=np.int64)
        self._key1 = np.zeros(n, dtype=np.int64)
        self._key2 = np.zeros(n, dtype=np.int64)
        self._heap = np.empty(n, dtype=np.int64)
        self._position = np.full(n, -1, dtype=np.int64)
        self._mark = np.zeros(n, dtype=np.bool_)
        self._goal = self._index(goal)
        self._start = self._index(self._inside(as_cell(start, "start"), "start"))
        self._km = 0
        self._rhs[self._goal] = 0
        self._key1[self._goal] = self._h(self._start, self._goal)
        self._heap[0] = self._goal
        self._position[self._goal] = 0
        self._size = 1
        #: Cells processed by every ``plan`` call of this session together.
        self.expansions = 0

    # -- where things are ----------------------------------------------------
    @property
    def goal(self) -> Cell:
        return self._cell(self._goal)

    @property
    def start(self) -> Cell:
        return self._cell(self._start)

    @property
    def scale(self) -> float:
        """The fixed-point scale of this session's integer costs."""
        return self._scale

    @property
    def cost(self) -> np.ndarray:
        """The map as the session knows it now (a read-only view)."""
        view = self._padded.reshape(self._shape[0] + 2, self._width)[1:-1, 1:-1]
        view.flags.writeable = False
        return view

    # -- what the rover reports --------------------------------------------------
    def move_to(self, cell: Cell) -> None:
        """The rover is now at ``cell`` (any cell of the map; usually a neighbour)."""
        new = self._index(self._inside(as_cell(cell, "rover cell"), "rover cell"))
        self._km += self._h(self._start, new)
        self._start = new
        if self._km > INTEGER_COST_LIMIT:  # keep keys far from int64 overflow on very long drives
            self._rekey()

    def update(self, cells: Any, costs: Any) -> int:
        """Set the cost of each cell (inf = obstacle); returns how many cells really changed.

        ``cells`` is one (row, col) or a (k, 2) integer array; ``costs`` a
        number or k numbers, each inf or finite >= 1.
        """
        index, values = self._validated_update(cells, costs)
        finite = values[np.isfinite(values)]
        if len(finite):
            self._check_integer_range(float(finite.max()))
            if finite.min() < self._floor:  # the heuristic must stay a lower bound
                self._floor = float(finite.min())
                self._set_units()
                self._rekey()
        changed, self._size = apply_cell_changes(
            self._padded, self._offsets, self._scale, self._unit_orth, self._unit_diag, self._goal, self._start, self._km,
            self._g, self._rhs, self._key1, self._key2, self._heap, self._position, self._size, index, values, self._mark,
        )  # fmt: skip
        return int(changed)

    # -- the answer ------------------------------------------------------------------
    def plan(self, budget: Budget | float | None = None) -> RoverPlan:
        """Repair the search for the current map and rover cell; the rover's optimal path.

        NO_PATH when the goal cannot be reached now (a later update may open it
        again), INVALID when the rover's own cell is an obstacle, TIMEOUT when
        the budget ends first (the next call resumes the work).
        """
        budget = Budget.coerce(budget)
        start = self.start
        if not math.isfinite(self._padded[self._start]):
            return RoverPlan(start, Status.INVALID, message=f"the rover's cell {start} is an obstacle")

        def step(limit: int) -> tuple[bool, int]:
            outcome, self._size, used = compute_shortest_path(
                self._padded, self._offsets, self._scale, self._unit_orth, self._unit_diag, self._goal, self._start,
                self._km, self._g, self._rhs, self._key1, self._key2, self._heap, self._position, self._size, limit,
            )  # fmt: skip
            self.expansions += used
            return outcome == DONE, used

        finished, expansions = run_budgeted(step, budget)
        if not finished:
            return RoverPlan(start, Status.TIMEOUT, expansions=expansions, message="budget ended before the repair")
        best = min(self._g[self._start], self._rhs[self._start])
        if best == UNREACHED:
            return RoverPlan(start, Status.NO_PATH, expansions=expansions, message="the goal is not reachable on the current map")
        path, total = greedy_path(self._padded, self._offsets, self._scale, self._g, self._start, self._goal)
        if total != best:
            raise RuntimeError(f"D* Lite state is inconsistent: path cost {total} != cost-to-go {best} (a bug)")
        return RoverPlan(start, Status.SOLVED, path, path_cost(self.cost, path), expansions=expansions)

    # -- internals ---------------------------------------------------------------------
    def _set_units(self) -> None:
        self._unit_orth = int(edge_weight(self._floor, self._floor, 0, self._scale))
        self._unit_diag = int(edge_weight(self._floor, self._floor, 4, self._scale))

    def _h(self, a: int, b: int) -> int:
        return int(heuristic(a, b, self._width, self._unit_orth, self._unit_diag))

    def _rekey(self) -> None:
        self._km = 0
        self._size = rekey(
            self._unit_orth, self._unit_diag, self._width, self._start,
            self._g, self._rhs, self._key1, self._key2, self._heap, self._position, self._size,
        )  # fmt: skip

    def _index(self, cell: Cell) -> int:
        return (cell[0] + 1) * self._width + cell[1] + 1

    def _cell(self, index: int) -> Cell:
        r, c = divmod(int(index), self._width)
        return r - 1, c - 1

    def _inside(self, cell: Cell, what: str) -> Cell:
        h, w = self._shape
        if not (0 <= cell[0] < h and 0 <= cell[1] < w):
            raise TerrainError(f"{what} {cell} is outside the {h}x{w} map")
        return cell

    def _check_integer_range(self, new_max: float) -> None:
        largest = max(self._max_cost, new_max)
        if math.sqrt(2.0) * largest * self._shape[0] * self._shape[1] * self._scale > INTEGER_COST_LIMIT:
            raise ValueError(
                f"cell cost {new_max:g} is too large for this session's fixed-point scale {self._scale:g}; "
                "start a new session on the changed map, or pass a larger max_cost"
            )
        self._max_cost = largest

    def _validated_update(self, cells: Any, costs: Any) -> tuple[np.ndarray, np.ndarray]:
        """Padded indices and float costs of an update, or a clear error naming the bad entry."""
        array = np.asarray(cells)
        if array.shape == (2,):
            array = array[None]
        if array.ndim != 2 or array.shape[1] != 2 or not np.issubdtype(array.dtype, np.integer):
            raise TerrainError(f"cells must be one (row, col) pair or a (k, 2) integer array; got {np.shape(cells)}")
        array = array.astype(np.int64)
        h, w = self._shape
        if len(array) and (array.min() < 0 or array[:, 0].max() >= h or array[:, 1].max() >= w):
            outside = (array < 0).any(axis=1) | (array[:, 0] >= h) | (array[:, 1] >= w)
            raise TerrainError(f"cell {tuple(int(v) for v in array[outside][0])} is outside the {h}x{w} map")
        values = np.asarray(costs, dtype=np.float64)
        if values.ndim == 0:
            values = np.full(len(array), float(values))
        elif values.shape != (len(array),):
            raise ValueError(f"costs must be one number or {len(array)} numbers; got shape {values.shape}")
        if not (values >= 1.0).all():  # also catches NaN and -inf
            bad = ~(values >= 1.0)
            raise TerrainError(
                f"new cell costs must be inf or finite >= 1; got {float(values[bad][0])!r} for cell {tuple(int(v) for v in array[bad][0])}"
            )
        index = array[:, 0] * self._width + array[:, 1] + (self._width + 1)
        ordered = np.sort(index)
        if (ordered[1:] == ordered[:-1]).any():
            raise ValueError("a cell is listed twice in one update; report each cell once")
        return index, np.ascontiguousarray(values)


class DStarLitePlanner(Planner):
    """Exact and incremental: D* Lite on the fixed-point costs, repairable through ``session``."""

    name = "dstar_lite"
    tags = frozenset({"optimal", "incremental"})
    description = "optimized D* Lite (Koenig & Likhachev 2002) with exact integer keys; repairs its search after map changes"

    def solve(self, state: Any, start: Cell, budget: Budget, seed: int | None) -> RoverPlan:
        return DStarLite(state.terrain, state.goal, start).plan(budget)

    def session(self, terrain: Terrain, goal: Cell, start: Cell, *, max_cost: float | None = None) -> DStarLite:
        """An incremental search for one rover: move it, report changes, ask for the repaired path."""
        return DStarLite(terrain, goal, start, max_cost=max_cost)
