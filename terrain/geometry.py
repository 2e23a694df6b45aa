"""Exact-enough geometry between continuous waypoints and obstacle squares.

Cell (r, c) is the closed square [c, c+1] x [r, r+1] in (x, y); its centre is
(c + 0.5, r + 0.5).  A segment is blocked when it touches any obstacle square,
even at a single corner point, or leaves the map.  Touching is decided with a
tolerance of ``TOUCH_EPS`` cell widths, on the safe side: a segment that passes
within 1e-9 of an obstacle corner counts as touching it.

A segment's *cost* is the line integral of the cell cost along it: the
length inside each cell times that cell's cost, the mean of the two cells for
a piece running along their shared edge.  Between neighbouring cell centres
this is exactly the move rule's ``length * (cost[u] + cost[v]) / 2`` (half the
segment in each cell), so Theta*, the OMPL planners and the grid planners
price a path the same way.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .moves import array_helper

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


@array_helper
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


@array_helper
def segment_cost(cost: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> float:
    """Line integral of the cell cost along the segment (x0, y0)-(x1, y1), end points anywhere on the map.

    Walks the cells in order without allocating; each piece's cell is read at
    the piece's midpoint, which is robust to rounding at the crossings, to end
    points on grid lines or on the map's border, and to passing exactly
    through a corner (the two side cells meet the segment in one point only).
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


@njit(cache=True)
def polyline_cost_kernel(cost: np.ndarray, points: np.ndarray) -> float:
    """:func:`polyline_cost` in compiled code, for kernels that cost many polylines."""
    total = 0.0
    for i in range(len(points) - 1):
        total += segment_cost(cost, points[i, 0], points[i, 1], points[i + 1, 0], points[i + 1, 1])
    return total


def polyline_cost(cost: np.ndarray, waypoints: np.ndarray) -> float:
    """Sum of :func:`segment_cost` over an (n, 2) polyline of (x, y) points."""
    return float(polyline_cost_kernel(cost, np.ascontiguousarray(waypoints, dtype=np.float64).reshape(-1, 2)))
