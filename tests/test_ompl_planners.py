"""OMPL planners: exact obstacle avoidance, reproducibility, statuses, cost, and life without OMPL.

Paths are checked with terrain.geometry's exact segment test and, independently,
with a plain Liang-Barsky clip of every segment against every obstacle square.
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import planners
import terrain
from compare.cli.main import cli
from planners import Budget, Status
from planners.astar import AStarPlanner
from planners.dijkstra import cost_to_go
from planners.ompl.continuous import motion_clear, point_clear
from planners.ompl.planners import OMPLUnavailable
from planners.ompl.process import Job, run_jobs
from planners.testing import parametrize_with_checks
from terrain import Terrain, path_cost
from terrain.geometry import TOUCH_EPS, cell_centre, polyline_blocked, polyline_cost, polyline_length, segment_cost

NAMES = ["rrtstar", "informed_rrtstar", "bitstar", "prmstar", "fmt", "rrtconnect"]
SMALL = Budget(expansions=1500)


# -- independent references ------------------------------------------------------------


def touches_obstacle(cost: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    """Liang-Barsky: does segment p-q meet any closed obstacle square (grown by TOUCH_EPS) or leave the map?"""
    h, w = cost.shape
    if min(p[0], q[0]) < -TOUCH_EPS or max(p[0], q[0]) > w + TOUCH_EPS:
        return True
    if min(p[1], q[1]) < -TOUCH_EPS or max(p[1], q[1]) > h + TOUCH_EPS:
        return True
    rows, cols = np.nonzero(~np.isfinite(cost))
    low = np.zeros(len(rows))
    high = np.ones(len(rows))
    for axis, start in ((0, cols), (1, rows)):
        lo, hi = start - TOUCH_EPS, start + 1 + TOUCH_EPS
        d = q[axis] - p[axis]
        if d == 0.0:
            outside = (p[axis] < lo) | (p[axis] > hi)
            low = np.where(outside, np.inf, low)
        else:
            ta, tb = (lo - p[axis]) / d, (hi - p[axis]) / d
            low = np.maximum(low, np.minimum(ta, tb))
            high = np.minimum(high, np.maximum(ta, tb))
    return bool(np.any(low <= high))


def clearance(cost: np.ndarray, point: np.ndarray) -> float:
    """Distance from a point to the nearest obstacle square or the map border."""
    h, w = cost.shape
    rows, cols = np.nonzero(~np.isfinite(cost))
    border = min(point[0], w - point[0], point[1], h - point[1])
    if len(rows) == 0:
        return border
    dx = np.maximum.reduce([cols - point[0], np.zeros(len(cols)), point[0] - cols - 1])
    dy = np.maximum.reduce([rows - point[1], np.zeros(len(rows)), point[1] - rows - 1])
    return min(border, float(np.hypot(dx, dy).min()))


def random_cases(seed: int, count: int):
    """Random maps (square, non-square, weighted) with a goal and starts in the goal's region."""
    rng = np.random.default_rng(seed)
    shapes = [(18, 18), (12, 26), (22, 15)]
    made = 0
    while made < count:
        shape = shapes[made % len(shapes)]
        weighted = made % 3 == 2
        map_ = terrain.make(
            "grid-random-v1",
            size=shape,
            density=float(rng.uniform(0.15, 0.35)),
            cost_range=(1.0, 4.0) if weighted else (1.0, 1.0),
            seed=int(rng.integers(1 << 30)),
        )
        free = np.argwhere(map_.free)
        goal = tuple(int(v) for v in free[rng.integers(len(free))])
        reachable = np.argwhere(cost_to_go(map_, goal).reachable)
        if len(reachable) < 6:
            continue
        picks = reachable[rng.choice(len(reachable), size=3, replace=False)]
        yield map_, goal, [tuple(int(v) for v in cell) for cell in picks if tuple(cell) != goal]
        made += 1


def assert_valid_path(map_: Terrain, goal, rover, margin: float) -> None:
    points = np.asarray(rover.path, dtype=float)
    assert points.dtype == np.float64 and points.ndim == 2 and points.shape[1] == 2
    assert tuple(points[0]) == cell_centre(rover.start), "the path starts at the start cell's centre"
    assert tuple(points[-1]) == cell_centre(goal), "the path ends at the goal cell's centre"
    assert polyline_blocked(map_.cost, points) == -1
    for p, q in zip(points[:-1], points[1:]):
        assert not touches_obstacle(map_.cost, p, q), f"segment {p} -> {q} touches an obstacle square"
    for point in points[1:-1]:
        assert clearance(map_.cost, point) > margin - 1e-12, f"waypoint {point} is closer than {margin} to an obstacle"
    free = map_.cost[map_.free]
    if free.min() == free.max():
        assert rover.cost == pytest.approx(polyline_length(points) * free[0], rel=1e-12)
    else:
        assert rover.cost == pytest.approx(polyline_cost(map_.cost, points), rel=1e-9)
        assert rover.cost >= polyline_length(points) * free.min() - 1e-9


