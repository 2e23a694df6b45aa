"""A binary min-heap of (key1, key2, cell) entries stored inline, with lazy deletion.

Dijkstra and A* only ever lower a cell's key, so instead of moving the cell
inside the heap they push it again and skip the stale copy when it is popped
(the cell is already closed by then).  An entry's keys and cell are one row
of a (capacity, 3) array, so a sift step reads one place in memory, which is
what makes this faster than the indexed heap on large maps.  D* Lite, which
must remove and re-key arbitrary cells, uses :mod:`.heap` instead.

The caller owns the array; ``push`` needs ``size < len(heap)`` (the search
kernels return NEED_SPACE, and ``planners.kernels.drive.HeapSearch`` grows it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import array_helper


@njit(cache=True, inline="always")
def _before(k1a, k2a, ca, k1b, k2b, cb) -> bool:
    # Bitwise, not short-circuit: the pop's comparisons are unpredictable, and
    # branch-free code runs them about a fifth faster on a 512x512 search.
    return (k1a < k1b) | ((k1a == k1b) & ((k2a < k2b) | ((k2a == k2b) & (ca < cb))))


@array_helper
def push(heap, size, k1, k2, cell):
    """Insert an entry; returns the new size."""
    slot = size
    while slot > 0:
        parent = (slot - 1) >> 1
        if not _before(k1, k2, cell, heap[parent, 0], heap[parent, 1], heap[parent, 2]):
            break
        heap[slot, 0], heap[slot, 1], heap[slot, 2] = heap[parent, 0], heap[parent, 1], heap[parent, 2]
        slot = parent
    heap[slot, 0], heap[slot, 1], heap[slot, 2] = k1, k2, cell
    return size + 1


@array_helper
def pop(heap, size):
    """Remove the first entry; returns (cell, new size). The heap must not be empty."""
    top = heap[0, 2]
    size -= 1
    k1, k2, cell = heap[size, 0], heap[size, 1], heap[size, 2]
    slot = 0
    child = 1
    while child < size:
        right = child + 1
        child += np.int64((right < size) & _before(heap[right, 0], heap[right, 1], heap[right, 2],
                                                   heap[child, 0], heap[child, 1], heap[child, 2]))  # fmt: skip
        if not _before(heap[child, 0], heap[child, 1], heap[child, 2], k1, k2, cell):
            break
        heap[slot, 0], heap[slot, 1], heap[slot, 2] = heap[child, 0], heap[child, 1], heap[child, 2]
        slot = child
        child = 2 * slot + 1
    heap[slot, 0], heap[slot, 1], heap[slot, 2] = k1, k2, cell  # with an emptied heap this writes the free slot 0
    return top, size


def allocate(capacity: int) -> np.ndarray:
    """An empty heap of ``capacity`` entries."""
    return np.empty((capacity, 3), np.int64)


def grown(heap: np.ndarray, size: int) -> np.ndarray:
    """A copy of the heap with twice the capacity, its first ``size`` entries kept."""
    bigger = allocate(2 * len(heap))
    bigger[:size] = heap[:size]
    return bigger
