"""Compiled jump-point search (Harabor & Grastien) for the no-corner-cutting move rule.

On a uniform map most of A*'s queue work goes to cells whose optimal paths
are all symmetric to one another.  JPS puts only *jump points* on the queue:
cells where an optimal path may have to turn.  Under the project's rule (a
diagonal needs both cells beside it free) the canonical optimal path takes
its diagonal moves first, and:

* a node reached by a straight move continues straight, and also turns to a
  side s (straight to s, and diagonally forward-and-s) where the cell at s
  is free but the cell at s beside its predecessor is blocked: only there
  is the detour through the predecessor's side closed (a *forced*
  neighbour);
* a node reached by a diagonal move has no forced neighbours (the cells
  beside the move are free, so every turn back is cheaper from the
  predecessor); it continues diagonally and along the diagonal's two
  straight components.

Three refinements of the published search make it fast on maps where jump
points are dense (random obstacles):

* **Straight jumps are looked up, not scanned.**  The distance from a cell
  to the next jump point (or to the wall) along a straight direction does
  not depend on the query, so :func:`straight_jumps` tabulates it once per
  map; the query's goal is checked against that reach arithmetically.
* **Diagonal cells never enter the queue** (Harabor & Grastien 2014's
  intermediate pruning): a diagonal is walked to the wall, and the straight
  jump points found from its cells are pushed with the node as their
  parent.  The parent link is then an "L" (diagonal first, then straight),
  which :func:`jump_path` fills in; its cost is the octile distance.
* **Successors at the least f skip the heap**: with a consistent heuristic
  their g is already optimal, so they go on a stack and are expanded next.

Cells are indices into a padded flat map of bytes (1 = free, the border
blocked), so no step needs a bounds check; costs are the exact integers of
:func:`terrain.moves.edge_weight`, so the integer cost found is exactly
the other kernels' optimum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from terrain.moves import DELTA_COL, DELTA_ROW, array_helper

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


def max_pushes(shape: tuple[int, int]) -> int:
    """The most entries one expansion may push: four straight jumps, two per cell of four diagonals."""
    return 4 + 8 * min(shape)


@array_helper
def _forced(free, n, step, side):
    """Whether ``side`` of n is a forced neighbour of a straight move ``step`` into n."""
    return free[n + side] != 0 and free[n - step + side] == 0


@njit(cache=True)
def straight_jumps(free, offsets, table):
    """Fill ``table[n, a]`` (straight actions a = 0..3) for every cell n of the padded map.

    The entry is d > 0 when the d-th cell ahead is the first with a forced
    neighbour (a jump point), and -d when d free cells lie ahead before an
    obstacle (0 for blocked cells).  It depends on the map only, so it is
    made once per map; each direction is one sweep in which a cell's entry
    follows from its successor's.
    """
    size = len(free)
    for action in range(4):
        step = offsets[action]
        side_a = offsets[SIDE_A[action]]
        side_b = offsets[SIDE_B[action]]
        for i in range(size):
            n = size - 1 - i if step > 0 else i  # the successor's entry is filled first
            table[n, action] = 0
            if free[n] == 0 or free[n + step] == 0:
                continue
            ahead = n + step
            if _forced(free, ahead, step, side_a) or _forced(free, ahead, step, side_b):
                table[n, action] = 1
            else:
                further = table[ahead, action]
                table[n, action] = further + 1 if further > 0 else further - 1


@njit(cache=True, inline="always")
def _straight_jump(table, n, action, row, col, goal_r, goal_c):
    """Steps from free cell n (at row, col) to its jump point along straight ``action``: the goal when it
    lies within reach on that line, else the table's next cell with a forced neighbour; 0 when there is none."""
    ahead = np.int64(table[n, action])
    reach = ahead if ahead > 0 else -ahead
    along_rows = (goal_r - row) * DELTA_ROW[action]
    along_cols = (goal_c - col) * DELTA_COL[action]
    to_goal = 0
    if along_rows > 0 and goal_c == col:
        to_goal = along_rows
    elif along_cols > 0 and goal_r == row:
        to_goal = along_cols
    if 0 < to_goal <= reach:
        return to_goal
    return ahead if ahead > 0 else 0


