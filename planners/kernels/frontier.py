"""A binary min-heap of (key1, key2, cell) entries stored inline, with lazy deletion.

Dijkstra and A* only ever lower a cell's key, so instead of moving the cell
inside the heap they push it again and skip the stale copy when it is popped
(the cell is already closed by then).  Keys live next to the cell in the
heap's own arrays, so sifting touches contiguous memory, which is what makes
this faster than the indexed heap on large maps.  D* Lite, which must remove
and re-key arbitrary cells, uses :mod:`.heap` instead.

The caller owns the arrays; ``push`` needs ``size < len(cells)`` (the search
kernels return NEED_SPACE, and ``planners.kernels.HeapSearch`` grows them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import array_helper


@njit(cache=True, inline="always")
def _before(k1a, k2a, ca, k1b, k2b, cb) -> bool:
    if k1a != k1b:
        return k1a < k1b
    if k2a != k2b:
        return k2a < k2b
    return ca < cb


@array_helper
def push(key1, key2, cells, size, k1, k2, cell):
    """Insert an entry; returns the new size."""
    slot = size
    while slot > 0:
        parent = (slot - 1) >> 1
        if not _before(k1, k2, cell, key1[parent], key2[parent], cells[parent]):
            break
        key1[slot] = key1[parent]
        key2[slot] = key2[parent]
        cells[slot] = cells[parent]
        slot = parent
    key1[slot] = k1
    key2[slot] = k2
    cells[slot] = cell
    return size + 1


@array_helper
def pop(key1, key2, cells, size):
    """Remove the first entry; returns (cell, new size). The heap must not be empty."""
    top = cells[0]
    size -= 1
    k1 = key1[size]
    k2 = key2[size]
    cell = cells[size]
    slot = 0
    while True:
        child = 2 * slot + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _before(key1[right], key2[right], cells[right], key1[child], key2[child], cells[child]):
            child = right
        if not _before(key1[child], key2[child], cells[child], k1, k2, cell):
            break
        key1[slot] = key1[child]
        key2[slot] = key2[child]
        cells[slot] = cells[child]
        slot = child
    if size > 0:
        key1[slot] = k1
        key2[slot] = k2
        cells[slot] = cell
    return top, size


def allocate(capacity: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty heap arrays for ``capacity`` entries."""
    return np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity, np.int64)


def grown(arrays: tuple[np.ndarray, ...], size: int) -> tuple[np.ndarray, ...]:
    """Copies of the heap arrays with twice the capacity, first ``size`` entries kept."""
    bigger = allocate(2 * len(arrays[0]))
    for old, new in zip(arrays, bigger):
        new[:size] = old[:size]
    return bigger
