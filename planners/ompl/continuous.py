"""Compiled tests of continuous points and motions against the grid, for the sampling planners.

Cell (r, c) is the closed square [c, c+1] x [r, r+1]; the exact
segment-versus-obstacle test and the cost of a segment live in
:mod:`terrain.geometry`.  Here: the clearance of a single point, and of a
motion between two points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from terrain.geometry import segment_blocked


@njit(cache=True)
def point_clear(cost: np.ndarray, x: float, y: float, margin: float) -> bool:
    """True if (x, y) is at least ``margin`` inside the map and farther than ``margin`` from every obstacle square."""
    h, w = cost.shape
    if x < margin or y < margin or x > w - margin or y > h - margin:
        return False
    first_col = max(0, int(math.floor(x - margin)) - 1)
    last_col = min(w - 1, int(math.floor(x + margin)))
    first_row = max(0, int(math.floor(y - margin)) - 1)
    last_row = min(h - 1, int(math.floor(y + margin)))
    limit = margin * margin
    for row in range(first_row, last_row + 1):
        for col in range(first_col, last_col + 1):
            if np.isfinite(cost[row, col]):
                continue
            dx = max(col - x, 0.0, x - (col + 1))
            dy = max(row - y, 0.0, y - (row + 1))
            if dx * dx + dy * dy <= limit:
                return False
    return True


@njit(cache=True)
def motion_clear(cost: np.ndarray, x0: float, y0: float, x1: float, y1: float, margin: float) -> bool:
    """True if both end points are clear by ``margin`` and the segment touches no obstacle square (exact test)."""
    return point_clear(cost, x1, y1, margin) and point_clear(cost, x0, y0, margin) and not segment_blocked(cost, x0, y0, x1, y1)
