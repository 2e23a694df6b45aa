"""Per-query metrics, always computed on the ground-truth map, in the main process.

The judge never trusts a planner's own account: whatever map a planner saw
(the oracle or a perceived one), its path is checked and costed here on the
true cost grid, with the one move rule of :mod:`terrain.moves` and the exact
segment test of :mod:`terrain.geometry`.  docs/metrics.md defines every
quantity; in short:

* cell paths cost ``terrain.path_cost``; any-angle waypoints cost the line
  integral of the cell cost along the polyline (equal to the move rule's cost
  for steps between neighbouring cell centres);
* ``collisions`` counts illegal moves (cell paths) or segments that touch an
  obstacle square or leave the map (waypoints);
* a query succeeds when the planner says SOLVED and the path is legal, starts
  at the start and ends at the goal;
* a successful path is optimal when its cost equals the optimum up to rounding,
  and shorter when it is below it (an any-angle path): :func:`optimum_flags`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, fields
from itertools import repeat

import numpy as np
from numba import njit
from scipy import ndimage

from planners import STATUSES, Plan, RoverBatch, RoverPlan, Status
from planners.plan import CODE
from terrain import ACTION_DELTAS, Terrain
from terrain.geometry import cell_centre, polyline_cost_kernel, segment_blocked
from terrain.moves import at_optimum, below_optimum, move_allowed, pairwise_sum, path_violation, step_cost

#: Spacing (cell widths) of the points at which an any-angle path's clearance is read.
CLEARANCE_STEP = 0.25

_ACTION_OF_STEP = np.full((3, 3), -1, dtype=np.int64)
for _action, (_dr, _dc) in enumerate(ACTION_DELTAS.tolist()):
    _ACTION_OF_STEP[_dr + 1, _dc + 1] = _action


@njit(cache=True)
def illegal_moves(cost: np.ndarray, path: np.ndarray) -> int:
    """Number of moves of a cell path that break the move rule (a bad first cell counts once).

    A move is illegal when it lands outside the map or on an obstacle, is not
    a step to one of the 8 neighbours, or cuts an obstacle corner.
    """
    h, w = cost.shape
    bad = 0
    r, c = path[0, 0], path[0, 1]
    if not (0 <= r < h and 0 <= c < w) or not np.isfinite(cost[r, c]):
        bad += 1
    for i in range(len(path) - 1):
        r, c = path[i, 0], path[i, 1]
        nr, nc = path[i + 1, 0], path[i + 1, 1]
        if not (0 <= nr < h and 0 <= nc < w) or not np.isfinite(cost[nr, nc]):
            bad += 1
            continue
        dr, dc = nr - r, nc - c
        if abs(dr) > 1 or abs(dc) > 1 or (dr == 0 and dc == 0):
            bad += 1
            continue
        if not (0 <= r < h and 0 <= c < w) or not np.isfinite(cost[r, c]):
            continue  # entering the bad cell was counted already
        if not move_allowed(cost, r, c, _ACTION_OF_STEP[dr + 1, dc + 1]):
            bad += 1
    return bad


@njit(cache=True)
def blocked_segments(cost: np.ndarray, points: np.ndarray) -> int:
    """Number of polyline segments that touch an obstacle square or leave the map."""
    bad = 0
    for i in range(len(points) - 1):
        if segment_blocked(cost, points[i, 0], points[i, 1], points[i + 1, 0], points[i + 1, 1]):
            bad += 1
    return bad


@njit(cache=True)
def length_and_turning(points: np.ndarray) -> tuple[float, float]:
    """Euclidean length (cell widths) and total absolute heading change (radians) of a polyline.

    Zero-length segments are skipped; a turn is wrapped to [-pi, pi].
    """
    length = 0.0
    turning = 0.0
    heading = np.nan
    for i in range(len(points) - 1):
        dx = points[i + 1, 0] - points[i, 0]
        dy = points[i + 1, 1] - points[i, 1]
        if dx == 0.0 and dy == 0.0:
            continue
        length += math.hypot(dx, dy)
        angle = math.atan2(dy, dx)
        if not np.isnan(heading):
            turn = (angle - heading + math.pi) % (2.0 * math.pi) - math.pi
            turning += abs(turn)
        heading = angle
    return length, turning


@njit(cache=True)
def polyline_clearance(clearance: np.ndarray, points: np.ndarray, step: float) -> float:
    """Smallest clearance of the cells holding points sampled every ``step`` or closer along a polyline."""
    h, w = clearance.shape
    best = np.inf
    for i in range(len(points)):
        last = i == len(points) - 1
        x0, y0 = points[i, 0], points[i, 1]
        x1, y1 = (x0, y0) if last else (points[i + 1, 0], points[i + 1, 1])
        count = 1 if last else max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / step)))
        for j in range(count):
            t = j / count
            row = min(max(int(math.floor(y0 + t * (y1 - y0))), 0), h - 1)
            col = min(max(int(math.floor(x0 + t * (x1 - x0))), 0), w - 1)
            best = min(best, clearance[row, col])
    return best


@dataclass(frozen=True, eq=False)
class MapContext:
    """What scoring needs of one ground-truth map, computed once per map."""

    cost: np.ndarray
    clearance: np.ndarray  # cells: centre distance to the nearest obstacle cell (inf: no obstacle)
    meters_per_cell: float | None

    @classmethod
    def of(cls, truth: Terrain) -> MapContext:
        free = truth.free
        if free.all():
            clearance = np.full(truth.shape, np.inf)
        else:
            clearance = ndimage.distance_transform_edt(free)
        return cls(truth.cost, clearance, truth.meters_per_cell)


#: How a path's end points failed the judge (``_judge_*`` kernels); 0 when they are right.
WRONG_START, WRONG_END, NOT_FINITE = 1, 2, 3


@functools.cache
def _move_tables() -> tuple[np.ndarray, np.ndarray]:
    """The length of each move and the turn between two consecutive moves, as :func:`length_and_turning`
    computes them on cell centres, so that the judge's sums over a cell path are the same floats."""
    lengths, turns = np.empty(8), np.empty((8, 8))
    for a, (dr, dc) in enumerate(ACTION_DELTAS.tolist()):
        lengths[a] = length_and_turning(np.array([[0.5, 0.5], [dc + 0.5, dr + 0.5]]))[0]
        for b, (dr2, dc2) in enumerate(ACTION_DELTAS.tolist()):
            turns[a, b] = length_and_turning(np.array([[0.5, 0.5], [dc + 0.5, dr + 0.5], [dc + dc2 + 0.5, dr + dr2 + 0.5]]))[1]
    return lengths, turns


