"""Theta*: exact line of sight, straight lines where nothing is in the way, never longer than the grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import random_free_cell, random_map
from scipy.sparse import csgraph

import planners
from planners.testing import parametrize_with_checks
from planners.theta_star import ThetaStarPlanner
from terrain import Terrain, move_graph
from terrain.geometry import cell_centre, polyline_length, segment_blocked, segment_cost
from terrain.moves import move_cost


@parametrize_with_checks([ThetaStarPlanner()])
def test_theta_star_conforms(planner, check):
    check(planner)


def test_registered_by_name():
    assert isinstance(planners.make("theta_star"), ThetaStarPlanner)
    assert planners.available()["theta_star"].tags == {"any_angle"}


def grid_optimum(cost: np.ndarray, goal) -> np.ndarray:
    h, w = cost.shape
    return csgraph.dijkstra(move_graph(cost), indices=goal[0] * w + goal[1]).reshape(h, w)


def sampled_clear(cost: np.ndarray, a, b, samples: int = 400) -> bool:
    """A check independent of segment_blocked: no sampled point lies in or on an obstacle square."""
    h, w = cost.shape
    for t in np.linspace(0.0, 1.0, samples):
        x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        cols = {math.floor(x), math.ceil(x) - 1}  # both squares when x sits on a grid line
        rows = {math.floor(y), math.ceil(y) - 1}
        for r in rows:
            for c in cols:
                if 0 <= r < h and 0 <= c < w and not math.isfinite(cost[r, c]):
                    return False
    return True


def line_integral(cost: np.ndarray, a, b) -> float:
    """Cost along a segment from its crossings with the grid lines, sorted (no grid walk)."""
    (x0, y0), (x1, y1) = a, b
    ts = {0.0, 1.0}
    for start, end in ((x0, x1), (y0, y1)):
        if end != start:
            low, high = sorted((start, end))
            ts.update((k - start) / (end - start) for k in range(math.floor(low) + 1, math.ceil(high)))
    ts = sorted(ts)
    total = 0.0
    for t0, t1 in zip(ts[:-1], ts[1:]):
        mid = (t0 + t1) / 2
        total += (t1 - t0) * cost[int(y0 + mid * (y1 - y0)), int(x0 + mid * (x1 - x0))]
    return total * math.hypot(x1 - x0, y1 - y0)


def random_queries(seed: int, count: int, weighted: bool):
    rng = np.random.default_rng(seed)
    while count:
        cost = random_map(rng, max_side=24, weighted=weighted)
        goal = random_free_cell(rng, cost)
        if goal is None:
            continue
        count -= 1
        yield cost, goal, [random_free_cell(rng, cost) for _ in range(4)]


@pytest.mark.parametrize("weighted", [False, True], ids=["uniform", "weighted"])
def test_paths_are_clear_and_never_dearer_than_the_grid_optimum(weighted):
    """Every segment passes the exact test (and a sampled one); cost <= the 8-connected optimum.

    On uniform maps the cost is the path's length.  On weighted maps the
    bound still holds: a grid path's line integral is its move-rule cost, and
    Theta* only takes a straight segment when it is no dearer.
    """
    planner = ThetaStarPlanner()
    solved = 0
    for cost, goal, starts in random_queries(seed=50 + weighted, count=60, weighted=weighted):
        best = grid_optimum(cost, goal)
        for start, rover in zip(starts, planner.plan(Terrain(cost), goal, starts).rovers):
            if not math.isfinite(best[start]):
                assert rover.status is planners.Status.NO_PATH
                continue
            assert rover.solved
            solved += 1
            points = rover.path
            assert np.allclose(points[0], cell_centre(start)) and np.allclose(points[-1], cell_centre(goal))
            for a, b in zip(points[:-1], points[1:]):
                assert not segment_blocked(cost, a[0], a[1], b[0], b[1]), f"segment {a} -> {b} touches an obstacle"
                assert sampled_clear(cost, a, b), f"segment {a} -> {b} passes through an obstacle"
            assert rover.cost <= best[start] + 1e-6  # fixed-point resolution: 2**-31 per segment choice
            integral = sum(line_integral(cost, a, b) for a, b in zip(points[:-1], points[1:]))
            assert math.isclose(rover.cost, integral, rel_tol=1e-9)
            lower = polyline_length(points) * float(cost[np.isfinite(cost)].min())
            assert rover.cost >= lower * (1 - 1e-12)
            if not weighted:
                assert math.isclose(rover.cost, polyline_length(points), rel_tol=1e-12)
    assert solved >= 100


def test_obstacle_free_maps_give_the_straight_segment():
    rng = np.random.default_rng(8)
    planner = ThetaStarPlanner()
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(1, 30, size=2))
        cost = np.full((h, w), float(rng.uniform(1.0, 3.0)))
        goal = (int(rng.integers(h)), int(rng.integers(w)))
        start = (int(rng.integers(h)), int(rng.integers(w)))
        rover = planner.plan(Terrain(cost), goal, start)[0]
        expected = [cell_centre(start)] if start == goal else [cell_centre(start), cell_centre(goal)]
        assert np.allclose(rover.path, expected), f"{start} -> {goal}: {rover.path.tolist()}"
        length = math.dist(cell_centre(start), cell_centre(goal))
        assert math.isclose(rover.cost, length * cost[0, 0], rel_tol=1e-12, abs_tol=1e-12)


def test_a_corner_touch_blocks_the_segment():
    """(0, 0) -> (2, 2) passes exactly through the corners of (0, 1) and (1, 0): with one blocked it must bend."""
    cost = np.ones((3, 3))
    cost[0, 1] = np.inf
    rover = ThetaStarPlanner().plan(Terrain(cost), (2, 2), (0, 0))[0]
    assert len(rover.path) == 3
    assert rover.cost > math.dist((0.5, 0.5), (2.5, 2.5))
    cost[0, 1] = 1.0
    assert len(ThetaStarPlanner().plan(Terrain(cost), (2, 2), (0, 0))[0].path) == 2


def test_the_path_goes_round_a_wall_through_its_end():
    cost = np.ones((11, 11))
    cost[5, 0:8] = np.inf
    rover = ThetaStarPlanner().plan(Terrain(cost), (10, 0), (0, 0))[0]
    assert rover.solved and len(rover.path) >= 3
    grid = grid_optimum(cost, (10, 0))[0, 0]
    assert rover.cost < grid  # any angle beats 8 directions here


def test_segment_cost_is_the_move_rule_between_neighbours():
    rng = np.random.default_rng(2)
    cost = rng.uniform(1.0, 9.0, size=(6, 6))
    for r in range(1, 5):
        for c in range(1, 5):
            for dr, dc in [(0, 1), (1, 0), (1, 1), (-1, 1), (0, -1), (-1, -1)]:
                a, b = cell_centre((r, c)), cell_centre((r + dr, c + dc))
                expected = move_cost(cost, (r, c), (r + dr, c + dc))
                assert math.isclose(segment_cost(cost, *a, *b), expected, rel_tol=1e-12)


def test_segment_cost_matches_a_sorted_crossing_integral():
    rng = np.random.default_rng(4)
    cost = rng.uniform(1.0, 9.0, size=(20, 30))
    for _ in range(500):
        a = (float(rng.uniform(0.01, 29.99)), float(rng.uniform(0.01, 19.99)))
        b = (float(rng.uniform(0.01, 29.99)), float(rng.uniform(0.01, 19.99)))
        assert math.isclose(segment_cost(cost, *a, *b), line_integral(cost, a, b), rel_tol=1e-9)
    assert segment_cost(cost, 3.5, 4.5, 3.5, 4.5) == 0.0


def test_segment_cost_from_grid_lines_and_the_border_charges_the_cells_crossed():
    """End points on a grid line or the map's far border: every piece is charged to the cell it lies in."""
    rng = np.random.default_rng(5)
    cost = rng.uniform(1.0, 9.0, size=(8, 10))
    for a, b in [((10.0, 7.5), (2.5, 0.5)),  # from the right border, leftwards
                 ((4.5, 8.0), (7.5, 0.5)),  # from the bottom border, upwards
                 ((6.0, 3.5), (1.5, 0.5)),  # from a vertical grid line, leftwards
                 ((3.5, 5.0), (8.5, 1.0)),  # from a horizontal grid line, upwards
                 ((10.0, 8.0), (0.0, 0.0))]:  # corner to corner
        assert math.isclose(segment_cost(cost, *a, *b), line_integral(cost, a, b), rel_tol=1e-9), (a, b)
        assert math.isclose(segment_cost(cost, *a, *b), segment_cost(cost, *b, *a), rel_tol=1e-12)
