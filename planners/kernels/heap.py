"""An indexed binary min-heap of cells, compiled with numba.

The heap stores cell indices; their priorities live in two per-cell integer
arrays ``key1`` and ``key2`` compared lexicographically, with the cell index as
the last tie-break, so the pop order is a total order and fully deterministic.
``position[cell]`` is the cell's slot in the heap, or -1 when it is not queued;
that is what lets D* Lite update or remove an arbitrary cell.

Functions take the arrays explicitly and return the new heap size.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _before(key1: np.ndarray, key2: np.ndarray, a: int, b: int) -> bool:
    if key1[a] != key1[b]:
        return key1[a] < key1[b]
    if key2[a] != key2[b]:
        return key2[a] < key2[b]
    return a < b


@njit(cache=True)
def _sift_up(heap, position, key1, key2, slot):
    cell = heap[slot]
    while slot > 0:
        parent = (slot - 1) >> 1
        other = heap[parent]
        if not _before(key1, key2, cell, other):
            break
        heap[slot] = other
        position[other] = slot
        slot = parent
    heap[slot] = cell
    position[cell] = slot


@njit(cache=True)
def _sift_down(heap, position, key1, key2, size, slot):
    cell = heap[slot]
    while True:
        child = 2 * slot + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _before(key1, key2, heap[right], heap[child]):
            child = right
        other = heap[child]
        if not _before(key1, key2, other, cell):
            break
        heap[slot] = other
        position[other] = slot
        slot = child
    heap[slot] = cell
    position[cell] = slot


@njit(cache=True)
def push_or_update(heap, position, key1, key2, size, cell):
    """Queue ``cell`` with its current keys, or restore order after they changed."""
    slot = position[cell]
    if slot < 0:
        heap[size] = cell
        position[cell] = size
        _sift_up(heap, position, key1, key2, size)
        return size + 1
    _sift_up(heap, position, key1, key2, slot)
    _sift_down(heap, position, key1, key2, size, position[cell])
    return size


@njit(cache=True)
def pop(heap, position, key1, key2, size):
    """Remove the first cell; returns (cell, new size). The heap must not be empty."""
    top = heap[0]
    position[top] = -1
    size -= 1
    if size > 0:
        heap[0] = heap[size]
        position[heap[0]] = 0
        _sift_down(heap, position, key1, key2, size, 0)
    return top, size


@njit(cache=True)
def remove(heap, position, key1, key2, size, cell):
    """Take ``cell`` out of the heap if it is queued; returns the new size."""
    slot = position[cell]
    if slot < 0:
        return size
    position[cell] = -1
    size -= 1
    if slot < size:
        last = heap[size]
        heap[slot] = last
        position[last] = slot
        _sift_up(heap, position, key1, key2, slot)
        _sift_down(heap, position, key1, key2, size, position[last])
    return size
