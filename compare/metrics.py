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
  at the start and ends at the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import ndimage

from planners import RoverPlan, Status
from terrain import ACTION_DELTAS, Terrain, path_cost
from terrain.geometry import cell_centre, polyline_cost, segment_blocked
from terrain.moves import move_allowed, path_violation

#: Relative tolerance under which a path's cost counts as equal to the optimum.
OPTIMAL_RTOL = 1e-9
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


def failed_queries(status: str, message: str, count: int) -> list[QueryMetrics]:
    """The metrics of ``count`` rovers whose task produced no plan."""
    return [QueryMetrics(status, False, False, None, None, False, 0, None, None, None, None, 0, 0, message)] * count


def _endpoint_problem(points: np.ndarray, start: tuple[int, int], goal: tuple[int, int], any_angle: bool) -> str:
    if any_angle:
        first, last = cell_centre(start), cell_centre(goal)
        ok_first = abs(points[0, 0] - first[0]) <= 1e-6 and abs(points[0, 1] - first[1]) <= 1e-6
        ok_last = abs(points[-1, 0] - last[0]) <= 1e-6 and abs(points[-1, 1] - last[1]) <= 1e-6
    else:
        first, last = start, goal
        ok_first = (int(points[0, 0]), int(points[0, 1])) == start
        ok_last = (int(points[-1, 0]), int(points[-1, 1])) == goal
    if not ok_first:
        return f"the path starts at {points[0].tolist()}, not at the start {list(first)}"
    if not ok_last:
        return f"the path ends at {points[-1].tolist()}, not at the goal {list(last)}"
    return ""


def _shape_problem(path: np.ndarray, any_angle: bool) -> str:
    if path.ndim != 2 or path.shape[1:] != (2,):
        return f"the path has shape {path.shape}, not (n, 2)"
    if any_angle:
        if not np.issubdtype(path.dtype, np.number) or not np.isfinite(path).all():
            return "the waypoints are not all finite numbers"
    elif not np.issubdtype(path.dtype, np.integer) and len(path) > 0:
        return f"a cell path must hold integers, not {path.dtype}"
    return ""


def score_rover(context: MapContext, rover: RoverPlan, goal: tuple[int, int], optimum: float, any_angle: bool) -> QueryMetrics:
    """Check and cost one rover's path on the ground truth."""
    path = np.asarray(rover.path)
    status = str(rover.status.value if isinstance(rover.status, Status) else rover.status)
    base = {"expansions": int(rover.expansions), "samples": int(rover.samples)}
    problem = _shape_problem(path, any_angle)
    if problem or len(path) == 0:
        message = "; ".join(m for m in (rover.message, problem) if m)
        return QueryMetrics(status, False, False, None, None, False, 0, None, None, None, None, message=message, **base)
    if any_angle:
        points = np.ascontiguousarray(path, dtype=np.float64)
        collisions = int(blocked_segments(context.cost, points))
    else:
        cells = np.ascontiguousarray(path, dtype=np.int64)
        points = cells[:, ::-1] + 0.5
        collisions = int(illegal_moves(context.cost, cells))
    problem = _endpoint_problem(points if any_angle else cells, rover.start, goal, any_angle)
    if collisions and not any_angle:
        problem = problem or (path_violation(context.cost, cells) or "")
    elif collisions:
        problem = problem or f"{collisions} segment(s) touch an obstacle or leave the map"
    valid = collisions == 0 and not problem
    message = "; ".join(m for m in (rover.message, problem) if m)
    if not (valid and rover.status == Status.SOLVED):
        return QueryMetrics(status, False, valid, None, None, False, collisions, None, None, None, None, message=message, **base)
    cost = polyline_cost(context.cost, points) if any_angle else path_cost(context.cost, cells)
    length, turning = length_and_turning(points)
    if any_angle:
        clearance = float(polyline_clearance(context.clearance, points, CLEARANCE_STEP))
    else:
        clearance = float(context.clearance[cells[:, 0], cells[:, 1]].min())
    return QueryMetrics(
        status,
        True,
        True,
        cost,
        cost / optimum,
        cost <= optimum * (1.0 + OPTIMAL_RTOL),
        0,
        length,
        length * context.meters_per_cell if context.meters_per_cell else None,
        turning,
        clearance if math.isfinite(clearance) else None,
        message=message,
        **base,
    )
