"""Compiled tests of continuous points and segments against the grid, for any-angle planners.

Cell (r, c) is the closed square [c, c+1] x [r, r+1]; the exact
segment-versus-obstacle test lives in :mod:`terrain.geometry`.  Here: the
clearance of a single point, and the cost of a segment as the line integral
of the cell-cost field, which on a centre-to-centre 8-connected move equals
the move rule's cost (half the length in each cell, or the average of the two
cells for a segment running along the shared edge).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from terrain.geometry import polyline_length, segment_blocked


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


@njit(cache=True)
def _cost_at(cost: np.ndarray, x: float, y: float, on_vertical_line: bool, on_horizontal_line: bool) -> float:
    """Cost of the cell containing (x, y); the mean of the two cells when the point runs along their shared edge."""
    h, w = cost.shape
    col = min(w - 1, max(0, int(math.floor(x))))
    row = min(h - 1, max(0, int(math.floor(y))))
    if on_vertical_line and 0 < x < w:
        return 0.5 * (cost[row, int(x) - 1] + cost[row, int(x)])
    if on_horizontal_line and 0 < y < h:
        return 0.5 * (cost[int(y) - 1, col] + cost[int(y), col])
    return cost[row, col]


@njit(cache=True)
def _next_line(origin: float, delta: float) -> float:
    """Parameter t at which the segment first crosses a grid line after ``origin`` (inf if it never does)."""
    if delta > 0.0:
        return (math.floor(origin) + 1.0 - origin) / delta
    if delta < 0.0:
        return (math.ceil(origin) - 1.0 - origin) / delta
    return math.inf


@njit(cache=True)
def segment_cost(cost: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> float:
    """Line integral of the cell cost along the segment: the length inside each cell times its cost.

    Walks the cells in order (no allocation); each piece's cell is read at the
    piece's midpoint, which is robust to rounding at the crossings.
    """
    dx = x1 - x0
    dy = y1 - y0
    length = math.hypot(dx, dy)
    if length == 0.0:
        return 0.0
    vertical = dx == 0.0 and x0 == math.floor(x0)
    horizontal = dy == 0.0 and y0 == math.floor(y0)
    next_x = _next_line(x0, dx)
    next_y = _next_line(y0, dy)
    step_x = math.inf if dx == 0.0 else 1.0 / abs(dx)
    step_y = math.inf if dy == 0.0 else 1.0 / abs(dy)
    t = 0.0
    total = 0.0
    while t < 1.0:
        t_next = min(next_x, next_y, 1.0)
        if t_next > t:
            middle = 0.5 * (t + t_next)
            total += (t_next - t) * _cost_at(cost, x0 + dx * middle, y0 + dy * middle, vertical, horizontal)
        if next_x <= t_next:
            next_x += step_x
        if next_y <= t_next:
            next_y += step_y
        t = t_next
    return total * length


def polyline_cost(cost: np.ndarray, waypoints: np.ndarray) -> float:
    """Cost of an (n, 2) (x, y) polyline: on a uniform map its length times the cell cost, else the line integral."""
    points = np.asarray(waypoints, dtype=np.float64)
    free = cost[np.isfinite(cost)]
    if free.min() == free.max():
        return polyline_length(points) * float(free[0])
    return float(sum(segment_cost(cost, *points[i], *points[i + 1]) for i in range(len(points) - 1)))
