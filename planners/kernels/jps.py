"""Compiled jump-point search (Harabor & Grastien) for the no-corner-cutting move rule.

On a uniform map most of A*'s queue work goes to cells whose optimal paths
are all symmetric to one another.  JPS expands only *jump points*: from a
node, each successor direction is scanned in a straight line, without the
queue, until the scan reaches the goal or a cell where an optimal path may
have to turn.  Under the project's rule (a diagonal needs both cells beside
it free) the canonical optimal path takes its diagonal moves first, and:

* a node reached by a straight move continues straight, and also turns to a
  side s (straight to s, and diagonally forward-and-s) where the cell at s
  is free but the cell at s beside its predecessor is blocked: only there
  is the detour through the predecessor's side closed (a *forced*
  neighbour);
* a node reached by a diagonal move has no forced neighbours (the cells
  beside the move are free, so every turn back is cheaper from the
  predecessor); it continues diagonally and along the diagonal's two
  straight components, and a diagonal scan stops at a cell whose straight
  component scans find a jump point.

Cells are indices into a padded flat map of bytes (1 = free, the border
blocked), so no scan needs a bounds check; costs are the exact integers of
:func:`terrain.moves.edge_weight`, so the integer cost found is exactly
the other kernels' optimum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import array_helper

from .frontier import pop, push
from .search import EXHAUSTED, FOUND, NEED_SPACE, OUT_OF_BUDGET, UNREACHED, octile

#: Arrival direction of the start: every direction is a successor direction.
START = 8

#: For each diagonal action (4-7), its row and its column component as straight actions.
ROW_PART = np.array([-1, -1, -1, -1, 1, 3, 1, 3], dtype=np.int64)
COL_PART = np.array([-1, -1, -1, -1, 0, 0, 2, 2], dtype=np.int64)
#: For each straight action (0-3), the two straight actions at right angles to it.
SIDE_A = np.array([3, 0, 3, 0], dtype=np.int64)
SIDE_B = np.array([1, 2, 1, 2], dtype=np.int64)
#: DIAGONAL[a, s]: the diagonal action that goes along straight a and side s (-1 if they are parallel).
DIAGONAL = np.array([[-1, 4, -1, 5], [4, -1, 6, -1], [-1, 6, -1, 7], [5, -1, 7, -1]], dtype=np.int64)

#: Successors one expansion may push (one per direction).
_MAX_PUSHES = 8


@array_helper
def _forced(free, n, step, side):
    """Whether ``side`` of n is a forced neighbour of a straight move ``step`` into n."""
    return free[n + side] != 0 and free[n - step + side] == 0


@array_helper
def jump_straight(free, u, step, side_a, side_b, goal):
    """The first jump point from u in the straight direction ``step``, or -1.

    Stops at the goal or at a cell with a forced neighbour on either side.
    """
    n = u + step
    while free[n] != 0:
        if n == goal or _forced(free, n, step, side_a) or _forced(free, n, step, side_b):
            return n
        n += step
    return -1


@array_helper
def jump_diagonal(free, u, step, row_step, col_step, goal):
    """The first jump point from u in the diagonal direction ``step`` = row_step + col_step, or -1.

    Each diagonal move needs both cells beside it free; a cell is a jump
    point when a straight scan along either component finds one.
    """
    n = u
    while free[n + row_step] != 0 and free[n + col_step] != 0 and free[n + step] != 0:
        n += step
        if n == goal:
            return n
        if jump_straight(free, n, col_step, row_step, -row_step, goal) >= 0:
            return n
        if jump_straight(free, n, row_step, col_step, -col_step, goal) >= 0:
            return n
    return -1


@array_helper
def successor_directions(free, offsets, u, arrived):
    """8-bit mask of the directions to scan from u, given the action that reached it (START: all)."""
    if arrived == START:
        return 0xFF
    if arrived >= 4:
        return (1 << arrived) | (1 << ROW_PART[arrived]) | (1 << COL_PART[arrived])
    step = offsets[arrived]
    bits = 1 << arrived
    for side in (SIDE_A[arrived], SIDE_B[arrived]):
        if _forced(free, u, step, offsets[side]):
            bits |= (1 << side) | (1 << DIAGONAL[arrived, side])
    return bits


@njit(cache=True)
def jps_expand(
    free, offsets, goal, unit_orth, unit_diag, g, parent, arrived, closed, touched, key1, key2, cells, size, max_expansions
):
    """A* over jump points until the goal is popped, the queue empties or the budget ends.

    Returns (outcome, heap size, expansions); an expansion is one jump point
    taken off the queue and scanned from.  Keys and ties are those of
    :func:`planners.kernels.search.astar_expand` (f, then the larger g, then
    the lower cell index).  ``arrived[v]`` is the action of the last move
    into jump point v on its best path; ``touched`` lists the cells whose g
    was set (slot 0 holds the count), so the next rover resets only those.
    """
    width = offsets[1]
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    while size > 0:
        if expansions >= max_expansions:
            return OUT_OF_BUDGET, size, expansions
        if size + _MAX_PUSHES > len(cells):
            return NEED_SPACE, size, expansions
        u, size = pop(key1, key2, cells, size)
        if closed[u]:
            continue
        if u == goal:
            return FOUND, size, expansions
        closed[u] = True
        expansions += 1
        directions = successor_directions(free, offsets, u, arrived[u])
        for action in range(8):
            if not (directions >> action) & 1:
                continue
            step = offsets[action]
            if action < 4:
                v = jump_straight(free, u, step, offsets[SIDE_A[action]], offsets[SIDE_B[action]], goal)
            else:
                v = jump_diagonal(free, u, step, offsets[ROW_PART[action]], offsets[COL_PART[action]], goal)
            if v < 0 or closed[v]:
                continue
            candidate = g[u] + (v - u) // step * (unit_orth if action < 4 else unit_diag)
            if candidate < g[v]:
                if g[v] == UNREACHED:
                    touched[0] += 1
                    touched[touched[0]] = v
                g[v] = candidate
                parent[v] = u
                arrived[v] = action
                vr = v // width
                estimate = candidate + octile(vr, v - vr * width, goal_r, goal_c, unit_orth, unit_diag)
                size = push(key1, key2, cells, size, estimate, -candidate, v)
    return EXHAUSTED, size, expansions


@njit(cache=True)
def jump_path(parent, start, goal, width):
    """(row, col) cells from ``start`` to ``goal``: the jump points along ``parent``, with the cells between.

    Consecutive jump points lie on one straight or diagonal line, so the
    cells between them are filled in one step at a time.  Cell indices are
    those of the padded map (border 1).
    """
    length = 1
    cell = goal
    while cell != start:
        before = parent[cell]
        length += max(abs(cell // width - before // width), abs(cell % width - before % width))
        cell = before
    path = np.empty((length, 2), dtype=np.int64)
    i = length - 1
    cell = goal
    r, c = goal // width, goal % width
    path[i, 0], path[i, 1] = r - 1, c - 1
    while cell != start:
        before = parent[cell]
        br, bc = before // width, before % width
        dr, dc = np.sign(br - r), np.sign(bc - c)
        while r != br or c != bc:
            r += dr
            c += dc
            i -= 1
            path[i, 0], path[i, 1] = r - 1, c - 1
        cell = before
    return path
