"""Exact-enough geometry between continuous waypoints and obstacle squares.

Cell (r, c) is the closed square [c, c+1] x [r, r+1] in (x, y); its centre is
(c + 0.5, r + 0.5).  A segment is blocked when it touches any obstacle square,
even at a single corner point, or leaves the map.  Touching is decided with a
tolerance of ``TOUCH_EPS`` cell widths, on the safe side: a segment that passes
within 1e-9 of an obstacle corner counts as touching it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TOUCH_EPS = 1e-9


def cell_centre(cell: tuple[int, int]) -> tuple[float, float]:
    """(x, y) of a cell's centre."""
    return cell[1] + 0.5, cell[0] + 0.5


@njit(cache=True)
def segment_blocked(cost: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> bool:
    """True if the segment (x0, y0)-(x1, y1) touches an obstacle square or leaves the map.

    Walks the unit-wide column strips the segment spans; in each strip the
    segment covers a y-interval, and every cell whose closed square meets that
    interval is tested.
    """
    h, w = cost.shape
    eps = TOUCH_EPS
    xmin = min(x0, x1)
    xmax = max(x0, x1)
    if xmin < -eps or xmax > w + eps or min(y0, y1) < -eps or max(y0, y1) > h + eps:
        return True
    first_col = max(0, math.ceil(xmin - eps) - 1)
    last_col = min(w - 1, math.floor(xmax + eps))
    dx = x1 - x0
    for col in range(first_col, last_col + 1):
        lo = max(xmin, float(col))
        hi = min(xmax, float(col + 1))
        if dx == 0.0:
            ya = y0
            yb = y1
        else:
            ya = y0 + (y1 - y0) * (lo - x0) / dx
            yb = y0 + (y1 - y0) * (hi - x0) / dx
        ylo = min(ya, yb)
        yhi = max(ya, yb)
        first_row = max(0, math.ceil(ylo - eps) - 1)
        last_row = min(h - 1, math.floor(yhi + eps))
        for row in range(first_row, last_row + 1):
            if not np.isfinite(cost[row, col]):
                return True
    return False


def polyline_blocked(cost: np.ndarray, waypoints: np.ndarray) -> int:
    """Index of the first blocked segment of an (n, 2) (x, y) polyline, or -1."""
    points = np.asarray(waypoints, dtype=np.float64)
    for i in range(len(points) - 1):
        if segment_blocked(cost, points[i, 0], points[i, 1], points[i + 1, 0], points[i + 1, 1]):
            return i
    return -1


def polyline_length(waypoints: np.ndarray) -> float:
    """Euclidean length of an (n, 2) polyline in cell widths."""
    points = np.asarray(waypoints, dtype=np.float64)
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T))) if len(points) > 1 else 0.0
