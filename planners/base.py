"""The Planner contract.

A planner is built from keyword hyperparameters only and its constructor does
no work (as in scikit-learn).  ``plan`` validates the query, runs the
planner's ``setup`` once for the (map, goal) pair and then solves every rover;
the two phases are timed apart, because sharing setup across rovers is the
point of multi-rover planning.

Subclasses implement ``setup`` and ``solve`` (one rover), or ``solve_all``
(all rovers at once, for batched planners).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from terrain import Cell, Terrain, TerrainError, as_cell, as_cells

from .plan import Budget, Plan, RoverPlan, Status

#: The promises a planner may make; `check_planner` tests each one.
KNOWN_TAGS = frozenset({"optimal", "any_angle", "incremental", "learned", "stochastic", "batched", "needs_weights"})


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
    ) -> Plan:
        """Plan from each start to the shared goal.

        Raises TypeError/ValueError for a malformed call or a goal outside the
        map or on an obstacle; a start outside the map or on an obstacle gives
        that rover INVALID; an unreachable goal gives NO_PATH.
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
        seeds = _rover_seeds(seed, len(cells))

        results: list[RoverPlan | None] = [None] * len(cells)
        valid = []
        for i, cell in enumerate(cells):
            if terrain.is_free(cell):
                valid.append(i)
            else:
                where = "on an obstacle" if terrain.contains(cell) else "outside the map"
                results[i] = RoverPlan(cell, Status.INVALID, message=f"start {cell} is {where}")

        started = time.perf_counter()
        try:
            state = self.setup(terrain, goal, budget, seed)
            timed_out = False
        except BudgetExhausted:
            state, timed_out = None, True
        setup_seconds = time.perf_counter() - started

        started = time.perf_counter()
        if timed_out:
            solved = [RoverPlan(cells[i], Status.TIMEOUT, message="setup ran out of budget") for i in valid]
        else:
            solved = self.solve_all(state, [cells[i] for i in valid], budget, [seeds[i] for i in valid])
        planning_seconds = time.perf_counter() - started

        for i, rover in zip(valid, solved):
            results[i] = rover
        return Plan(
            planner=self.name or type(self).__name__,
            goal=goal,
            rovers=tuple(results),  # type: ignore[arg-type]
            setup_seconds=setup_seconds,
            planning_seconds=planning_seconds,
            any_angle="any_angle" in self.tags,
            device=self.device,
            setup_expansions=int(getattr(state, "expansions", 0)),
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
        """Plan for every rover; batched planners override this."""
        return [self.solve(state, start, budget, seed) for start, seed in zip(starts, seeds)]


class _Query:
    """The default setup state: just the map and the goal."""

    def __init__(self, terrain: Terrain, goal: Cell) -> None:
        self.terrain = terrain
        self.goal = goal


def _rover_seeds(seed: int | None, count: int) -> list[int | None]:
    """Independent per-rover seeds derived from the call's seed."""
    if seed is None:
        return [None] * count
    children = np.random.SeedSequence(int(seed)).spawn(count)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]
