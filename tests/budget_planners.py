"""Planners that break the time budget, for the budget-contract tests.

In a module of their own (not a test function) so that worker processes
import them by path; tests register them with
``planners.register(name, "budget_planners:Class")``.
"""

from __future__ import annotations

import time

from planners.dijkstra import DijkstraPlanner


class OverrunPlanner(DijkstraPlanner):
    """Dijkstra that sleeps ``delay`` seconds in setup whenever it has a time budget: it promises the budget and breaks it."""

    name = "overrun"

    def __init__(self, *, delay: float = 0.3) -> None:
        if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not 0.0 <= delay <= 10.0:
            raise ValueError(f"delay must be a number of seconds in [0, 10]; got {delay!r}")
        self.delay = delay

    def setup(self, terrain, goal, budget, seed):
        if budget.seconds is not None:
            time.sleep(self.delay)
        return super().setup(terrain, goal, budget, seed)


class DeclaredOverrunPlanner(OverrunPlanner):
    """The same overrun, declared: tagged ``ignores_budget``."""

    name = "declared_overrun"
    tags = DijkstraPlanner.tags | {"ignores_budget"}
