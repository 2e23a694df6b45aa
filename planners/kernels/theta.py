"""Compiled Theta* (Nash, Daniel, Koenig & Felner, AAAI 2007).

A segment costs its line integral of the cell cost
(:func:`terrain.geometry.segment_cost`), which between neighbouring cell
centres equals the move rule, so an 8-connected path costs the same under
both definitions, and on a uniform map the cost is the Euclidean length
times the cell cost.

Search costs are fixed-point integers, as in the other kernels: a segment
costs ``round(scale * integral)``, a grid move its :func:`edge_weight`.
Cells are flat indices ``r * w + c`` of the (h, w) cost map.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from terrain.geometry import segment_blocked, segment_cost
from terrain.moves import DELTA_COL, DELTA_ROW, array_helper, edge_weight, move_allowed

from .heap import pop, push_or_update
from .search import EXHAUSTED, FOUND, OUT_OF_BUDGET

#: Fixed-point units by which rounding alone can make a straight segment look
#: dearer than the two moves it replaces (three roundings of at most 1/2 each):
#: without it a point exactly on the segment would become a needless waypoint.
ROUNDING_SLACK = 2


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
