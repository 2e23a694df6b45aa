"""The Planner contract.

A planner is built from keyword hyperparameters only and its constructor does
no work (as in scikit-learn).  ``plan`` validates the query, runs the
planner's ``setup`` once for the (map, goal) pair and then solves every rover;
the two phases are timed apart, because sharing setup across rovers is the
point of multi-rover planning.

Subclasses implement ``setup`` and ``solve`` (one rover), or ``solve_all``
(all rovers at once), or ``solve_batch`` (all rovers at once, as arrays: the
planners whose per-rover work is a compiled call).  A planner whose paths
grow from the start (a rollout, a walk down a cost-to-go field) can also
give each rover's first moves before its whole path: it is tagged
``path_prefix`` and implements ``solve_prefix``, and ``plan(...,
prefix_moves=n)`` times that call apart (the harness asks for 20), so that the
time to a rover's first moves is measured, not guessed.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from terrain import Cell, Terrain, TerrainError, as_cell, as_cells
from terrain.moves import cells_free

from .plan import CODE, Budget, Plan, RoverBatch, RoverPlan, Status
from .seeds import rover_seeds

#: What a planner may declare about itself.  `check_planner` tests the promises of ``optimal``,
#: ``any_angle``, ``uniform_costs`` and ``path_prefix``; it runs ``stochastic`` planners under a
#: count budget, and relaxes its checks for ``learned``, ``batched`` and ``ignores_budget`` ones;
#: ``incremental`` (the planner's own tests cover it), ``needs_weights`` and ``out_of_process``
#: (its work runs in other processes, so the harness records no CPU time for it) it does not
#: check (docs/contract.md, "Tags").  Every planner honours the Budget (seconds and count) unless it
#: declares ``ignores_budget`` (docs/contract.md, "Budgets").
KNOWN_TAGS = frozenset(
    {"optimal", "any_angle", "incremental", "learned", "stochastic", "batched", "needs_weights", "ignores_budget", "uniform_costs",
     "path_prefix", "out_of_process"}
)  # fmt: skip
#: Moves of the path prefix a ``path_prefix`` planner is timed on (the 20-step time of the GPPC grid competition).
PREFIX_MOVES = 20


class BudgetExhausted(Exception):
    """Raised by ``setup`` when the shared work does not fit the budget."""


class Planner:
    """Base class of every planner; see the module docstring for the contract."""

    name: ClassVar[str] = ""
    tags: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        unknown = set(cls.tags) - KNOWN_TAGS
        if unknown:
            raise TypeError(f"{cls.__name__} declares unknown tags {sorted(unknown)}; known: {sorted(KNOWN_TAGS)}")
        if "path_prefix" in cls.tags and not callable(getattr(cls, "solve_prefix", None)):
            raise TypeError(f"{cls.__name__} is tagged path_prefix but has no solve_prefix(state, starts, moves, seeds)")

    # -- hyperparameters -------------------------------------------------
    @classmethod
    def param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [p.name for p in signature.parameters.values() if p.name != "self" and p.kind is p.KEYWORD_ONLY]

    def get_params(self) -> dict[str, Any]:
        """The constructor's keyword arguments, read back from the instance."""
        return {name: getattr(self, name) for name in self.param_names()}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    # -- the call ----------------------------------------------------------
    def plan(
        self,
        terrain: Terrain,
        goal: Cell,
        starts: Cell | Sequence[Cell] | np.ndarray,
        budget: Budget | float | None = None,
        seed: int | None = None,
        *,
        prefix_moves: int = 0,
    ) -> Plan:
        """Plan from each start to the shared goal.

        Raises TypeError/ValueError for a malformed call or a goal outside the
        map or on an obstacle; a start outside the map or on an obstacle gives
        that rover INVALID; an unreachable goal gives NO_PATH.  With
        ``prefix_moves`` > 0 a ``path_prefix`` planner also times, after setup,
        the rovers' first that many moves (``Plan.prefix_seconds``); it is
        extra work, so it is asked for, not done by default.
        """
        if not isinstance(terrain, Terrain):
            raise TypeError(f"terrain must be a terrain.Terrain; got {type(terrain).__name__}")
        goal = as_cell(goal, "goal")
        if not terrain.contains(goal):
            raise TerrainError(f"goal {goal} is outside the {terrain.shape[0]}x{terrain.shape[1]} map")
        if not terrain.is_free(goal):
            raise TerrainError(f"goal {goal} is on an obstacle")
        cells = as_cells(starts)
        budget = Budget.coerce(budget)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None; got {seed!r}")
        seeds = None if seed is None else rover_seeds(seed, len(cells))
        valid = cells_free(terrain.cost, cells)

        started = time.perf_counter()
        try:
            state = self.setup(terrain, goal, budget, seed)
            timed_out = False
        except BudgetExhausted:
            state, timed_out = None, True
        setup_seconds = time.perf_counter() - started

        chosen = cells if valid.all() else cells[valid]
        chosen_seeds = None if seeds is None else seeds[valid]
        prefix_seconds = None
        if prefix_moves > 0 and "path_prefix" in self.tags and not timed_out:
            started = time.perf_counter()
            self.solve_prefix(state, chosen, prefix_moves, chosen_seeds)  # timed, not kept: the full paths follow
            prefix_seconds = time.perf_counter() - started

        started = time.perf_counter()
        if timed_out:
            solved = _all_with_status(chosen, Status.TIMEOUT, "setup ran out of budget", "any_angle" in self.tags)
        else:
            solved = self.solve_batch(state, chosen, budget, chosen_seeds)
        planning_seconds = time.perf_counter() - started

        return Plan(
            planner=self.name or type(self).__name__,
            goal=goal,
            batch=solved if chosen is cells else _with_invalid_starts(terrain, cells, valid, solved),
            setup_seconds=setup_seconds,
            planning_seconds=planning_seconds,
            any_angle="any_angle" in self.tags,
            device=self.device,
            setup_expansions=int(getattr(state, "expansions", 0)),
            prefix_seconds=prefix_seconds,
        )

    @property
    def device(self) -> str:
        return "cpu"

    # -- what subclasses provide ---------------------------------------------
    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> Any:
        """Once-per-(map, goal) work; returns the state ``solve`` needs.

        A state with an ``expansions`` attribute reports it as the setup's
        expansions. Raise BudgetExhausted when the budget ends first.
        """
        return _Query(terrain, goal)

    def solve(self, state: Any, start: Cell, budget: Budget, seed: int | None) -> RoverPlan:
        """Plan for one rover whose start is inside the map and free."""
        raise NotImplementedError(f"{type(self).__name__} must implement solve() or solve_all()")

    def solve_all(self, state: Any, starts: list[Cell], budget: Budget, seeds: list[int | None]) -> list[RoverPlan]:
        """Plan for every rover, one at a time; planners that share work override this or ``solve_batch``."""
        return [self.solve(state, start, budget, seed) for start, seed in zip(starts, seeds)]

    def solve_batch(self, state: Any, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        """Plan for the (n, 2) free starts at once, as arrays.

        The default packs ``solve_all``'s per-rover results; batched planners
        override it so that K rovers cost one compiled call, not K objects.
        """
        cells = [(int(r), int(c)) for r, c in starts.tolist()]
        per_rover = [None] * len(cells) if seeds is None else seeds.tolist()
        return RoverBatch.from_rovers(self.solve_all(state, cells, budget, per_rover), "any_angle" in self.tags)


class _Query:
    """The default setup state: just the map and the goal."""

    def __init__(self, terrain: Terrain, goal: Cell) -> None:
        self.terrain = terrain
        self.goal = goal


def _all_with_status(cells: np.ndarray, status: Status, message: str, any_angle: bool) -> RoverBatch:
    """Every rover of ``cells`` ended with ``status`` and no path."""
    k = len(cells)
    dtype = np.float64 if any_angle else np.int64
    return RoverBatch.build(
        cells, np.full(k, CODE[status]), np.full(k, np.inf), np.zeros(k + 1, dtype=np.int64), np.empty((0, 2), dtype=dtype),
        messages=dict.fromkeys(range(k), message),
    )  # fmt: skip


def _with_invalid_starts(terrain: Terrain, cells: np.ndarray, valid: np.ndarray, solved: RoverBatch) -> RoverBatch:
    """The batch of every start: ``solved`` for the valid ones, INVALID (no path) for the others."""
    h, w = terrain.shape

    def where(r: int, c: int) -> str:
        return "on an obstacle" if (0 <= r < h and 0 <= c < w) else "outside the map"

    return with_unplanned(cells, valid, solved, Status.INVALID, lambda r, c: f"start {(r, c)} is {where(r, c)}")


def with_unplanned(
    cells: np.ndarray, planned: np.ndarray, solved: RoverBatch, status: Status, message: Callable[[int, int], str]
) -> RoverBatch:
    """The batch of every start of ``cells``: ``solved`` for the ``planned`` ones (in order), ``status`` and no path for
    the others, each with ``message(row, col)``."""
    k = len(cells)
    index = np.flatnonzero(planned)
    codes = np.full(k, CODE[status])
    codes[index] = solved.codes
    costs = np.full(k, np.inf)
    costs[index] = solved.costs
    lengths = np.zeros(k, dtype=np.int64)
    lengths[index] = solved.lengths
    offsets = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])  # unplanned rovers add no points, so the solved points stay as they are
    counters = []
    for solved_counts in (solved.expansions, solved.samples):
        counts = np.zeros(k, dtype=np.int64)
        counts[index] = solved_counts
        counters.append(counts)
    messages = {int(index[j]): text for j, text in solved.messages.items()}
    for i in np.flatnonzero(~planned).tolist():
        messages[i] = message(int(cells[i, 0]), int(cells[i, 1]))
    return RoverBatch.build(cells, codes, costs, offsets, solved.points, *counters, messages=dict(sorted(messages.items())))