# -- the contract ------------------------------------------------------------------------


@parametrize_with_checks([planners.make(name) for name in NAMES])
def test_conformance(planner, check):
    check(planner)


@pytest.mark.parametrize("name", NAMES)
def test_paths_never_touch_obstacles_on_random_maps(name):
    planner = planners.make(name, **({} if name == "prmstar" else {"processes": 2}))
    solved = attempted = 0
    for map_, goal, starts in random_cases(seed=NAMES.index(name), count=3):
        plan = planner.plan(map_, goal, starts, budget=SMALL, seed=5)
        for rover in plan.rovers:
            attempted += 1
            assert rover.status in (Status.SOLVED, Status.TIMEOUT), rover.message
            if rover.solved:
                solved += 1
                assert_valid_path(map_, goal, rover, planner.margin)
    assert solved >= attempted // 2, f"{name} solved only {solved} of {attempted} easy queries"


@pytest.mark.parametrize("name", NAMES)
def test_count_budget_and_seed_give_the_same_path(name):
    map_ = terrain.make("grid-random-v1", size=20, density=0.2, seed=4)
    goal, starts = (19, 19), [(0, 0), (3, 15)]
    assert map_.is_free(goal) and all(map_.is_free(s) for s in starts)
    planner = planners.make(name)
    first, again, other = (planner.plan(map_, goal, starts, budget=SMALL, seed=s) for s in (11, 11, 12))
    for a, b in zip(first.rovers, again.rovers):
        assert a.status == b.status and np.array_equal(a.path, b.path) and a.expansions == b.expansions
    assert any(a.solved for a in first.rovers)
    assert any(not np.array_equal(a.path, c.path) for a, c in zip(first.rovers, other.rovers)), "the seed changes nothing"


def test_parallel_rovers_get_the_paths_they_get_one_at_a_time():
    map_ = terrain.make("grid-random-v1", size=16, density=0.2, seed=11)
    goal, starts = (15, 15), [(0, 0), (0, 15), (15, 0)]
    alone = planners.make("rrtstar").plan(map_, goal, starts, budget=SMALL, seed=3)
    together = planners.make("rrtstar", processes=3).plan(map_, goal, starts, budget=SMALL, seed=3)
    assert all(np.array_equal(a.path, b.path) for a, b in zip(alone.rovers, together.rovers))


def test_walled_in_goal_is_no_path_and_a_tiny_budget_is_timeout():
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[4:9, 4:9] = True
    blocked[5:8, 5:8] = False
    walled = Terrain.from_obstacles(blocked)
    for name in NAMES:
        plan = planners.make(name).plan(walled, (6, 6), [(0, 0), (11, 2)], budget=SMALL, seed=1)
        assert plan.statuses == [Status.NO_PATH] * 2, (name, plan.statuses)
    wall = np.zeros((30, 30), dtype=bool)
    wall[:26, 15] = True  # the straight line is blocked: a solution needs a detour through the gap
    walled_off = Terrain.from_obstacles(wall)
    for name in ("rrtstar", "bitstar", "prmstar", "fmt"):
        rover = planners.make(name).plan(walled_off, (0, 29), (0, 0), budget=Budget(expansions=1), seed=1)[0]
        assert rover.status is Status.TIMEOUT and len(rover.path) == 0 and math.isinf(rover.cost), (name, rover)


def test_time_budget_alone_solves_an_easy_query():
    """One second, several times what FMT*'s 5 000 samples need on an idle core: a loaded CI machine
    once left 0.3 s short of them."""
    blocked = np.zeros((16, 16), dtype=bool)
    blocked[3:13, 8] = True
    map_ = Terrain.from_obstacles(blocked)
    for name in ("rrtstar", "fmt", "prmstar"):
        rover = planners.make(name).plan(map_, (15, 15), (0, 0), budget=Budget(seconds=1.0), seed=2)[0]
        assert rover.solved and rover.expansions > 0, (name, rover)
        assert_valid_path(map_, (15, 15), rover, 0.05)


