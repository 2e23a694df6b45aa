"""Compiled Theta* (Nash, Daniel, Koenig & Felner, AAAI 2007) and the cost of a straight segment.

A segment's cost is the line integral of the cell cost along it: the length
of the segment inside each cell times that cell's cost.  For a move between
neighbouring cell centres this is exactly the move rule's
``length * (cost[u] + cost[v]) / 2`` (half the segment lies in each cell), so
an 8-connected path costs the same under both definitions, and on a uniform
map the cost is the Euclidean length times the cell cost.

Search costs are fixed-point integers, as in the other kernels: a segment
costs ``round(scale * integral)``, a grid move its :func:`edge_weight`.
Cells are flat indices ``r * w + c`` of the (h, w) cost map.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from terrain.geometry import segment_blocked
from terrain.moves import DELTA_COL, DELTA_ROW, array_helper, edge_weight, move_allowed

from .heap import pop, push_or_update
from .search import EXHAUSTED, FOUND, OUT_OF_BUDGET

#: Fixed-point units by which rounding alone can make a straight segment look
#: dearer than the two moves it replaces (three roundings of at most 1/2 each):
#: without it a point exactly on the segment would become a needless waypoint.
ROUNDING_SLACK = 2


@array_helper
def segment_cost(cost, x0, y0, x1, y1):
    """Line integral of ``cost`` along (x0, y0)-(x1, y1), for end points inside cells.

    Walks the cells the segment crosses in order (a grid traversal in the
    parameter t of the segment); where it passes exactly through a corner the
    two side cells get no length, as they meet the segment in one point.
    """
    dx = x1 - x0
    dy = y1 - y0
    length = math.hypot(dx, dy)
    if length == 0.0:
        return 0.0
    col = int(math.floor(x0))
    row = int(math.floor(y0))
    step_col = 1 if dx > 0 else -1
    step_row = 1 if dy > 0 else -1
    # t at which the segment first crosses a column (row) boundary, and between crossings
    next_col = (col + (1 if dx > 0 else 0) - x0) / dx if dx != 0 else math.inf
    next_row = (row + (1 if dy > 0 else 0) - y0) / dy if dy != 0 else math.inf
    every_col = 1.0 / abs(dx) if dx != 0 else math.inf
    every_row = 1.0 / abs(dy) if dy != 0 else math.inf
    t = 0.0
    total = 0.0
    while True:
        end = min(next_col, next_row, 1.0)
        if end > t:
            total += (end - t) * cost[row, col]
            t = end
        if end >= 1.0:
            break
        if next_col < next_row:
            col += step_col
            next_col += every_col
        elif next_row < next_col:
            row += step_row
            next_row += every_row
        else:
            col += step_col
            row += step_row
            next_col += every_col
            next_row += every_row
    return total * length


@array_helper
def _centre_cost(cost, a, b, width):
    ar = a // width
    br = b // width
    return segment_cost(cost, a - ar * width + 0.5, ar + 0.5, b - br * width + 0.5, br + 0.5)


@njit(cache=True)
def _sees(cost, a, b, width):
    ar = a // width
    br = b // width
    return not segment_blocked(cost, a - ar * width + 0.5, ar + 0.5, b - br * width + 0.5, br + 0.5)


@njit(cache=True)
def euclidean_bound(r, c, goal_r, goal_c, unit):
    """Straight-line distance times the cheapest cell cost, rounded down: admissible and consistent."""
    return np.int64(unit * math.hypot(r - goal_r, c - goal_c))


@njit(cache=True)
def theta_expand(cost, scale, goal, unit, g, f, neg_g, parent, closed, heap, position, size, max_expansions):
    """Run Theta* until the goal is popped, the queue empties or the budget ends.

    Returns (outcome, heap size, expansions) with outcome FOUND, EXHAUSTED or
    OUT_OF_BUDGET.  A neighbour v of the expanded cell u takes u's parent as
    its own when that parent sees v and the straight segment is no dearer
    than going through u, up to ROUNDING_SLACK (always true on a uniform
    map); otherwise it takes u.
    Ties in f go to the larger g, then to the lower cell index.
    """
    w = cost.shape[1]
    goal_r = goal // w
    goal_c = goal - goal_r * w
    expansions = 0
    while size > 0:
        if expansions >= max_expansions:
            return OUT_OF_BUDGET, size, expansions
        u, size = pop(heap, position, f, neg_g, size)
        if u == goal:
            return FOUND, size, expansions
        closed[u] = True
        expansions += 1
        r = u // w
        c = u - r * w
        p = parent[u]
        for action in range(8):
            if not move_allowed(cost, r, c, action):
                continue
            nr = r + DELTA_ROW[action]
            nc = c + DELTA_COL[action]
            v = nr * w + nc
            if closed[v]:
                continue
            candidate = g[u] + edge_weight(cost[r, c], cost[nr, nc], action, scale)
            via = u
            if p != u and _sees(cost, p, v, w):
                straight = g[p] + np.int64(scale * _centre_cost(cost, p, v, w) + 0.5)
                if straight <= candidate + ROUNDING_SLACK:
                    candidate = straight
                    via = p
            if candidate < g[v]:
                g[v] = candidate
                neg_g[v] = -candidate
                f[v] = candidate + euclidean_bound(nr, nc, goal_r, goal_c, unit)
                parent[v] = via
                size = push_or_update(heap, position, f, neg_g, size, v)
    return EXHAUSTED, size, expansions


@njit(cache=True)
def polyline_cost(cost, points):
    """Sum of :func:`segment_cost` over an (n, 2) polyline of (x, y) points."""
    total = 0.0
    for i in range(len(points) - 1):
        total += segment_cost(cost, points[i, 0], points[i, 1], points[i + 1, 0], points[i + 1, 1])
    return total
