"""The move rule: the one definition of how a rover may move and what it costs.

Every planner, the expert labels, the learned rollouts and the metrics use this
module, so that "optimal" means the same thing everywhere:

* 8-connected moves, in the paper's action order (E, S, W, N, SE, NE, SW, NW);
* both cells of a move are free (finite cost);
* a diagonal move needs both orthogonal cells beside it free (no corner cutting);
* a move from u to v costs ``length * (cost[u] + cost[v]) / 2``, with length 1
  or sqrt(2);
* a path is optimal when its cost is the minimum up to rounding
  (:func:`at_optimum`, :data:`OPTIMAL_RTOL`).

Search kernels work on exact integers: :func:`fixed_point_scale` picks a power
of two ``S`` for a map and :func:`edge_weight` rounds ``S * move cost`` once per
move.  Sums of integers are exact, so equal paths compare equal and the heap
order never depends on floating-point noise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ACTION_NAMES = ("E", "S", "W", "N", "SE", "NE", "SW", "NW")
#: (d_row, d_col) of each action; row grows south.
ACTION_DELTAS = np.array([(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)], dtype=np.int64)
ACTION_LENGTHS = np.array([1.0] * 4 + [math.sqrt(2.0)] * 4)
N_ACTIONS = 8

#: Largest integer path cost a kernel may reach; keeps g + h (and D* Lite's
#: key modifier) far below the int64 limit.
INTEGER_COST_LIMIT = 2**60
MAX_SCALE_EXPONENT = 32
MIN_SCALE_EXPONENT = 8

#: Decorator for small compiled helpers that read arrays but never allocate.
#: Numba reference-counts every array passed to a call, which costs more than
#: such a helper's own work (measured: 5-7x slower search loops), so it is
#: switched off for them. Never use it on a function that creates arrays.
array_helper = njit(cache=True, _nrt=False)

#: Per-action row step, column step and length as flat arrays for compiled code.
DELTA_ROW = ACTION_DELTAS[:, 0].copy()
DELTA_COL = ACTION_DELTAS[:, 1].copy()
_LEN = ACTION_LENGTHS.copy()


@array_helper
def move_allowed(cost: np.ndarray, r: int, c: int, action: int) -> bool:
    """Whether the move ``action`` from the free cell (r, c) obeys the rule.

    The caller guarantees (r, c) is inside the map and free.
    """
    h, w = cost.shape
    dr = DELTA_ROW[action]
    dc = DELTA_COL[action]
    nr = r + dr
    nc = c + dc
    if nr < 0 or nr >= h or nc < 0 or nc >= w:
        return False
    if not np.isfinite(cost[nr, nc]):
        return False
    if dr != 0 and dc != 0:
        return np.isfinite(cost[r + dr, c]) and np.isfinite(cost[r, c + dc])
    return True


def forbidden_moves(cost: np.ndarray) -> np.ndarray:
    """(N, 8, h, w) bool for a stack of cost grids (N, h, w): where each action's move breaks the rule.

    :func:`move_allowed` for every cell and action at once, as numpy arrays
    (off the map, into an obstacle, or past an obstacle's corner); at an
    obstacle cell itself every move counts as forbidden.
    """
    blocked = np.pad(~np.isfinite(np.asarray(cost)), ((0, 0), (1, 1), (1, 1)), constant_values=True)
    n, h, w = blocked.shape[0], blocked.shape[1] - 2, blocked.shape[2] - 2
    out = np.empty((n, len(ACTION_DELTAS), h, w), dtype=bool)
    here = blocked[:, 1 : 1 + h, 1 : 1 + w]
    for action, (dr, dc) in enumerate(ACTION_DELTAS.tolist()):
        out[:, action] = here | blocked[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        if dr and dc:
            out[:, action] |= blocked[:, 1 + dr : 1 + dr + h, 1 : 1 + w] | blocked[:, 1 : 1 + h, 1 + dc : 1 + dc + w]
    return out


@njit(cache=True)
def cells_free(cost: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(K,) bool: whether each (row, col) of a (K, 2) array is inside the map and free."""
    h, w = cost.shape
    out = np.zeros(len(cells), dtype=np.bool_)
    for i in range(len(cells)):
        r, c = cells[i, 0], cells[i, 1]
        out[i] = 0 <= r < h and 0 <= c < w and np.isfinite(cost[r, c])
    return out


def padded_cost(cost: np.ndarray) -> np.ndarray:
    """The map with a one-cell obstacle border, flattened: index (r + 1) * (w + 2) + c + 1.

    Search kernels use it so that no move needs a bounds check; the border
    is an obstacle, so the rule is unchanged.
    """
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    return padded.ravel()


def padded_offsets(width: int) -> np.ndarray:
    """Index step of each action in a padded map of ``width`` columns (before padding)."""
    return DELTA_ROW * (width + 2) + DELTA_COL


@array_helper
def padded_move_allowed(padded: np.ndarray, u: int, action: int, offsets: np.ndarray) -> bool:
    """:func:`move_allowed` on a padded flat map; ``u`` must be free."""
    if not np.isfinite(padded[u + offsets[action]]):
        return False
    if action >= 4:  # diagonal: both orthogonal cells beside it must be free
        row_step = DELTA_ROW[action] * offsets[1]
        return np.isfinite(padded[u + row_step]) and np.isfinite(padded[u + DELTA_COL[action]])
    return True


@njit(cache=True, inline="always")
def edge_weight(cost_u: float, cost_v: float, action: int, scale: float) -> np.int64:
    """Integer cost of one move: round(scale * length * mean cell cost).

    Symmetric in (u, v) and monotone in both costs, which keeps the A*
    heuristic consistent and D* Lite's keys exact.
    """
    return np.int64(scale * _LEN[action] * (0.5 * (cost_u + cost_v)) + 0.5)


@njit(cache=True)
def _largest_finite(cost: np.ndarray) -> float:
    """The largest finite cell cost, or 0.0 when every cell is an obstacle (one pass, no copy)."""
    largest = 0.0
    for value in cost.ravel():
        if value > largest and np.isfinite(value):
            largest = value
    return largest


@njit(cache=True)
def uniform_cost(cost: np.ndarray) -> float:
    """The one cost every free cell shares, or 0.0 when free cells differ (or none is free).

    On such a map every move costs its length times that cost, so there are
    only two move costs: what jump-point search and the heap-free all-cells
    search rely on.  One pass, no copy.
    """
    lowest = np.inf  # obstacles are inf, so this ends as the cheapest free cell
    largest = 0.0
    for value in cost.ravel():  # no early exit: a branch-free pass is faster than one that can stop
        lowest = min(lowest, value)
        if value > largest and value != np.inf:
            largest = value
    return lowest if lowest == largest else 0.0


def max_finite_cost(shape: tuple[int, int]) -> float:
    """The largest finite cell cost an (h, w) map may hold.

    Above it even the coarsest scale (2**MIN_SCALE_EXPONENT) would let a path
    through every cell pass :data:`INTEGER_COST_LIMIT`, so exact integer search
    could overflow; ``Terrain`` refuses such costs up front.
    """
    return INTEGER_COST_LIMIT / 2**MIN_SCALE_EXPONENT / (math.sqrt(2.0) * shape[0] * shape[1])


def fixed_point_scale(cost: np.ndarray) -> float:
    """The power of two that turns this map's move costs into exact integers.

    Chosen as large as possible (at most 2**32) while a path through every cell
    at the largest move cost stays below :data:`INTEGER_COST_LIMIT`.
    """
    largest = _largest_finite(cost)
    if largest == 0.0:  # no free cell
        return float(2**MAX_SCALE_EXPONENT)
    if largest > max_finite_cost(cost.shape):
        raise ValueError(
            f"cell costs up to {largest:g} on a {cost.shape[0]}x{cost.shape[1]} map are too large for exact integer search "
            f"(at most {max_finite_cost(cost.shape):.4g}); rescale the costs"
        )
    worst_path = math.sqrt(2.0) * largest * cost.size
    exponent = min(MAX_SCALE_EXPONENT, math.floor(math.log2(INTEGER_COST_LIMIT / worst_path)))
    return float(2 ** max(MIN_SCALE_EXPONENT, exponent))  # max(): log2 rounding at the limit itself


def move_cost(cost: np.ndarray, u: tuple[int, int], v: tuple[int, int]) -> float:
    """Float cost of the single move u -> v (no validity check)."""
    length = math.sqrt(2.0) if (u[0] != v[0] and u[1] != v[1]) else 1.0
    return length * 0.5 * (float(cost[u]) + float(cost[v]))


def action_between(u: tuple[int, int], v: tuple[int, int]) -> int:
    """The action index that moves from u to the 8-neighbour v, or -1."""
    delta = (v[0] - u[0], v[1] - u[1])
    for action, (dr, dc) in enumerate(ACTION_DELTAS.tolist()):
        if (dr, dc) == delta:
            return action
    return -1


def path_violation(cost: np.ndarray, path: np.ndarray) -> str | None:
    """Why a cell path breaks the move rule, or None when every step is legal."""
    path = np.asarray(path)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
        return f"a cell path must be a non-empty (n, 2) array; got shape {path.shape}"
    h, w = cost.shape
    for i, (r, c) in enumerate(path.tolist()):
        if not (0 <= r < h and 0 <= c < w):
            return f"cell {i} {(r, c)} is outside the {h}x{w} map"
        if not np.isfinite(cost[r, c]):
            return f"cell {i} {(r, c)} is an obstacle"
    for i in range(len(path) - 1):
        u = (int(path[i, 0]), int(path[i, 1]))
        v = (int(path[i + 1, 0]), int(path[i + 1, 1]))
        action = action_between(u, v)
        if action < 0:
            return f"step {i} {u} -> {v} is not a move to an 8-neighbour"
        if not move_allowed(cost, u[0], u[1], action):
            return f"step {i} {u} -> {v} cuts an obstacle corner"
    return None


def drivable_length(cost: np.ndarray, path: np.ndarray) -> int:
    """How many leading cells of a cell path a rover can drive on ``cost``: up to, not including, its first illegal step.

    :func:`path_violation` says why a whole path is illegal; this says how far it gets (a plan made on an
    estimated map, driven on the true one).
    """
    if len(path) == 0 or not np.isfinite(cost[int(path[0, 0]), int(path[0, 1])]):
        return 0
    for i in range(1, len(path)):
        u, v = (int(path[i - 1, 0]), int(path[i - 1, 1])), (int(path[i, 0]), int(path[i, 1]))
        action = action_between(u, v)
        if action < 0 or not np.isfinite(cost[v]) or not move_allowed(cost, u[0], u[1], action):
            return i
    return len(path)


@array_helper
def _block_sum(values, first, n):
    """numpy's sum of at most 128 values: eight running partial sums, then the rest in order."""
    if n < 8:
        total = -0.0
        for i in range(first, first + n):
            total += values[i]
        return total
    s0, s1, s2, s3 = values[first], values[first + 1], values[first + 2], values[first + 3]
    s4, s5, s6, s7 = values[first + 4], values[first + 5], values[first + 6], values[first + 7]
    end = first + n - n % 8
    for i in range(first + 8, end, 8):
        s0 += values[i]
        s1 += values[i + 1]
        s2 += values[i + 2]
        s3 += values[i + 3]
        s4 += values[i + 4]
        s5 += values[i + 5]
        s6 += values[i + 6]
        s7 += values[i + 7]
    total = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    for i in range(end, first + n):
        total += values[i]
    return total


_EXPAND, _ADD = 0, 1


@njit(cache=True)
def pairwise_sum(values, first, n):
    """Sum of ``values[first:first + n]`` added in numpy's pairwise order.

    numpy's ``sum`` adds blocks of up to 128 values (:func:`_block_sum`) and
    splits longer runs in two halves (the first a multiple of 8 long), adding
    the halves' sums.  Following the same tree makes a compiled path cost the
    same float, bit for bit, as summing its step costs with numpy (how path
    costs were defined before these kernels).  The tree is walked with an
    explicit stack: numba cannot cache a recursive function.
    """
    if n <= 128:
        return _block_sum(values, first, n)
    task_first = np.empty(256, dtype=np.int64)
    task_n = np.empty(256, dtype=np.int64)
    task_kind = np.empty(256, dtype=np.int64)
    sums = np.empty(256)
    tasks = 1
    task_first[0], task_n[0], task_kind[0] = first, n, _EXPAND
    done = 0
    while tasks > 0:
        tasks -= 1
        at, m, kind = task_first[tasks], task_n[tasks], task_kind[tasks]
        if kind == _ADD:  # both halves are summed: left below right on the stack
            done -= 1
            sums[done - 1] = sums[done - 1] + sums[done]
        elif m <= 128:
            sums[done] = _block_sum(values, at, m)
            done += 1
        else:
            half = m // 2
            half -= half % 8
            task_first[tasks], task_n[tasks], task_kind[tasks] = at, m, _ADD
            task_first[tasks + 1], task_n[tasks + 1], task_kind[tasks + 1] = at + half, m - half, _EXPAND
            task_first[tasks + 2], task_n[tasks + 2], task_kind[tasks + 2] = at, half, _EXPAND
            tasks += 3
    return sums[0]


@njit(cache=True, inline="always")
def step_cost(cost_from, cost_to, diagonal):
    """Float cost of one step between neighbouring cells: length x mean cell cost."""
    return (_LEN[4] if diagonal else 1.0) * 0.5 * (cost_to + cost_from)


@njit(cache=True)
def path_costs(cost: np.ndarray, cells: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Float cost of every path of a ragged array: path k is ``cells[offsets[k]:offsets[k + 1]]``.

    One compiled pass for K paths; each costs what :func:`path_cost` gives
    it.  A step is diagonal when both coordinates change.
    """
    out = np.zeros(len(offsets) - 1)
    steps = np.empty(max(len(cells), 1))
    for k in range(len(offsets) - 1):
        first, n = offsets[k], offsets[k + 1] - offsets[k] - 1
        for i in range(first, first + n):
            r0, c0 = cells[i, 0], cells[i, 1]
            r1, c1 = cells[i + 1, 0], cells[i + 1, 1]
            steps[i] = step_cost(cost[r0, c0], cost[r1, c1], r1 != r0 and c1 != c0)
        if n > 0:
            out[k] = pairwise_sum(steps, first, n)
    return out


def path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    """Float cost of a legal cell path under the move rule (0 for one cell)."""
    cells = np.ascontiguousarray(path, dtype=np.int64).reshape(-1, 2)
    return float(path_costs(np.ascontiguousarray(cost, dtype=np.float64), cells, np.array([0, len(cells)]))[0])


#: Relative tolerance of "optimal": a float path cost equals the optimum when they differ by less than this
#: fraction of it, either way.  The optimum comes from the exact integer search, so a cost and the optimum
#: that mean the same path quality still differ by rounding: at most one :func:`edge_weight` rounding per move
#: on each side, together below 1 / S of the cost (2.3e-10 at the usual S = 2**32, which every map with
#: largest cell cost x cells below 1.9e8 gets), plus float summation order (about 1e-15).
OPTIMAL_RTOL = 1e-9


def _finite_pairs(costs: np.ndarray, optima: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    costs, optima = np.asarray(costs, dtype=np.float64), np.asarray(optima, dtype=np.float64)
    if costs.shape != optima.shape:
        raise ValueError(f"costs {costs.shape} and optima {optima.shape} differ in shape")
    return costs, optima, np.isfinite(costs) & np.isfinite(optima)


def at_optimum(costs: np.ndarray, optima: np.ndarray) -> np.ndarray:
    """Whether each cost is optimal: finite and within :data:`OPTIMAL_RTOL` of its finite optimum, above or below.

    The one definition of an optimal path, for the harness and the learned layer's scores alike.
    """
    costs, optima, finite = _finite_pairs(costs, optima)
    with np.errstate(invalid="ignore"):
        return finite & (np.abs(costs - optima) <= OPTIMAL_RTOL * optima)


def below_optimum(costs: np.ndarray, optima: np.ndarray) -> np.ndarray:
    """Whether each cost is below its optimum by more than :data:`OPTIMAL_RTOL`: shorter than every 8-connected path.

    Only an any-angle path (continuous waypoints) can be; such a path is not counted as optimal.
    """
    costs, optima, finite = _finite_pairs(costs, optima)
    with np.errstate(invalid="ignore"):
        return finite & (costs < optima - OPTIMAL_RTOL * optima)


def move_graph(cost: np.ndarray):
    """The move rule as a sparse graph over cells ``r * w + c`` (float weights).

    Built with plain numpy, independently of the search kernels, so tests and
    the conformance suite can check the kernels against scipy or networkx.
    Returns a ``scipy.sparse.csr_matrix`` (scipy is imported here, not at
    start-up).
    """
    from scipy import sparse

    h, w = cost.shape
    free = np.isfinite(cost)
    rows, cols, weights = [], [], []
    for action, (dr, dc) in enumerate(ACTION_DELTAS.tolist()):
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        src = free[r0:r1, c0:c1]
        dst = free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        ok = src & dst
        if dr != 0 and dc != 0:
            ok &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        rr, cc = np.nonzero(ok)
        rr += r0
        cc += c0
        rows.append(rr * w + cc)
        cols.append((rr + dr) * w + (cc + dc))
        weights.append(ACTION_LENGTHS[action] * 0.5 * (cost[rr, cc] + cost[rr + dr, cc + dc]))
    return sparse.csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))


#: Four-neighbour adjacency: with no corner cutting, two free cells are mutually reachable exactly
#: when a chain of side-by-side free cells joins them (a diagonal move needs both cells beside it free).
_FOUR_CONNECTED = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def largest_region(free: np.ndarray) -> np.ndarray:
    """Boolean mask of the largest set of mutually reachable free cells (lowest label on ties; all False if none)."""
    from scipy import ndimage  # scipy's import is paid only by callers that need regions

    labels, count = ndimage.label(free, structure=_FOUR_CONNECTED)
    if count == 0:
        return np.zeros_like(free, dtype=bool)
    return labels == int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