def test_prmstar_builds_one_roadmap_for_all_rovers():
    map_ = terrain.make("grid-random-v1", size=24, density=0.2, seed=8)
    goal = tuple(int(v) for v in np.argwhere(map_.free)[-1])
    reachable = np.argwhere(cost_to_go(map_, goal).reachable)
    starts = [tuple(int(v) for v in reachable[i]) for i in (0, 5, 10, 20)]
    plan = planners.make("prmstar").plan(map_, goal, starts, budget=Budget(expansions=800), seed=2)
    assert plan.setup_expansions == 800, "the roadmap holds exactly the budgeted milestones"
    assert all(1 <= r.expansions <= 2 for r in plan.rovers), "a rover counts its own query's milestones, not the roadmap"
    assert all(r.solved for r in plan.rovers), plan.statuses
    for rover in plan.rovers:
        assert_valid_path(map_, goal, rover, 0.05)


def test_simplified_paths_are_valid_and_no_longer():
    map_ = terrain.make("grid-random-v1", size=24, density=0.2, seed=9)
    goal, starts = (23, 23), [(0, 0), (0, 23)]
    raw = planners.make("rrtconnect").plan(map_, goal, starts, budget=SMALL, seed=4)
    short = planners.make("rrtconnect", simplify=True).plan(map_, goal, starts, budget=SMALL, seed=4)
    for a, b in zip(raw.rovers, short.rovers):
        assert a.solved and b.solved
        assert_valid_path(map_, goal, b, 0.05)
        assert b.cost <= a.cost + 1e-9


def test_bad_hyperparameters_are_named():
    map_ = terrain.make("grid-random-v1", size=8, density=0.0, seed=0)
    for name, params, word in [
        ("rrtstar", {"margin": 0.5}, "margin"),
        ("fmt", {"iterations": 0}, "iterations"),
        ("rrtstar", {"range": -1.0}, "range"),
        ("bitstar", {"processes": 0}, "processes"),
    ]:
        with pytest.raises(ValueError, match=word):
            planners.make(name, **params).plan(map_, (7, 7), (0, 0))


@pytest.mark.parametrize(
    ("name", "params", "expected"),
    [
        ("rrtstar", {"range": -1}, "range must be a finite number > 0; got -1"),
        ("rrtconnect", {"range": math.nan}, "range must be a finite number > 0; got nan"),
        ("rrtstar", {"goal_bias": 5}, "goal_bias must be a finite number in [0, 1]; got 5"),
        ("informed_rrtstar", {"rewire_factor": 0.0}, "rewire_factor must be a finite number > 0"),
        ("rrtstar", {"k_nearest": 3}, "k_nearest must be true or false"),
        ("bitstar", {"samples_per_batch": 2.5}, "samples_per_batch must be a positive integer; got 2.5"),
        ("fmt", {"radius_multiplier": math.inf}, "radius_multiplier must be a finite number > 0"),
        ("fmt", {"heuristics": "yes"}, "heuristics must be true or false"),
        ("rrtconnect", {"iterations": 2.5}, "iterations must be a positive integer or None"),
        ("prmstar", {"margin": 0.5}, "margin must be in [0, 0.5)"),
    ],
)
def test_bad_hyperparameters_fail_at_construction(name, params, expected):
    with pytest.raises(ValueError, match=re.escape(expected)):
        planners.make(name, **params)


def test_iterations_bound_the_solve_under_a_time_budget():
    """``compare run`` always passes a time budget: ``iterations`` (and a count budget) must still end the solve."""
    map_ = terrain.make("grid-random-v1", size=20, density=0.2, seed=4)
    goal, start = (19, 19), (0, 0)
    long = Budget(seconds=60.0)
    assert planners.make("rrtstar", iterations=40).plan(map_, goal, start, budget=long, seed=1)[0].expansions == 40
    both = Budget(seconds=60.0, expansions=25)
    assert planners.make("rrtstar", iterations=40).plan(map_, goal, start, budget=both, seed=1)[0].expansions == 25
    assert planners.make("fmt", iterations=60).plan(map_, goal, start, budget=long, seed=1)[0].expansions == 60
    roadmap = planners.make("prmstar", iterations=50).plan(map_, goal, start, budget=long, seed=1)
    assert roadmap.setup_expansions == 50


