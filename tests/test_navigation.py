"""The discovery drive: legal steps on the true map, the right ending, the same scenario for both replanners."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csgraph

import terrain
from compare.suites.navigation import REPLANNERS, navigate
from planners import Status
from terrain import Terrain, TerrainError, move_graph, path_cost, path_violation


def exact_cost(cost: np.ndarray, start, goal) -> float:
    h, w = cost.shape
    return float(csgraph.dijkstra(move_graph(cost), indices=goal[0] * w + goal[1])[start[0] * w + start[1]])


def random_drive(seed: int):
    map_ = terrain.make(
        "grid-random-v1", size=(24, 30), density=0.3, cost_range=(1.0, 3.0) if seed % 2 else (1.0, 1.0), seed=seed
    )
    free = np.argwhere(map_.free)
    rng = np.random.default_rng(seed)
    start, goal = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=2, replace=False))
    return map_, start, goal


@pytest.mark.parametrize("replanner", REPLANNERS)
def test_drives_end_right_and_every_step_is_legal_on_the_true_map(replanner):
    reached = 0
    for seed in range(16):
        map_, start, goal = random_drive(seed)
        result = navigate(map_, start, goal, radius=3.0, unknown_cost=1.0, replanner=replanner)
        best = exact_cost(map_.cost, start, goal)
        assert tuple(result.path[0]) == start
        assert path_violation(map_.cost, result.path) is None, path_violation(map_.cost, result.path)
        assert math.isclose(result.cost, path_cost(map_.cost, result.path))
        if math.isfinite(best):
            assert result.status is Status.SOLVED, f"seed {seed}: {result.status} though a path exists"
            assert tuple(result.path[-1]) == goal
            assert result.cost >= best * (1 - 1e-12)
            reached += 1
        else:
            assert result.status is Status.NO_PATH, f"seed {seed}: {result.status} though the goal is cut off"
        assert len(result.search_expansions) == len(result.search_seconds) == result.replans + 1
        assert result.expansions == sum(result.search_expansions) > 0
    assert reached >= 8


@pytest.mark.parametrize("replanner", REPLANNERS)
def test_a_rover_that_sees_everything_drives_the_optimal_path(replanner):
    for seed in range(6):
        map_, start, goal = random_drive(seed)
        best = exact_cost(map_.cost, start, goal)
        result = navigate(map_, start, goal, radius=100.0, unknown_cost=2.0, replanner=replanner)
        assert result.replans == 0
        if math.isfinite(best):
            assert result.status is Status.SOLVED and math.isclose(result.cost, best, rel_tol=1e-9)
        else:
            assert result.status is Status.NO_PATH and len(result.path) == 1


def test_a_walled_in_goal_is_found_unreachable():
    blocked = np.zeros((15, 15), dtype=bool)
    blocked[9:14, 9:14] = True
    blocked[10:13, 10:13] = False
    map_ = Terrain.from_obstacles(blocked)
    for replanner in REPLANNERS:
        result = navigate(map_, (0, 0), (11, 11), radius=2.0, replanner=replanner)
        assert result.status is Status.NO_PATH
        assert path_violation(map_.cost, result.path) is None
        assert result.replans >= 1  # it had to come close to see the wall


def test_step_limit_and_unknown_cells_cheaper_or_dearer_than_the_map():
    map_ = Terrain(np.full((10, 40), 3.0))
    short = navigate(map_, (5, 0), (5, 39), radius=2.0, max_steps=4)
    assert short.status is Status.STEP_LIMIT and len(short.path) == 5
    for unknown_cost in (1.0, 5.0):  # 5: every sensed cell is cheaper than assumed (D* Lite re-keys)
        for replanner in REPLANNERS:
            full = navigate(map_, (5, 0), (5, 39), radius=2.0, unknown_cost=unknown_cost, replanner=replanner)
            assert full.status is Status.SOLVED and math.isclose(full.cost, 39 * 3.0)


def test_bad_arguments_are_named():
    map_ = Terrain(np.array([[1.0, np.inf], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="radius"):
        navigate(map_, (0, 0), (1, 1), radius=1.0)
    with pytest.raises(ValueError, match="unknown_cost"):
        navigate(map_, (0, 0), (1, 1), unknown_cost=0.5)
    with pytest.raises(ValueError, match="replanner"):
        navigate(map_, (0, 0), (1, 1), replanner="rrt")
    with pytest.raises(ValueError, match="max_steps"):
        navigate(map_, (0, 0), (1, 1), max_steps=0)
    with pytest.raises(TerrainError, match="goal .* on an obstacle"):
        navigate(map_, (0, 0), (0, 1))
    with pytest.raises(TerrainError, match="start .* outside"):
        navigate(map_, (3, 0), (1, 1))
    with pytest.raises(TypeError, match="Terrain"):
        navigate(map_.cost, (0, 0), (1, 1))