@njit(cache=True)
def _no_verdicts(k):
    """The judge's per-rover outputs before any path is read: no collision, right ends, nan measures."""
    return np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int8), np.full(k, np.nan), np.full(k, np.nan), np.full(k, np.nan), np.full(k, np.nan)


@njit(cache=True)
def _judge_cells(cost, clearance, cells, offsets, starts, goal_r, goal_c, move_lengths, turns):
    """Collisions, end-point verdict, and -- for legal paths from the start to the goal --
    cost, length, turning and clearance of every cell path of a ragged array (nan elsewhere).

    Costs add the step costs in :func:`terrain.moves.pairwise_sum`'s order, so
    each equals ``terrain.path_cost`` of its path; length and turning add the
    tabled values of :func:`_move_tables` in path order, so each equals
    :func:`length_and_turning` of the path's cell centres.
    """
    k = len(offsets) - 1
    collisions, ends, costs, lengths, turning, clear = _no_verdicts(k)
    longest = 0
    for i in range(k):
        longest = max(longest, offsets[i + 1] - offsets[i])
    steps = np.empty(longest)
    for i in range(k):
        a, b = offsets[i], offsets[i + 1]
        if a == b:
            continue
        path = cells[a:b]
        collisions[i] = illegal_moves(cost, path)
        if path[0, 0] != starts[i, 0] or path[0, 1] != starts[i, 1]:
            ends[i] = WRONG_START
        elif path[b - a - 1, 0] != goal_r or path[b - a - 1, 1] != goal_c:
            ends[i] = WRONG_END
        if collisions[i] or ends[i]:
            continue
        nearest = clearance[path[0, 0], path[0, 1]]
        length = 0.0
        turned = 0.0
        previous = -1
        for j in range(b - a - 1):
            r, c = path[j, 0], path[j, 1]
            nr, nc = path[j + 1, 0], path[j + 1, 1]
            steps[j] = step_cost(cost[r, c], cost[nr, nc], nr != r and nc != c)
            move = _ACTION_OF_STEP[nr - r + 1, nc - c + 1]
            length += move_lengths[move]
            if previous >= 0:
                turned += turns[previous, move]
            previous = move
            nearest = min(nearest, clearance[nr, nc])
        costs[i] = pairwise_sum(steps, 0, b - a - 1) if b - a > 1 else 0.0
        lengths[i] = length
        turning[i] = turned
        clear[i] = nearest
    return collisions, ends, costs, lengths, turning, clear


