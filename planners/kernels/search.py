"""Compiled Dijkstra and A* over the move rule, on exact integer costs.

Both kernels are resumable: the caller owns every array, and a call expands
at most ``max_expansions`` cells before returning, so a wall-time budget is
checked between calls without any clock inside compiled code.  Cells are
flat indices ``r * w + c``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import DELTA_COL, DELTA_ROW, edge_weight, move_allowed

from .heap import pop, push_or_update

UNREACHED = np.iinfo(np.int64).max

FOUND = 0
EXHAUSTED = 1
OUT_OF_BUDGET = 2


@njit(cache=True)
def dijkstra_expand(cost, scale, dist, closed, tie, heap, position, size, max_expansions):
    """Settle up to ``max_expansions`` cells; returns (heap size, expansions).

    Moves are symmetric, so a search from the goal yields every cell's
    cost-to-go.
    """
    w = cost.shape[1]
    expansions = 0
    while size > 0 and expansions < max_expansions:
        u, size = pop(heap, position, dist, tie, size)
        closed[u] = True
        expansions += 1
        r = u // w
        c = u - r * w
        for action in range(8):
            if not move_allowed(cost, r, c, action):
                continue
            nr = r + DELTA_ROW[action]
            nc = c + DELTA_COL[action]
            v = nr * w + nc
            if closed[v]:
                continue
            candidate = dist[u] + edge_weight(cost[r, c], cost[nr, nc], action, scale)
            if candidate < dist[v]:
                dist[v] = candidate
                size = push_or_update(heap, position, dist, tie, size, v)
    return size, expansions


@njit(cache=True, inline="always")
def octile(r, c, goal_r, goal_c, unit_orth, unit_diag):
    """Octile distance in integer cost units: consistent with :func:`edge_weight`."""
    dr = abs(r - goal_r)
    dc = abs(c - goal_c)
    if dr < dc:
        return unit_orth * (dc - dr) + unit_diag * dr
    return unit_orth * (dr - dc) + unit_diag * dc


@njit(cache=True)
def astar_expand(cost, scale, goal, unit_orth, unit_diag, g, f, neg_g, parent, closed, heap, position, size, max_expansions):
    """Run A* until the goal is popped, the queue empties or the budget ends.

    Returns (outcome, heap size, expansions) with outcome FOUND, EXHAUSTED or
    OUT_OF_BUDGET.  Ties in f go to the larger g (the deeper cell), then to
    the lower cell index.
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
        for action in range(8):
            if not move_allowed(cost, r, c, action):
                continue
            nr = r + DELTA_ROW[action]
            nc = c + DELTA_COL[action]
            v = nr * w + nc
            if closed[v]:
                continue
            candidate = g[u] + edge_weight(cost[r, c], cost[nr, nc], action, scale)
            if candidate < g[v]:
                g[v] = candidate
                neg_g[v] = -candidate
                f[v] = candidate + octile(nr, nc, goal_r, goal_c, unit_orth, unit_diag)
                parent[v] = u
                size = push_or_update(heap, position, f, neg_g, size, v)
    return EXHAUSTED, size, expansions


@njit(cache=True)
def trace_parents(parent, start, goal, width):
    """Cells from ``start`` to ``goal`` following ``parent`` links back from the goal."""
    length = 1
    cell = goal
    while cell != start:
        cell = parent[cell]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    cell = goal
    for i in range(length - 1, -1, -1):
        path[i, 0] = cell // width
        path[i, 1] = cell - (cell // width) * width
        if i > 0:
            cell = parent[cell]
    return path


@njit(cache=True)
def optimal_action_masks(cost, scale, dist):
    """8-bit mask per cell: bit a is set when action a starts an optimal path.

    A move u -> v is optimal exactly when dist[u] == weight(u, v) + dist[v];
    every tied action is kept.  Goal and unreachable cells get 0.
    """
    h, w = cost.shape
    masks = np.zeros((h, w), dtype=np.uint8)
    for r in range(h):
        for c in range(w):
            u = r * w + c
            if dist[u] == UNREACHED or dist[u] == 0 or not np.isfinite(cost[r, c]):
                continue
            for action in range(8):
                if not move_allowed(cost, r, c, action):
                    continue
                nr = r + DELTA_ROW[action]
                nc = c + DELTA_COL[action]
                v = nr * w + nc
                if dist[v] != UNREACHED and dist[v] + edge_weight(cost[r, c], cost[nr, nc], action, scale) == dist[u]:
                    masks[r, c] |= np.uint8(1 << action)
    return masks


@njit(cache=True, inline="always")
def _lowest_bit(mask):
    action = 0
    while not (mask >> action) & 1:
        action += 1
    return action


@njit(cache=True)
def follow_actions(masks, start_r, start_c):
    """Cells visited by taking the lowest-index optimal action from the start.

    Stops at the first cell whose mask is empty (the goal, for a reachable
    start).  Each optimal move strictly lowers the cost-to-go, so the walk ends.
    """
    n = 1
    r = start_r
    c = start_c
    while masks[r, c] != 0:
        action = _lowest_bit(masks[r, c])
        r += DELTA_ROW[action]
        c += DELTA_COL[action]
        n += 1
    path = np.empty((n, 2), dtype=np.int64)
    r = start_r
    c = start_c
    for i in range(n):
        path[i, 0] = r
        path[i, 1] = c
        if i + 1 < n:
            action = _lowest_bit(masks[r, c])
            r += DELTA_ROW[action]
            c += DELTA_COL[action]
    return path
