"""Compiled search kernels (numba, cached on disk) and the loop that budgets them."""

from __future__ import annotations

import time
from typing import Callable

from ..plan import Budget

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