@njit(cache=True)
def _judge_waypoints(cost, clearance, points, offsets, starts, goal_r, goal_c, step):
    """:func:`_judge_cells` for (x, y) polylines: blocked segments, end points within 1e-6
    of the cell centres, and the line-integral cost of the paths that pass."""
    k = len(offsets) - 1
    collisions, ends, costs, lengths, turning, clear = _no_verdicts(k)
    for i in range(k):
        a, b = offsets[i], offsets[i + 1]
        if a == b:
            continue
        path = points[a:b]
        if not np.isfinite(path).all():
            ends[i] = NOT_FINITE
            continue
        collisions[i] = blocked_segments(cost, path)
        last = b - a - 1
        if abs(path[0, 0] - (starts[i, 1] + 0.5)) > 1e-6 or abs(path[0, 1] - (starts[i, 0] + 0.5)) > 1e-6:
            ends[i] = WRONG_START
        elif abs(path[last, 0] - (goal_c + 0.5)) > 1e-6 or abs(path[last, 1] - (goal_r + 0.5)) > 1e-6:
            ends[i] = WRONG_END
        if collisions[i] or ends[i]:
            continue
        costs[i] = polyline_cost_kernel(cost, path)
        lengths[i], turning[i] = length_and_turning(path)
        clear[i] = polyline_clearance(clearance, path, step)
    return collisions, ends, costs, lengths, turning, clear


@dataclass(frozen=True)
class QueryMetrics:
    """One rover's scored result; path-shape fields are None unless it succeeded."""

    status: str
    success: bool
    valid: bool
    cost: float | None
    ratio: float | None
    optimal: bool
    collisions: int
    length_cells: float | None
    length_m: float | None
    smoothness: float | None
    clearance: float | None
    expansions: int
    samples: int
    message: str


@dataclass(frozen=True, eq=False)
class ScoredRovers:
    """The scored results of K rovers, one array (or list) per column of the ``results`` table.

    Float columns hold nan where the stored value is NULL (the query failed,
    or the quantity does not apply).
    """

    status: list[str]
    success: np.ndarray
    valid: np.ndarray
    cost: np.ndarray
    ratio: np.ndarray
    optimal: np.ndarray
    collisions: np.ndarray
    length_cells: np.ndarray
    length_m: np.ndarray
    smoothness: np.ndarray
    clearance: np.ndarray
    expansions: np.ndarray
    samples: np.ndarray
    message: list[str]

    def __len__(self) -> int:
        return len(self.status)

    def rows(self, run_id: int) -> Iterator[tuple]:
        """The rovers as rows of the ``results`` table (``run_id``, rover index, then the metrics); None for NULL."""
        k = len(self)
        columns = [
            repeat(run_id, k), range(k), self.status, self.success.astype(int).tolist(), self.valid.astype(int).tolist(), _nullable(self.cost),
            _nullable(self.ratio), self.optimal.astype(int).tolist(), self.collisions.tolist(), _nullable(self.length_cells),
            _nullable(self.length_m), _nullable(self.smoothness), _nullable(self.clearance), self.expansions.tolist(),
            self.samples.tolist(), self.message,
        ]  # fmt: skip
        return zip(*columns)

    def row(self, k: int) -> QueryMetrics:
        """Rover k's metrics, None where the stored value is NULL."""
        values = [getattr(self, f.name)[k] for f in fields(QueryMetrics)]
        return QueryMetrics(*[_python(value) for value in values])


def _python(value: object) -> object:
    """A numpy scalar as the plain Python value the store would hold (None for nan)."""
    if isinstance(value, np.generic):
        value = value.item()
    return None if isinstance(value, float) and not math.isfinite(value) else value


_STATUS_TEXT = np.array([status.value for status in STATUSES], dtype=object)


def _nullable(values: np.ndarray) -> list[float | None]:
    """Floats as a list with None where a value is nan or infinite (SQL NULL)."""
    finite = np.isfinite(values)
    if finite.all():
        return values.tolist()
    listed = values.astype(object)
    listed[~finite] = None
    return listed.tolist()


def failed_rovers(status: str, message: str, count: int) -> ScoredRovers:
    """The metrics of ``count`` rovers whose task produced no plan."""
    nan, zero, no = np.full(count, np.nan), np.zeros(count, dtype=np.int64), np.zeros(count, dtype=bool)
    return ScoredRovers([status] * count, no, no, nan, nan, no, zero, nan, nan, nan, nan, zero, zero, [message] * count)


def _batch_problem(batch: RoverBatch, any_angle: bool) -> str:
    """Why the batch's points cannot be judged at all, or ''."""
    points = batch.points
    if points.ndim != 2 or points.shape[1:] != (2,):
        return f"the paths have shape {points.shape}, not (n, 2)"
    if any_angle:
        if not np.issubdtype(points.dtype, np.number):
            return "the waypoints are not all finite numbers"
    elif not np.issubdtype(points.dtype, np.integer) and len(points) > 0:
        return f"a cell path must hold integers, not {points.dtype}"
    return ""


