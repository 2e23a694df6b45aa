"""Dijkstra: one backward search from the goal serves every rover.

The search gives the exact cost-to-go of every cell and, from it, every
optimal action of every cell (all ties kept, as an 8-bit mask).  The learned
planners' expert labels come from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, partial

import numpy as np

from terrain import Cell, Terrain
from terrain.moves import edge_weight, fixed_point_scale, padded_cost, padded_offsets, uniform_cost

from .base import BudgetExhausted, Planner
from .kernels.drive import HeapSearch, run_budgeted
from .kernels.search import (
    EXHAUSTED,
    OUT_OF_BUDGET,
    UNREACHED,
    canonical_paths_table,
    dijkstra_expand,
    follow_actions,
    optimal_action_masks,
    two_queue_expand,
    walk_canonical_paths,
)
from .plan import CODE, Budget, RoverBatch, Status


@dataclass(frozen=True, eq=False)
class CostToGo:
    """The exact solution of one goal on one map.

    Holds what the search computed -- the padded map it searched (see
    :func:`terrain.moves.padded_cost`) and its fixed-point costs -- and
    derives the rest on first use, each once: ``integer``, the fixed-point
    cost of every cell (``UNREACHED`` where no path exists); ``cost``, that
    over ``scale`` (inf where unreachable); ``action_mask``, bit a set where
    action a is optimal (the goal and unreachable cells have none; the
    two-queue search of uniform maps makes them as it goes, into ``masks``);
    and :meth:`paths`, the table rovers' optimal paths are read from.
    """

    goal: Cell
    shape: tuple[int, int]
    padded: np.ndarray  # the searched map with an obstacle border, flat
    dist: np.ndarray  # fixed-point cost-to-go over the padded map, flat
    scale: float
    expansions: int
    masks: np.ndarray | None = None  # padded flat action masks, when the search made them (uniform maps)

    @cached_property
    def integer(self) -> np.ndarray:
        h, w = self.shape
        return self.dist.reshape(h + 2, w + 2)[1:-1, 1:-1].copy()

    @cached_property
    def action_mask(self) -> np.ndarray:
        if self.masks is not None:
            h, w = self.shape
            return self.masks.reshape(h + 2, w + 2)[1:-1, 1:-1].copy()
        return optimal_action_masks(self.padded, padded_offsets(self.shape[1]), self.shape, self.scale, self.dist)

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

    def paths(self) -> OptimalPaths:
        """The table every rover's optimal path is read from (built from the search's costs; no tie masks needed)."""
        return OptimalPaths(*canonical_paths_table(self.padded, padded_offsets(self.shape[1]), self.shape, self.scale, self.dist), self.shape[1])


@dataclass(frozen=True, eq=False)
class OptimalPaths:
    """Per cell, the next cell of its canonical optimal path, the path's length and the first move's cost.

    Built once per (map, goal); the paths of K rovers are then one compiled
    walk (:meth:`from_starts`), whatever K is.
    """

    successor: np.ndarray  # (h * w,) int32 flat index of the next cell; the goal's is itself, -1 where unreachable
    rows: np.ndarray  # (h * w,) int32 row of each cell
    cols: np.ndarray  # (h * w,) int32 column of each cell
    depth: np.ndarray  # (h * w,) cells on the path, 0 where unreachable
    step: np.ndarray  # (h * w,) float cost of the first move
    width: int

    def from_starts(self, starts: np.ndarray, moves: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offsets, cells, costs) of every (K, 2) start: path k is ``cells[offsets[k]:offsets[k + 1]]``,
        empty with cost inf where the goal is unreachable; costs are ``terrain.path_cost`` of each path.

        With ``moves``, each path is walked no further than its first ``moves`` moves (and costed that far).
        """
        starts = np.ascontiguousarray(starts, dtype=np.int64).reshape(-1, 2)
        lengths = self.depth[starts[:, 0] * self.width + starts[:, 1]]
        if moves is not None:
            lengths = np.minimum(lengths, moves + 1)
        offsets = np.zeros(len(starts) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        cells = np.empty((offsets[-1], 2), dtype=np.int64)
        costs = walk_canonical_paths(self.successor, self.rows, self.cols, self.step, self.width, starts, offsets, cells)
        costs[lengths == 0] = np.inf
        return offsets, cells, costs


def cost_to_go(terrain: Terrain, goal: Cell, budget: Budget | None = None, *, queue: str = "auto") -> CostToGo:
    """Run the backward search from ``goal`` over the whole map.

    ``queue`` picks the frontier: ``"heap"`` (any map), ``"two_queue"``
    (uniform maps only: :func:`~planners.kernels.search.two_queue_expand`,
    no heap), or ``"auto"``, the two queues on uniform maps and the heap
    otherwise.  Both settle every cell at the same exact cost, so the result
    is the same either way.  Raises BudgetExhausted if ``budget`` ends before
    every reachable cell is settled.
    """
    if queue not in ("auto", "heap", "two_queue"):
        raise ValueError(f"queue must be 'auto', 'heap' or 'two_queue'; got {queue!r}")
    h, w = terrain.shape
    padded = padded_cost(terrain.cost)
    scale = fixed_point_scale(terrain.cost)
    dist = np.full(padded.size, UNREACHED, dtype=np.int64)
    goal_index = (goal[0] + 1) * (w + 2) + goal[1] + 1
    dist[goal_index] = 0
    offsets = padded_offsets(w)
    uniform = uniform_cost(terrain.cost)
    if queue == "two_queue" and uniform == 0.0:
        raise ValueError("the two-queue search needs a uniform-cost map (every free cell the same cost); use queue='heap'")
    budget = budget or Budget()
    if queue == "heap" or uniform == 0.0:
        outcome, expansions, masks = *_heap_search(padded, offsets, scale, dist, goal_index, budget), None
    else:
        outcome, expansions, masks = _two_queue_search(padded, offsets, uniform, scale, dist, goal_index, budget)
    if outcome == OUT_OF_BUDGET:
        raise BudgetExhausted(f"Dijkstra settled {expansions} cells before the budget ended")
    return CostToGo(goal, (h, w), padded, dist, scale, expansions, masks)


def _heap_search(padded: np.ndarray, offsets: np.ndarray, scale: float, dist: np.ndarray, goal_index: int,
                 budget: Budget) -> tuple[int, int]:  # fmt: skip
    """Dijkstra with a binary heap (any costs); fills ``dist``, returns (outcome, expansions)."""
    closed = np.zeros(padded.size, dtype=np.bool_)
    search = HeapSearch(padded.size // 4)
    search.push(goal_index, 0)
    return search.run(partial(dijkstra_expand, padded, offsets, scale, dist, closed), budget)


def _two_queue_search(padded: np.ndarray, offsets: np.ndarray, uniform: float, scale: float, dist: np.ndarray,
                      goal_index: int, budget: Budget) -> tuple[int, int, np.ndarray]:  # fmt: skip
    """Dijkstra without a heap on a uniform map: one FIFO queue per move cost; also returns the action masks."""
    state = np.isfinite(padded).view(np.uint8)  # BLOCKED or OPEN, then SETTLED as the search goes
    index = np.int32 if padded.size < 2**31 else np.int64  # half the queue memory on all but huge maps
    straight = np.empty(padded.size, dtype=index)
    diagonal = np.empty(padded.size, dtype=index)
    straight[0] = goal_index
    ends = np.array([0, 1, 0, 0], dtype=np.int64)
    masks = np.zeros(padded.size, dtype=np.uint8)
    units = tuple(int(edge_weight(uniform, uniform, action, scale)) for action in (0, 4))

    def step(limit: int) -> tuple[bool, int]:
        result, used = two_queue_expand(state, offsets, *units, dist, masks, straight, diagonal, ends, limit)
        return result != OUT_OF_BUDGET, used

    finished, expansions = run_budgeted(step, budget)
    return (EXHAUSTED if finished else OUT_OF_BUDGET), expansions, masks


class DijkstraPlanner(Planner):
    """Exact: a backward search from the goal, then each rover follows optimal actions."""

    name = "dijkstra"
    tags = frozenset({"optimal", "path_prefix"})
    description = "exact backward Dijkstra from the goal; all rovers share one search"

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Paths:
        field = cost_to_go(terrain, goal, budget)
        return _Paths(field.paths(), field.expansions)

    def solve_batch(self, state: _Paths, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        offsets, cells, costs = state.paths.from_starts(starts)
        unreachable = np.isinf(costs)
        codes = np.where(unreachable, CODE[Status.NO_PATH], CODE[Status.SOLVED])
        messages = dict.fromkeys(np.flatnonzero(unreachable).tolist(), "the goal is not reachable from this start")
        return RoverBatch.build(starts, codes, costs, offsets, cells, messages=messages)

    def solve_prefix(self, state: _Paths, starts: np.ndarray, moves: int, seeds: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """Each rover's first ``moves`` moves: after the backward search a path is read from its start onwards."""
        offsets, cells, _ = state.paths.from_starts(starts, moves)
        return offsets, cells


@dataclass(frozen=True, eq=False)
class _Paths:
    paths: OptimalPaths
    expansions: int
