"""Compiled Dijkstra and A* over the move rule, on exact integer costs.

Both kernels are resumable: the caller owns every array, and a call expands
at most ``max_expansions`` cells before returning, so a wall-time budget is
checked between calls without any clock inside compiled code.  Cells are
indices into the padded flat map of :func:`terrain.moves.padded_cost`, so no
move needs a bounds check.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import DELTA_COL, DELTA_ROW, array_helper, edge_weight, padded_move_allowed, pairwise_sum, step_cost

from .frontier import pop, push

UNREACHED = np.iinfo(np.int64).max

FOUND = 0
EXHAUSTED = 1
OUT_OF_BUDGET = 2
NEED_SPACE = 3  # the heap arrays are full: grow them and call again

#: Entries one expansion may push (one per action).
_MAX_PUSHES = 8

#: Per diagonal action, the bits (1 << straight action) of the two cells beside it, which must be free.
DIAGONAL_SIDES = np.array([0, 0, 0, 0, 0b0011, 0b1001, 0b0110, 0b1100], dtype=np.int64)


@njit(cache=True)
def dijkstra_expand(padded, offsets, scale, dist, closed, heap, size, max_expansions):
    """Settle cells in cost order; returns (outcome, heap size, expansions).

    The outcome is EXHAUSTED once every reachable cell is settled.  Moves are
    symmetric, so a search from the goal yields every cell's cost-to-go.
    """
    expansions = 0
    while size > 0:
        if closed[heap[0, 2]]:
            # A stale copy (the cell was settled at a lower cost), dropped before the budget test:
            # a search with only stale copies left is complete.
            _, size = pop(heap, size)
            continue
        if expansions >= max_expansions:
            return OUT_OF_BUDGET, size, expansions
        if size + _MAX_PUSHES > len(heap):
            return NEED_SPACE, size, expansions
        u, size = pop(heap, size)
        closed[u] = True
        expansions += 1
        for action in range(8):
            if not padded_move_allowed(padded, u, action, offsets):
                continue
            v = u + offsets[action]
            if closed[v]:
                continue
            candidate = dist[u] + edge_weight(padded[u], padded[v], action, scale)
            if candidate < dist[v]:
                dist[v] = candidate
                size = push(heap, size, candidate, 0, v)
    return EXHAUSTED, size, expansions


#: Cell states of :func:`two_queue_expand`'s map.
BLOCKED, OPEN, SETTLED = 0, 1, 2


@njit(cache=True)
def two_queue_expand(state, offsets, unit_orth, unit_diag, dist, masks, straight, diagonal, ends, max_expansions):
    """:func:`dijkstra_expand` for a uniform map, with two FIFO queues instead of a heap.

    A uniform map has two move costs, so a cell enters ``straight`` at its
    parent's cost + unit_orth and ``diagonal`` at + unit_diag.  Parents are
    settled in cost order, so each queue is sorted by construction and the
    cheaper of the two heads is the next cell to settle: an exact Dijkstra on
    integer costs, each push and pop O(1).  A head's cost is read from
    ``dist`` (its best cost through either queue); a settled head is a stale
    copy and is dropped.  A cell enters each queue at most once (a later push
    through the same queue cannot be cheaper), so each queue needs one slot
    per cell.  ``state`` is the padded map as BLOCKED / OPEN / SETTLED bytes
    (one small array instead of the float map and a closed array: fewer cache
    misses).  ``ends`` holds (straight head, straight tail, diagonal head,
    diagonal tail) and is updated in place, so the search resumes where a
    budget stopped it.  Returns (outcome, expansions).

    A cell's optimal actions lead to neighbours settled before it (their
    cost is lower), so its :func:`optimal_action_masks` bits are known when
    it is settled, from the costs the relaxation reads anyway: they are
    written to ``masks`` (padded layout) then, not in a second pass.
    """
    head_s, tail_s, head_d, tail_d = ends[0], ends[1], ends[2], ends[3]
    expansions = 0
    outcome = EXHAUSTED
    while True:
        while head_s < tail_s and state[straight[head_s]] == SETTLED:
            head_s += 1
        while head_d < tail_d and state[diagonal[head_d]] == SETTLED:
            head_d += 1
        if head_s == tail_s and head_d == tail_d:
            break
        if expansions >= max_expansions:
            outcome = OUT_OF_BUDGET
            break
        if head_d == tail_d or (head_s < tail_s and dist[straight[head_s]] <= dist[diagonal[head_d]]):
            u = straight[head_s]
            head_s += 1
        else:
            u = diagonal[head_d]
            head_d += 1
        state[u] = SETTLED
        expansions += 1
        # A settled neighbour never improves (its cost is at most dist[u]), so it needs no test.
        here = dist[u]
        optimal = 0
        free_sides = 0  # bit a: straight neighbour a is free, for the corner rule of the diagonals
        for action in range(4):
            v = u + offsets[action]
            if state[v] != BLOCKED:
                free_sides |= 1 << action
                there = dist[v]
                if here + unit_orth < there:
                    dist[v] = here + unit_orth
                    straight[tail_s] = v
                    tail_s += 1
                elif there == here - unit_orth:
                    optimal |= 1 << action
        for action in range(4, 8):
            sides = DIAGONAL_SIDES[action]
            v = u + offsets[action]
            if free_sides & sides == sides and state[v] != BLOCKED:
                there = dist[v]
                if here + unit_diag < there:
                    dist[v] = here + unit_diag
                    diagonal[tail_d] = v
                    tail_d += 1
                elif there == here - unit_diag:
                    optimal |= 1 << action
        masks[u] = optimal
    ends[0], ends[1], ends[2], ends[3] = head_s, tail_s, head_d, tail_d
    return outcome, expansions


@njit(cache=True, inline="always")
def octile(r, c, goal_r, goal_c, unit_orth, unit_diag):
    """Octile distance in integer cost units: consistent with :func:`edge_weight`."""
    dr = abs(r - goal_r)
    dc = abs(c - goal_c)
    if dr < dc:
        return unit_orth * (dc - dr) + unit_diag * dr
    return unit_orth * (dr - dc) + unit_diag * dc


@njit(cache=True)
def astar_expand(padded, offsets, scale, goal, unit_orth, unit_diag, g, parent, closed, touched, heap, size, max_expansions):
    """Run A* until the goal is popped, the queue empties or the budget ends.

    Returns (outcome, heap size, expansions).  Ties in f go to the larger g
    (the deeper cell), then to the lower cell index.  Every cell whose g is
    set for the first time is appended to ``touched`` (its slot 0 holds the
    count), so the next rover resets only those cells.
    """
    width = offsets[1]
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    while size > 0:
        if expansions >= max_expansions:
            return OUT_OF_BUDGET, size, expansions
        if size + _MAX_PUSHES > len(heap):
            return NEED_SPACE, size, expansions
        u, size = pop(heap, size)
        if closed[u]:
            continue
        if u == goal:
            return FOUND, size, expansions
        closed[u] = True
        expansions += 1
        for action in range(8):
            if not padded_move_allowed(padded, u, action, offsets):
                continue
            v = u + offsets[action]
            if closed[v]:
                continue
            candidate = g[u] + edge_weight(padded[u], padded[v], action, scale)
            if candidate < g[v]:
                if g[v] == UNREACHED:
                    touched[0] += 1
                    touched[touched[0]] = v
                g[v] = candidate
                parent[v] = u
                vr = v // width
                estimate = candidate + octile(vr, v - vr * width, goal_r, goal_c, unit_orth, unit_diag)
                size = push(heap, size, estimate, -candidate, v)
    return EXHAUSTED, size, expansions


@njit(cache=True)
def reset_touched(g, closed, touched):
    """Mark unreached and open again the cells ``touched`` lists (slot 0 holds their count).

    Compiled because numpy's fancy indexing costs a tenth of a millisecond per
    rover at 10 000 cells: on rooms and street maps, more than the search.
    """
    for i in range(1, touched[0] + 1):
        g[touched[i]] = UNREACHED
        closed[touched[i]] = False


@njit(cache=True)
def trace_parents(parent, start, goal, width, border):
    """(row, col) cells from ``start`` to ``goal`` along ``parent`` links.

    Cell indices are ``(r + border) * width + c + border``: ``border`` is 1 for
    the padded maps of the search kernels, 0 for a plain flat map.
    """
    length = 1
    cell = goal
    while cell != start:
        cell = parent[cell]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    cell = goal
    for i in range(length - 1, -1, -1):
        path[i, 0] = cell // width - border
        path[i, 1] = cell % width - border
        cell = parent[cell]
    return path


@array_helper
def _optimal_move(padded, offsets, scale, dist, u, action):
    """Whether the move ``action`` from the reached cell u starts an optimal path: dist[u] == weight(u, v) + dist[v]."""
    if not padded_move_allowed(padded, u, action, offsets):
        return False
    v = u + offsets[action]
    return dist[v] != UNREACHED and dist[v] + edge_weight(padded[u], padded[v], action, scale) == dist[u]


@njit(cache=True)
def optimal_action_masks(padded, offsets, shape, scale, dist):
    """8-bit mask per cell: bit a is set when action a starts an optimal path.

    Every tied action is kept.  Goal and unreachable cells get 0.
    """
    h, w = shape
    width = offsets[1]
    masks = np.zeros((h, w), dtype=np.uint8)
    for r in range(h):
        for c in range(w):
            u = (r + 1) * width + c + 1
            if dist[u] == UNREACHED or dist[u] == 0:
                continue
            for action in range(8):
                if _optimal_move(padded, offsets, scale, dist, u, action):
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


@njit(cache=True)
def canonical_paths_table(padded, offsets, shape, scale, dist):
    """What a rover's optimal path is read from, per cell (index r * w + c).

    Returns (successor, rows, cols, depth, step): the cell the lowest-index
    optimal action leads to (the goal leads to itself; -1 where unreachable),
    each cell's row and column, the number of cells on its path (0 where
    unreachable), and the float cost of its first move
    (:func:`terrain.moves.step_cost`).  The action is the lowest set bit of
    :func:`optimal_action_masks`, read from the search's costs directly.
    Built once per (map, goal), in O(h * w) (path lengths come from memoised
    walks), so that a rover's path is a walk along stored successors; the
    row and column tables save a division per walked cell (measured: a
    quarter of the walk's time).
    """
    h, w = shape
    width = offsets[1]
    successor = np.full(h * w, -1, dtype=np.int32)
    rows = np.empty(h * w, dtype=np.int32)
    cols = np.empty(h * w, dtype=np.int32)
    depth = np.zeros(h * w, dtype=np.int64)
    step = np.zeros(h * w)
    for r in range(h):
        for c in range(w):
            i = r * w + c
            rows[i] = r
            cols[i] = c
            u = (r + 1) * width + c + 1
            if dist[u] == UNREACHED:
                continue
            if dist[u] == 0:  # the goal
                successor[i] = i
                depth[i] = 1
                continue
            a = 0
            while not _optimal_move(padded, offsets, scale, dist, u, a):
                a += 1
            successor[i] = i + DELTA_ROW[a] * w + DELTA_COL[a]
            step[i] = step_cost(padded[u], padded[u + offsets[a]], a >= 4)
    chain = np.empty(h * w, dtype=np.int64)
    for i in range(h * w):
        if depth[i] != 0 or successor[i] < 0:
            continue
        top = 0
        v = i
        while depth[v] == 0:  # v is reachable and not the goal, so it has a successor
            chain[top] = v
            top += 1
            v = successor[v]
        known = depth[v]
        while top > 0:
            top -= 1
            known += 1
            depth[chain[top]] = known
    return successor, rows, cols, depth, step


@njit(cache=True)
def walk_canonical_paths(successor, rows, cols, step, width, starts, offsets, cells):
    """Write the path of every (K, 2) start along :func:`canonical_paths_table` into
    ``cells[offsets[k]:offsets[k + 1]]``; returns the (K,) path costs.

    The caller sizes ``offsets`` from the table's depths and allocates
    ``cells`` (numpy asks the kernel for huge pages on large arrays, which
    halves the time of writing millions of cells).  Costs add the step costs
    in the order of :func:`terrain.moves.pairwise_sum`, so they equal
    ``terrain.path_cost``; 0 for an empty or one-cell path.
    """
    k = starts.shape[0]
    longest = 0
    for i in range(k):
        longest = max(longest, offsets[i + 1] - offsets[i])
    costs = np.zeros(k)
    steps = np.empty(longest)  # one rover's step costs at a time: stays in cache
    for i in range(k):
        n = offsets[i + 1] - offsets[i]
        path = cells[offsets[i] : offsets[i + 1]]
        u = starts[i, 0] * width + starts[i, 1]
        for j in range(n):
            path[j, 0] = rows[u]
            path[j, 1] = cols[u]
            steps[j] = step[u]
            u = successor[u]
        if n > 1:
            costs[i] = pairwise_sum(steps, 0, n - 1)
    return costs