def _end_problems(ends: np.ndarray, batch: RoverBatch, starts: np.ndarray, goal: tuple[int, int], any_angle: bool) -> dict[int, str]:
    """The judge's words for every rover whose path does not run from its start to the goal."""
    problems = {}
    for k in np.flatnonzero(ends).tolist():
        path = batch.path(k)
        start = (int(starts[k, 0]), int(starts[k, 1]))
        first, last = (cell_centre(start), cell_centre(goal)) if any_angle else (start, goal)
        if ends[k] == NOT_FINITE:
            problems[k] = "the waypoints are not all finite numbers"
        elif ends[k] == WRONG_START:
            problems[k] = f"the path starts at {path[0].tolist()}, not at the start {list(first)}"
        else:
            problems[k] = f"the path ends at {path[-1].tolist()}, not at the goal {list(last)}"
    return problems


def optimum_flags(success: np.ndarray, costs: np.ndarray, optima: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(optimal, shorter) per query: a success at the optimum, and a success below it (an any-angle path).

    Derived from the cost and the optimum alone, so a stored experiment gets
    them from its ``results`` and ``queries`` rows whatever version wrote them.
    """
    success = np.asarray(success, dtype=bool)
    return success & at_optimum(costs, optima), success & below_optimum(costs, optima)


def score_plan(context: MapContext, plan: Plan, starts: np.ndarray, optima: np.ndarray) -> ScoredRovers:
    """Check and cost every rover's path on the ground truth, in one compiled pass per plan.

    ``starts`` are the task's (not the planner's account of them); a rover
    succeeds when the planner says SOLVED and its path is legal, starts at
    its start and ends at the goal.
    """
    batch, any_angle, k = plan.batch, plan.any_angle, len(starts)
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    problem = _batch_problem(batch, any_angle)
    if problem:  # nothing to judge: every rover fails with the problem
        collisions, ends, costs, lengths, turning, clear = _no_verdicts(k)
    elif any_angle:
        points = np.ascontiguousarray(batch.points, dtype=np.float64)
        collisions, ends, costs, lengths, turning, clear = _judge_waypoints(
            context.cost, context.clearance, points, batch.offsets, starts, plan.goal[0], plan.goal[1], CLEARANCE_STEP
        )
    else:
        cells = np.ascontiguousarray(batch.points, dtype=np.int64)
        collisions, ends, costs, lengths, turning, clear = _judge_cells(
            context.cost, context.clearance, cells, batch.offsets, starts, plan.goal[0], plan.goal[1], *_move_tables()
        )
    problems = dict.fromkeys(range(k), problem) if problem else _end_problems(ends, batch, starts, plan.goal, any_angle)
    for i in np.flatnonzero(collisions).tolist():
        why = f"{int(collisions[i])} segment(s) touch an obstacle or leave the map" if any_angle else path_violation(context.cost, batch.path(i))
        problems.setdefault(i, why or "")
    valid = (batch.offsets[1:] > batch.offsets[:-1]) & (collisions == 0) & (ends == 0) & (not problem)
    success = valid & (batch.codes == CODE[Status.SOLVED])
    costs = np.where(success, costs, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where((costs == 0) & (optima == 0), 1.0, costs / optima)  # a start on its goal is solved at the optimum
    metres = lengths * context.meters_per_cell if context.meters_per_cell else np.full(k, np.nan)
    optimal, _ = optimum_flags(success, costs, np.asarray(optima, dtype=np.float64))
    return ScoredRovers(
        status=_STATUS_TEXT[batch.codes].tolist(),
        success=success,
        valid=valid,
        cost=costs,
        ratio=ratio,
        optimal=optimal,
        collisions=collisions,
        length_cells=np.where(success, lengths, np.nan),
        length_m=np.where(success, metres, np.nan),
        smoothness=np.where(success, turning, np.nan),
        clearance=np.where(success, clear, np.nan),
        expansions=batch.expansions.astype(np.int64),
        samples=batch.samples.astype(np.int64),
        message=_messages(batch.messages, problems, k),
    )


def _messages(own: dict[int, str], judged: dict[int, str], k: int) -> list[str]:
    """Each rover's message: the planner's own, then the judge's, joined by '; '."""
    out = [""] * k
    for i in sorted(own.keys() | judged.keys()):
        out[i] = "; ".join(m for m in (own.get(i, ""), judged.get(i, "")) if m)
    return out


def score_rover(context: MapContext, rover: RoverPlan, goal: tuple[int, int], optimum: float, any_angle: bool) -> QueryMetrics:
    """Check and cost one rover's path on the ground truth (:func:`score_plan` for one rover)."""
    plan = Plan("", goal, RoverBatch.from_rovers([rover], any_angle), 0.0, 0.0, any_angle=any_angle)
    return score_plan(context, plan, np.array([rover.start]), np.array([optimum])).row(0)
