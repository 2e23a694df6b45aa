"""Greedy rollouts and the policy metrics, against hand-made cases and a plain reference walker."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import legal_moves, random_free_cell, random_map

from learned import policy_scores as metrics
from learned.rollout import COLLISION, LOOP, SOLVED, STEP_LIMIT, failure_messages, greedy_actions, rollout
from planners.plan import Status
from terrain import path_cost, path_violation

E, S, W, N, SE, NE, SW, NW = range(8)
STEPS = [(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)]


def reference_walk(cost, actions, goal, start, max_steps):
    """One rover, step by step, with the move rule of tests/reference.py (no shared code)."""
    path, seen = [start], {start}
    cell = start
    while True:
        if cell == goal:
            return SOLVED, path
        if len(path) - 1 >= max_steps:
            return STEP_LIMIT, path
        dr, dc = STEPS[actions[cell]]
        target = (cell[0] + dr, cell[1] + dc)
        if target not in {v for v, _ in legal_moves(cost, *cell)}:
            return COLLISION, path
        path.append(target)
        if target in seen:
            return LOOP, path
        seen.add(target)
        cell = target


def test_always_east_hits_the_wall():
    cost = np.ones((3, 6))
    cost[:, 4] = np.inf  # a wall east of column 3
    actions = np.full(cost.shape, E)
    result = rollout(cost, actions, goal=(0, 5), starts=np.array([[1, 0], [2, 2]]))
    assert result.statuses == [Status.COLLISION, Status.COLLISION]
    assert result.path(0).tolist() == [[1, 0], [1, 1], [1, 2], [1, 3]]
    assert math.isinf(result.costs[0])
    assert "enters the obstacle (1, 4)" in failure_messages(cost, result)[0]


def test_leaving_the_map_and_cutting_a_corner_are_collisions():
    cost = np.ones((3, 3))
    cost[1, 2] = np.inf
    actions = np.full(cost.shape, N)
    actions[2, 1] = NE  # (2,1) -> (1,2) is an obstacle; (1,1) -> (0,2) cuts the corner of (1,2)
    actions[1, 1] = NE
    result = rollout(cost, actions, goal=(2, 2), starts=np.array([[0, 0], [1, 1]]))
    assert result.codes.tolist() == [COLLISION, COLLISION]
    assert "leaves the map" in failure_messages(cost, result)[0]
    assert "cuts an obstacle corner" in failure_messages(cost, result)[1]


def test_oscillating_policy_is_a_loop():
    cost = np.ones((4, 4))
    actions = np.full(cost.shape, S)
    actions[0, 1], actions[0, 2] = E, W  # bounce between (0,1) and (0,2)
    result = rollout(cost, actions, goal=(3, 3), starts=np.array([[0, 1], [0, 0]]))
    assert result.statuses[0] is Status.LOOP
    assert result.path(0).tolist() == [[0, 1], [0, 2], [0, 1]]
    assert result.statuses[1] is Status.COLLISION  # (0,0) runs south off the map


def test_solved_rollout_has_a_legal_path_and_its_cost():
    cost = np.array([[1.0, 2.0, 3.0], [1.0, np.inf, 1.0], [1.0, 1.0, 5.0]])
    actions = np.full(cost.shape, S)
    actions[2, 0], actions[2, 1], actions[2, 2] = E, E, N
    result = rollout(cost, actions, goal=(1, 2), starts=np.array([[0, 0], [1, 2]]))
    assert result.statuses == [Status.SOLVED, Status.SOLVED]
    path = result.path(0)
    assert path_violation(cost, path) is None
    assert path.tolist() == [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2]]
    assert result.costs[0] == pytest.approx(path_cost(cost, path), rel=1e-12)
    assert result.lengths[1] == 1 and result.costs[1] == 0.0  # a rover already at the goal


def test_step_limit():
    cost = np.ones((1, 10))
    result = rollout(cost, np.full(cost.shape, E), goal=(0, 9), starts=np.array([[0, 0], [0, 6]]), max_steps=4)
    assert result.statuses == [Status.STEP_LIMIT, Status.SOLVED]
    assert len(result.path(0)) == 5
    assert "step limit" in failure_messages(cost, result)[0]


def test_many_rovers_match_the_reference_walker_on_random_maps():
    rng = np.random.default_rng(5)
    checked = 0
    while checked < 150:
        cost = random_map(rng, max_side=14)
        goal = random_free_cell(rng, cost)
        if goal is None:
            continue
        actions = rng.integers(0, 8, size=cost.shape)
        free = np.argwhere(np.isfinite(cost))
        starts = free[rng.integers(len(free), size=6)]
        max_steps = int(rng.integers(0, 30))
        result = rollout(cost, actions, goal, starts, max_steps=max_steps)
        for k, start in enumerate(starts):
            code, path = reference_walk(cost, actions, goal, (int(start[0]), int(start[1])), max_steps)
            assert result.codes[k] == code
            assert result.path(k).tolist() == [list(p) for p in path]
            if code == SOLVED:
                assert result.costs[k] == pytest.approx(path_cost(cost, np.array(path)), rel=1e-9)
        checked += 1


def test_rollout_rejects_bad_input():
    cost = np.ones((3, 3))
    cost[1, 1] = np.inf
    with pytest.raises(ValueError, match="free cell"):
        rollout(cost, np.zeros((3, 3), dtype=int), (0, 0), np.array([[1, 1]]))
    with pytest.raises(ValueError, match="same shape"):
        rollout(cost, np.zeros((2, 3), dtype=int), (0, 0), np.array([[0, 0]]))
    with pytest.raises(ValueError, match="0..7"):
        rollout(cost, np.full((3, 3), 8), (0, 0), np.array([[0, 0]]))
    with pytest.raises(ValueError, match=r"\(8, h, w\)"):
        greedy_actions(np.zeros((4, 3, 3)))


def test_greedy_actions_take_the_lowest_index_on_ties():
    q = np.zeros((8, 1, 2))
    q[[3, 5], 0, 0] = 1.0
    q[7, 0, 1] = 2.0
    assert greedy_actions(q).tolist() == [[3, 7]]


def test_metrics_against_brute_force():
    rng = np.random.default_rng(2)
    masks = rng.integers(0, 256, size=(5, 6, 7)).astype(np.uint8)
    masks[rng.random(masks.shape) < 0.3] = 0
    labels = np.where(masks == 0, -1, 0).astype(np.int8)
    for index in np.ndindex(masks.shape):
        if masks[index]:
            labels[index] = min(a for a in range(8) if masks[index] >> a & 1)
    actions = rng.integers(0, 8, size=masks.shape)
    cells = [i for i in np.ndindex(masks.shape) if masks[i]]
    expected = sum(bool(masks[i] >> actions[i] & 1) for i in cells) / len(cells)
    assert metrics.accuracy(actions, masks) == pytest.approx(expected)
    assert metrics.strict_accuracy(actions, labels) == pytest.approx(sum(actions[i] == labels[i] for i in cells) / len(cells))
    assert metrics.accuracy(labels.clip(0), masks) == 1.0  # the canonical label is always optimal
    assert metrics.success_rate([Status.SOLVED, Status.LOOP, "solved", Status.COLLISION]) == 0.5
    assert metrics.optimal_rate(np.array([2.0, np.inf, 3.0 + 1e-12, 4.0]), np.array([2.0, 5.0, 3.0, 3.5])) == 0.5
