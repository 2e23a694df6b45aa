"""Compiled D* Lite (Koenig & Likhachev, AAAI 2002, the optimized version) on exact integer costs.

The search runs backward from the goal over the padded flat map of
:func:`terrain.moves.padded_cost`.  Per cell the caller owns ``g`` and ``rhs``
(int64, ``UNREACHED`` = infinity), the queue keys ``key1``/``key2`` and the
indexed heap ``heap``/``position`` of :mod:`.heap`.  A queued cell's key is

    (min(g, rhs) + h(start, cell) + km,  min(g, rhs))

with the octile heuristic ``h`` in the same integer units as the moves and
``km`` the heuristic distance the rover has covered since the keys were made.
Every term is an exact integer: keys that are equal in exact arithmetic are
equal here, which is what keeps the stopping test of :func:`compute_shortest_path`
right on sqrt(2) grids (floating-point keys stop it early).

Moves are symmetric (same rule, same weight both ways), so a cell's
predecessors are its successors: the legal moves out of it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import array_helper, edge_weight, padded_move_allowed

from .heap import pop, push_or_update, remove
from .search import OUT_OF_BUDGET, UNREACHED, octile

#: compute_shortest_path finished: the start's cost-to-go is exact (OUT_OF_BUDGET otherwise).
DONE = 0


@njit(cache=True)
def heuristic(a, b, width, unit_orth, unit_diag):
    """Octile distance between padded cells a and b, in integer cost units."""
    ar = a // width
    br = b // width
    return octile(ar, a - ar * width, br, b - br * width, unit_orth, unit_diag)


@njit(cache=True)
def _less(a1, a2, b1, b2):
    return a1 < b1 or (a1 == b1 and a2 < b2)


@array_helper
def _key(g, rhs, s, start, km, width, unit_orth, unit_diag):
    best = min(g[s], rhs[s])
    if best == UNREACHED:
        return UNREACHED, UNREACHED
    return best + heuristic(start, s, width, unit_orth, unit_diag) + km, best


@array_helper
def move_weight(padded, offsets, scale, u, action):
    """Integer cost of the move ``action`` out of u, or UNREACHED when the rule forbids it."""
    if not np.isfinite(padded[u]) or not padded_move_allowed(padded, u, action, offsets):
        return UNREACHED
    return edge_weight(padded[u], padded[u + offsets[action]], action, scale)


@array_helper
def lookahead(padded, offsets, scale, g, s):
    """rhs by its definition: the cheapest legal move out of s plus the g of where it lands."""
    best = UNREACHED
    for action in range(8):
        weight = move_weight(padded, offsets, scale, s, action)
        v = s + offsets[action]
        if weight != UNREACHED and g[v] != UNREACHED and g[v] + weight < best:
            best = g[v] + weight
    return best


@njit(cache=True)
def update_vertex(g, rhs, key1, key2, heap, position, size, s, start, km, width, unit_orth, unit_diag):
    """Queue s with a fresh key when it is inconsistent (g != rhs), drop it otherwise."""
    if g[s] != rhs[s]:
        new1, new2 = _key(g, rhs, s, start, km, width, unit_orth, unit_diag)
        if position[s] >= 0 and key1[s] == new1 and key2[s] == new2:
            return size  # queued already, with this very key
        key1[s] = new1
        key2[s] = new2
        return push_or_update(heap, position, key1, key2, size, s)
    return remove(heap, position, key1, key2, size, s)


@njit(cache=True)
def compute_shortest_path(
    padded, offsets, scale, unit_orth, unit_diag, goal, start, km, g, rhs, key1, key2, heap, position, size, max_expansions
):
    """Process queued cells until the start's cost-to-go is exact or the budget ends.

    Returns (outcome, heap size, expansions) with outcome DONE or
    OUT_OF_BUDGET; every pop counts as an expansion, re-keyed ones included.
    The state stays consistent either way, so a later call resumes the work.
    """
    width = offsets[1]
    expansions = 0
    while size > 0:
        top = heap[0]
        start1, start2 = _key(g, rhs, start, start, km, width, unit_orth, unit_diag)
        if not (_less(key1[top], key2[top], start1, start2) or rhs[start] > g[start]):
            break
        if expansions >= max_expansions:
            return OUT_OF_BUDGET, size, expansions
        expansions += 1
        new1, new2 = _key(g, rhs, top, start, km, width, unit_orth, unit_diag)
        if _less(key1[top], key2[top], new1, new2):  # the key was a stale lower bound
            key1[top] = new1
            key2[top] = new2
            size = push_or_update(heap, position, key1, key2, size, top)
        elif g[top] > rhs[top]:  # overconsistent: settle it and relax its neighbours
            g[top] = rhs[top]
            _, size = pop(heap, position, key1, key2, size)
            for action in range(8):
                weight = move_weight(padded, offsets, scale, top, action)
                if weight == UNREACHED:
                    continue
                s = top + offsets[action]
                if s != goal and g[top] + weight < rhs[s]:
                    rhs[s] = g[top] + weight
                size = update_vertex(g, rhs, key1, key2, heap, position, size, s, start, km, width, unit_orth, unit_diag)
        else:  # underconsistent: forget its g, and fix the neighbours that relied on it
            g_old = g[top]
            g[top] = UNREACHED
            for action in range(8):
                weight = move_weight(padded, offsets, scale, top, action)
                if weight == UNREACHED:
                    continue
                s = top + offsets[action]
                if s != goal and rhs[s] == g_old + weight:
                    rhs[s] = lookahead(padded, offsets, scale, g, s)
                size = update_vertex(g, rhs, key1, key2, heap, position, size, s, start, km, width, unit_orth, unit_diag)
            size = update_vertex(g, rhs, key1, key2, heap, position, size, top, start, km, width, unit_orth, unit_diag)
    return DONE, size, expansions


@njit(cache=True)
def apply_cell_changes(
    padded, offsets, scale, unit_orth, unit_diag, goal, start, km, g, rhs, key1, key2, heap, position, size, cells, costs, mark
):
    """Write new costs into ``padded`` and repair rhs for every move they change.

    A cell's cost enters the moves into and out of it, and its being free
    enters the diagonal moves between its orthogonal neighbours (no corner
    cutting), so every move starting in the 3x3 block around a changed cell is
    compared before and after.  ``mark`` is all False on entry and on return.
    Returns (cells whose cost really changed, heap size).
    """
    width = offsets[1]
    affected = np.empty(9 * len(cells), dtype=np.int64)
    count = 0
    changed = 0
    for i in range(len(cells)):
        if padded[cells[i]] == costs[i]:
            continue
        changed += 1
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                u = cells[i] + dr * width + dc
                if not mark[u]:
                    mark[u] = True
                    affected[count] = u
                    count += 1
    before = np.empty((count, 8), dtype=np.int64)
    for k in range(count):
        for action in range(8):
            before[k, action] = move_weight(padded, offsets, scale, affected[k], action)
    for i in range(len(cells)):
        padded[cells[i]] = costs[i]
    for k in range(count):
        u = affected[k]
        mark[u] = False
        if u == goal:
            continue
        recompute = False
        for action in range(8):
            old = before[k, action]
            new = move_weight(padded, offsets, scale, u, action)
            v = u + offsets[action]
            if new == old or g[v] == UNREACHED:
                continue
            if new < old:  # cheaper, or newly legal
                if g[v] + new < rhs[u]:
                    rhs[u] = g[v] + new
            elif rhs[u] == g[v] + old:  # dearer or gone, and rhs relied on it
                recompute = True
        if recompute:
            rhs[u] = lookahead(padded, offsets, scale, g, u)
        size = update_vertex(g, rhs, key1, key2, heap, position, size, u, start, km, width, unit_orth, unit_diag)
    return changed, size


@njit(cache=True)
def rekey(unit_orth, unit_diag, width, start, g, rhs, key1, key2, heap, position, size):
    """Give every queued cell its exact key for ``start`` with km = 0 and rebuild the heap."""
    queued = heap[:size].copy()
    for cell in queued:
        position[cell] = -1
    size = 0
    for cell in queued:
        key1[cell], key2[cell] = _key(g, rhs, cell, start, 0, width, unit_orth, unit_diag)
        size = push_or_update(heap, position, key1, key2, size, cell)
    return size


@njit(cache=True)
def greedy_path(padded, offsets, scale, g, start, goal):
    """(row, col) cells from start to goal, each step the move minimising weight + g.

    Returns (path, integer cost); the path is empty when the walk gets stuck
    or grows longer than the map has cells (an inconsistent state).
    """
    width = offsets[1]
    cells = np.empty(64, dtype=np.int64)
    cells[0] = start
    n = 1
    total = 0
    u = start
    while u != goal:
        if n >= len(padded):
            return np.empty((0, 2), dtype=np.int64), UNREACHED
        best = UNREACHED
        best_action = -1
        for action in range(8):
            weight = move_weight(padded, offsets, scale, u, action)
            v = u + offsets[action]
            if weight != UNREACHED and g[v] != UNREACHED and g[v] + weight < best:
                best = g[v] + weight
                best_action = action
        if best_action < 0:
            return np.empty((0, 2), dtype=np.int64), UNREACHED
        v = u + offsets[best_action]
        total += move_weight(padded, offsets, scale, u, best_action)
        if n == len(cells):
            longer = np.empty(2 * n, dtype=np.int64)
            longer[:n] = cells
            cells = longer
        cells[n] = v
        n += 1
        u = v
    path = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        path[i, 0] = cells[i] // width - 1
        path[i, 1] = cells[i] % width - 1
    return path, total