@array_helper
def successor_directions(free, offsets, u, arrived):
    """8-bit mask of the directions to search from u, given the action that reached it (START: all)."""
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
    free, table, offsets, goal, unit_orth, unit_diag, g, parent, arrived, closed, touched, pending, room, heap, size,
    max_expansions,
):  # fmt: skip
    """A* over jump points until the goal is taken, the queue empties or the budget ends.

    Returns (outcome, heap size, expansions); an expansion is one jump point
    taken off the queue and searched from.  Keys are those of
    :func:`planners.kernels.search.astar_expand` (f, then the larger g, then
    the lower cell index).  A successor whose f equals the expanding node's
    skips the heap: that f is the least in the queue, so (the heuristic being
    consistent) the successor's g is already optimal, and it is expanded next
    from the stack ``pending`` (one slot per cell) — on random maps most
    successors are such, and the heap's work halves.  ``arrived[v]`` is the
    action of the last move into jump point v on its best path; ``touched``
    lists the cells whose g was set (slot 0 holds the count), so the next
    rover resets only those; ``room`` is :func:`max_pushes` of the map and
    ``table`` its :func:`straight_jumps`.  Before returning to grow the heap
    or to check the clock, the stack is moved into the heap.
    """
    width = offsets[1]
    goal_r = goal // width
    goal_c = goal - goal_r * width
    expansions = 0
    stacked = 0
    while size > 0 or stacked > 0:
        if expansions >= max_expansions or size + stacked + room > len(heap):
            for i in range(stacked):
                v = pending[i]
                row = v // width
                size = push(heap, size, g[v] + octile(row, v - row * width, goal_r, goal_c, unit_orth, unit_diag), -g[v], v)
            return (OUT_OF_BUDGET if expansions >= max_expansions else NEED_SPACE), size, expansions
        if stacked > 0:
            stacked -= 1
            u = pending[stacked]
        else:
            u, size = pop(heap, size)
        if closed[u]:
            continue
        if u == goal:
            return FOUND, size, expansions
        closed[u] = True
        expansions += 1
        row = u // width
        col = u - row * width
        least = g[u] + octile(row, col, goal_r, goal_c, unit_orth, unit_diag)  # the least f in the queue
        directions = successor_directions(free, offsets, u, arrived[u])
        for action in range(8):
            if not (directions >> action) & 1:
                continue
            if action < 4:
                steps = _straight_jump(table, u, action, row, col, goal_r, goal_c)
                if steps > 0:
                    size, stacked = _relax(u, u + steps * offsets[action], g[u] + steps * unit_orth, action, least,
                                           g, parent, arrived, closed, touched, pending, stacked, heap, size,
                                           width, goal_r, goal_c, unit_orth, unit_diag)  # fmt: skip
                continue
            # A diagonal: walk it to the wall; queue the goal if it lies on it, and the straight jump points
            # of every cell on the way, with u as their parent.
            step = offsets[action]
            row_part, col_part = ROW_PART[action], COL_PART[action]
            row_step, col_step = offsets[row_part], offsets[col_part]
            n, r, c, base = u, row, col, g[u]
            while free[n + row_step] != 0 and free[n + col_step] != 0 and free[n + step] != 0:
                n += step
                r += DELTA_ROW[action]
                c += DELTA_COL[action]
                base += unit_diag
                if n == goal:
                    size, stacked = _relax(u, n, base, action, least,
                                           g, parent, arrived, closed, touched, pending, stacked, heap, size,
                                           width, goal_r, goal_c, unit_orth, unit_diag)  # fmt: skip
                    break
                for part in (row_part, col_part):
                    ahead = _straight_jump(table, n, part, r, c, goal_r, goal_c)
                    if ahead > 0:
                        size, stacked = _relax(u, n + ahead * offsets[part], base + ahead * unit_orth, part, least,
                                               g, parent, arrived, closed, touched, pending, stacked, heap, size,
                                               width, goal_r, goal_c, unit_orth, unit_diag)  # fmt: skip
    return EXHAUSTED, size, expansions


@njit(cache=True, inline="always")
def _relax(u, v, candidate, action, least, g, parent, arrived, closed, touched, pending, stacked, heap, size,
           width, goal_r, goal_c, unit_orth, unit_diag):  # fmt: skip
    """Give v the cost ``candidate`` via u (arriving by ``action``) if that is better, and queue it: on the stack
    when its f is ``least``, else on the heap.  Returns (heap size, stack size)."""
    if closed[v] or candidate >= g[v]:
        return size, stacked
    if g[v] == UNREACHED:
        touched[0] += 1
        touched[touched[0]] = v
    g[v] = candidate
    parent[v] = u
    arrived[v] = action
    row = v // width
    estimate = candidate + octile(row, v - row * width, goal_r, goal_c, unit_orth, unit_diag)
    if estimate == least:
        pending[stacked] = v
        return size, stacked + 1
    return push(heap, size, estimate, -candidate, v), stacked


@njit(cache=True)
def jump_path(parent, start, goal, width):
    """(row, col) cells from ``start`` to ``goal``: the jump points along ``parent``, with the cells between.

    A parent link is diagonal first, then straight (either part may be
    empty), so walking back from a jump point goes straight until the row and
    column gaps are equal, then diagonally.  Cell indices are those of the
    padded map (border 1).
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
        while r != br or c != bc:
            gap_r, gap_c = abs(br - r), abs(bc - c)
            if gap_r >= gap_c:
                r += np.sign(br - r)
            if gap_c >= gap_r:
                c += np.sign(bc - c)
            i -= 1
            path[i, 0], path[i, 1] = r - 1, c - 1
        cell = before
    return path