def test_fmt_solves_weighted_maps():
    """Issue 15, row 20: with an infinite cost for blocked segments as its neighbour distance, FMT* solved nothing here."""
    map_ = terrain.make("grid-random-v1", size=(17, 61), density=0.3, cost_range=(1, 5), seed=0)
    goal = tuple(int(v) for v in np.argwhere(map_.free)[-1])
    field = cost_to_go(map_, goal)
    reachable = np.argwhere(field.reachable)
    starts = [tuple(int(v) for v in reachable[i]) for i in (0, len(reachable) // 3, len(reachable) // 2)]
    plan = planners.make("fmt").plan(map_, goal, starts, budget=Budget(expansions=500), seed=1)
    assert all(r.solved for r in plan.rovers), [r.message for r in plan.rovers]
    for rover in plan.rovers:
        assert_valid_path(map_, goal, rover, 0.05)  # the cost is the line integral on the true map
        assert rover.cost < 1.5 * field.cost[rover.start], (rover.start, rover.cost, field.cost[rover.start])


def test_a_worker_error_is_raised_and_the_next_plan_works():
    with pytest.raises(RuntimeError, match="unknown OMPL job kind"):
        run_jobs([Job("bogus", np.ones((4, 4)), (0.5, 0.5))])
    map_ = terrain.make("grid-random-v1", size=8, density=0.0, seed=0)
    assert planners.make("rrtconnect").plan(map_, (7, 7), (0, 0), budget=SMALL, seed=0)[0].solved


def test_without_ompl_the_toolkit_still_works(monkeypatch):
    monkeypatch.setitem(sys.modules, "ompl", None)  # `import ompl` now raises ImportError
    infos = planners.available()
    for name in NAMES:
        assert "OMPL is not installed/usable" in infos[name].error and "any_angle" in infos[name].tags
    assert infos["astar"].error == ""
    listing = CliRunner().invoke(cli, ["list"], env={"COLUMNS": "400"})
    assert listing.exit_code == 0 and "unavailable" in listing.output and "rrtstar" in listing.output
    map_ = terrain.make("grid-random-v1", size=8, density=0.0, seed=0)
    with pytest.raises(OMPLUnavailable, match="OMPL is not installed/usable"):
        planners.make("rrtstar").plan(map_, (7, 7), (0, 0))
    assert planners.make("astar").plan(map_, (7, 7), (0, 0))[0].solved


# -- the kernels ----------------------------------------------------------------------------


def test_point_and_motion_tests_against_brute_force():
    rng = np.random.default_rng(0)
    cost = np.where(rng.random((9, 11)) < 0.3, np.inf, 1.0)
    for _ in range(2000):
        point = rng.uniform((0.0, 0.0), (11.0, 9.0))
        margin = float(rng.uniform(0.0, 0.45))
        assert point_clear(cost, point[0], point[1], margin) == (clearance(cost, point) > margin)
    for _ in range(2000):
        p, q = rng.uniform((0.0, 0.0), (11.0, 9.0), size=(2, 2))
        expected = min(clearance(cost, p), clearance(cost, q)) > 0.05 and not touches_obstacle(cost, p, q)
        assert motion_clear(cost, p[0], p[1], q[0], q[1], 0.05) == expected
    squeeze = np.array([[1.0, np.inf], [np.inf, 1.0]])  # free cells meeting only at a corner
    assert not motion_clear(squeeze, 0.5, 0.5, 1.5, 1.5, 0.05)


def test_segment_cost_is_the_line_integral():
    rng = np.random.default_rng(1)
    cost = rng.uniform(1.0, 5.0, size=(7, 9))
    for _ in range(200):
        (x0, y0), (x1, y1) = rng.uniform((0.0, 0.0), (9.0, 7.0), size=(2, 2))
        t = (np.arange(100_000) + 0.5) / 100_000
        rows = np.floor(y0 + (y1 - y0) * t).astype(int)
        cols = np.floor(x0 + (x1 - x0) * t).astype(int)
        sampled = cost[rows, cols].mean() * math.hypot(x1 - x0, y1 - y0)
        assert segment_cost(cost, x0, y0, x1, y1) == pytest.approx(sampled, rel=2e-3)
    # along a shared edge a segment costs the mean of the two cells
    assert segment_cost(cost, 3.0, 1.0, 3.0, 2.0) == pytest.approx((cost[1, 2] + cost[1, 3]) / 2)


def test_cell_paths_cost_the_same_as_the_move_rule():
    map_ = terrain.make("grid-random-v1", size=20, density=0.2, cost_range=(1.0, 6.0), seed=3)
    free = np.argwhere(map_.free)
    for start, goal in ((free[0], free[-1]), (free[5], free[-40])):
        rover = AStarPlanner().plan(map_, tuple(int(v) for v in goal), tuple(int(v) for v in start))[0]
        if not rover.solved:
            continue
        centres = rover.path[:, ::-1] + 0.5
        assert polyline_cost(map_.cost, centres) == pytest.approx(path_cost(map_.cost, rover.path), rel=1e-12)
