"""The Python loop that drives the resumable compiled kernels: budget checks between chunks, a frontier that grows."""

from __future__ import annotations

import time
from collections.abc import Callable

from ..plan import Budget
from . import frontier
from .search import NEED_SPACE, OUT_OF_BUDGET

#: Expansions between two clock checks when a wall-time budget is set.
CHUNK = 1 << 15


def run_budgeted(step: Callable[[int], tuple[bool, int]], budget: Budget) -> tuple[bool, int]:
    """Drive a resumable kernel until it finishes or the budget ends.

    ``step(n)`` expands at most n cells and returns (finished, expansions).
    Returns (finished, total expansions). Without a time budget the kernel
    runs in one call, so the unbudgeted case pays nothing.
    """
    deadline = budget.deadline()
    remaining = budget.max_expansions
    total = 0
    while True:
        chunk = min(CHUNK, remaining) if budget.seconds is not None else remaining
        finished, used = step(chunk)
        total += used
        remaining -= used
        if finished:
            return True, total
        if remaining <= 0 or time.perf_counter() >= deadline:
            return False, total


class HeapSearch:
    """The frontier of one resumable search, grown whenever the kernel runs short.

    ``kernel(heap, size, limit)`` is a search kernel with every
    other argument bound; it returns (outcome, size, expansions).
    """

    def __init__(self, capacity: int) -> None:
        self.heap = frontier.allocate(max(64, capacity))
        self.size = 0
        self.outcome = OUT_OF_BUDGET

    def push(self, cell: int, key1: int, key2: int = 0) -> None:
        self.size = frontier.push(self.heap, self.size, key1, key2, cell)

    def run(self, kernel: Callable[..., tuple[int, int, int]], budget: Budget) -> tuple[int, int]:
        """Run to an outcome other than NEED_SPACE; returns (outcome, expansions)."""

        def step(limit: int) -> tuple[bool, int]:
            used_here = 0
            while True:
                self.outcome, self.size, used = kernel(self.heap, self.size, limit - used_here)
                used_here += used
                if self.outcome != NEED_SPACE:
                    return self.outcome != OUT_OF_BUDGET, used_here
                self.heap = frontier.grown(self.heap, self.size)

        _, expansions = run_budgeted(step, budget)
        return self.outcome, expansions
