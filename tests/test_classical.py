"""Dijkstra and A* against independent references on hundreds of random maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import legal_moves, networkx_costs_to, random_free_cell, random_map
from scipy.sparse import csgraph

import planners
from planners.base import BudgetExhausted
from planners.dijkstra import cost_to_go
from planners.kernels.search import optimal_action_masks
from terrain import Terrain, move_graph, path_cost, path_violation
from terrain.moves import padded_offsets

REL = 1e-9


def scipy_costs_to(cost: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    h, w = cost.shape
    return csgraph.dijkstra(move_graph(cost), indices=goal[0] * w + goal[1]).reshape(h, w)


def random_queries(seed: int, count: int):
    rng = np.random.default_rng(seed)
    while count:
        cost = random_map(rng)
        goal = random_free_cell(rng, cost)
        if goal is None:
            continue
        starts = [random_free_cell(rng, cost) for _ in range(4)]
        count -= 1
        yield cost, goal, starts


@pytest.mark.parametrize("chunk", range(4))
def test_dijkstra_field_matches_scipy_on_random_maps(chunk):
    for cost, goal, _ in random_queries(seed=100 + chunk, count=75):
        field = cost_to_go(Terrain(cost), goal)
        expected = scipy_costs_to(cost, goal)
        assert np.array_equal(np.isfinite(field.cost), np.isfinite(expected))
        finite = np.isfinite(expected)
        np.testing.assert_allclose(field.cost[finite], expected[finite], rtol=REL)


def test_move_graph_matches_plain_reference():
    """The sparse graph the checks rely on is itself checked against a plain loop."""
    for cost, goal, _ in random_queries(seed=7, count=40):
        expected = networkx_costs_to(cost, goal)
        got = scipy_costs_to(cost, goal)
        assert np.array_equal(np.isfinite(got), np.isfinite(expected))
        np.testing.assert_allclose(got[np.isfinite(got)], expected[np.isfinite(expected)], rtol=REL)


@pytest.mark.parametrize("name", ["astar", "dijkstra"])
@pytest.mark.parametrize("chunk", range(3))
def test_planner_costs_are_optimal_and_paths_legal(name, chunk):
    planner = planners.make(name)
    for cost, goal, starts in random_queries(seed=200 + chunk, count=80):
        terrain = Terrain(cost)
        expected = networkx_costs_to(cost, goal) if chunk == 0 else scipy_costs_to(cost, goal)
        plan = planner.plan(terrain, goal, starts)
        for start, rover in zip(starts, plan.rovers):
            best = expected[start]
            if not math.isfinite(best):
                assert rover.status is planners.Status.NO_PATH
                assert rover.cost == math.inf and len(rover.path) == 0
                continue
            assert rover.status is planners.Status.SOLVED
            assert path_violation(cost, rover.path) is None
            assert tuple(rover.path[0]) == start and tuple(rover.path[-1]) == goal
            assert math.isclose(rover.cost, best, rel_tol=REL)
            assert math.isclose(rover.cost, path_cost(cost, rover.path), rel_tol=REL)


def test_every_step_obeys_the_plain_move_rule():
    """Paths checked step by step with the independent reference, not path_violation."""
    planner = planners.make("astar")
    for cost, goal, starts in random_queries(seed=300, count=60):
        for rover in planner.plan(Terrain(cost), goal, starts).rovers:
            if not rover.solved:
                continue
            total = 0.0
            for u, v in zip(map(tuple, rover.path[:-1]), map(tuple, rover.path[1:])):
                moves = dict(legal_moves(cost, *u))
                assert v in moves, f"illegal step {u} -> {v}"
                total += moves[v]
            assert math.isclose(total, rover.cost, rel_tol=REL)


def test_action_masks_hold_exactly_the_optimal_moves():
    for cost, goal, _ in random_queries(seed=400, count=60):
        field = cost_to_go(Terrain(cost), goal)
        expected = scipy_costs_to(cost, goal)
        for r, c in np.argwhere(np.isfinite(expected)):
            optimal = set()
            for action, (dr, dc) in enumerate([(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)]):
                moves = dict(legal_moves(cost, r, c))
                v = (r + dr, c + dc)
                if v in moves and math.isclose(moves[v] + expected[v], expected[r, c], rel_tol=1e-12, abs_tol=1e-12):
                    optimal.add(action)
            if (r, c) == goal:
                optimal = set()
            got = {a for a in range(8) if field.action_mask[r, c] >> a & 1}
            assert got == optimal, f"cell {(r, c)}: mask {sorted(got)}, optimal {sorted(optimal)}"
            canonical = field.canonical_action[r, c]
            assert canonical == (min(optimal) if optimal else -1)


def test_weighted_ties_are_kept_in_the_mask():
    """On an open uniform grid the goal two cells south-east ties E-then-SE with SE-then-E."""
    field = cost_to_go(Terrain(np.ones((5, 5))), (2, 3))
    mask = field.action_mask[1, 1]
    assert {a for a in range(8) if mask >> a & 1} == {0, 4}  # E and SE both optimal


def test_unreachable_goal_and_one_row_maps():
    cost = np.array([[1.0, 1.0, np.inf, 1.0, 1.0]])
    for name in ("astar", "dijkstra"):
        plan = planners.make(name).plan(Terrain(cost), (0, 4), [(0, 0), (0, 3), (0, 4)])
        assert plan.statuses == [planners.Status.NO_PATH, planners.Status.SOLVED, planners.Status.SOLVED]
        assert plan[1].cost == 1.0 and plan[2].cost == 0.0 and len(plan[2].path) == 1


def test_no_corner_cutting_forces_a_detour():
    blocked = np.zeros((2, 2), dtype=bool)
    blocked[0, 1] = True
    plan = planners.make("astar").plan(Terrain.from_obstacles(blocked), (0, 0), (1, 1))
    assert [tuple(p) for p in plan[0].path] == [(1, 1), (1, 0), (0, 0)]
    assert plan[0].cost == 2.0


def test_bad_queries_are_invalid_or_errors():
    terrain = Terrain(np.array([[1.0, np.inf], [1.0, 1.0]]))
    astar = planners.make("astar")
    plan = astar.plan(terrain, (1, 1), [(0, 1), (5, 5), (0, 0)])
    assert plan.statuses == [planners.Status.INVALID, planners.Status.INVALID, planners.Status.SOLVED]
    assert "obstacle" in plan[0].message and "outside" in plan[1].message
    with pytest.raises(ValueError, match="on an obstacle"):
        astar.plan(terrain, (0, 1), (0, 0))
    with pytest.raises(ValueError, match="outside"):
        astar.plan(terrain, (2, 0), (0, 0))
    with pytest.raises(ValueError, match="pair of integers"):
        astar.plan(terrain, (0.5, 0), (0, 0))


def test_expansion_budget_gives_timeout_and_unlimited_solves():
    terrain = Terrain(np.ones((30, 30)))
    for name in ("astar", "dijkstra"):
        planner = planners.make(name)
        tight = planner.plan(terrain, (29, 29), (0, 0), budget=planners.Budget(expansions=5))
        assert tight.statuses == [planners.Status.TIMEOUT]
        assert planner.plan(terrain, (29, 29), (0, 0), budget=planners.Budget(seconds=30)).statuses == [planners.Status.SOLVED]


def test_astar_expands_less_than_the_whole_map_on_an_open_grid():
    """The heuristic is doing its job: a straight query expands about its own length."""
    rover = planners.make("astar").plan(Terrain(np.ones((50, 50))), (25, 49), (25, 0))[0]
    assert rover.solved and rover.expansions <= 60


def test_same_call_gives_identical_bytes():
    rng = np.random.default_rng(5)
    cost = random_map(rng, max_side=30, weighted=True)
    goal = random_free_cell(rng, cost)
    starts = [random_free_cell(rng, cost) for _ in range(10)]
    for name in ("astar", "dijkstra"):
        planner = planners.make(name)
        a, b = planner.plan(Terrain(cost), goal, starts), planner.plan(Terrain(cost), goal, starts)
        for x, y in zip(a.rovers, b.rovers):
            assert x.status == y.status and np.array_equal(x.path, y.path) and x.expansions == y.expansions


def uniform_fields(seed: int, count: int, sides: tuple[int, int]):
    """(map, goal) pairs on uniform maps (cost 1 or 3 on every free cell) of random shape and density."""
    rng = np.random.default_rng(seed)
    while count:
        h, w = (int(v) for v in rng.integers(sides[0], sides[1] + 1, size=2))
        cost = np.full((h, w), float(rng.choice([1.0, 3.0])))
        cost[rng.random((h, w)) < rng.choice([0.0, 0.1, 0.25, 0.4])] = np.inf
        goal = random_free_cell(rng, cost)
        if goal is not None:
            count -= 1
            yield Terrain(cost), goal


@pytest.mark.parametrize(("seed", "count", "sides"), [(300, 300, (1, 30)), (5, 300, (2, 30)), (301, 4, (200, 260))])
def test_two_queue_search_is_identical_to_the_heap(seed, count, sides):
    """Costs, expansions, action masks and canonical paths, bit for bit, on uniform maps (the large maps have
    more cells than one budget chunk, so a time budget resumes the search)."""
    for world, goal in uniform_fields(seed, count, sides):
        heap, queues = cost_to_go(world, goal, queue="heap"), cost_to_go(world, goal, queue="two_queue")
        assert queues.masks is not None and heap.masks is None and np.array_equal(queues.dist, heap.dist)
        assert queues.expansions == heap.expansions == int(np.count_nonzero(heap.reachable))
        general = optimal_action_masks(heap.padded, padded_offsets(world.shape[1]), world.shape, heap.scale, heap.dist)
        assert np.array_equal(queues.action_mask, general)
        for ours, theirs in zip(vars(queues.paths()).values(), vars(heap.paths()).values()):
            assert np.array_equal(ours, theirs)
        resumed = cost_to_go(world, goal, planners.Budget(seconds=60), queue="two_queue")
        assert np.array_equal(resumed.dist, heap.dist) and resumed.expansions == heap.expansions
        assert np.array_equal(resumed.action_mask, general)
        for queue in ("heap", "two_queue"):  # a budget of exactly the cells to settle is enough for both
            assert cost_to_go(world, goal, planners.Budget(expansions=heap.expansions), queue=queue).expansions == heap.expansions


def test_weighted_maps_keep_the_heap_and_budgets_end_both_searches():
    weighted = Terrain(np.array([[1.0, 2.0], [1.0, 1.0]]))
    assert cost_to_go(weighted, (0, 0)).masks is None
    with pytest.raises(ValueError, match="uniform-cost map"):
        cost_to_go(weighted, (0, 0), queue="two_queue")
    for queue in ("heap", "two_queue"):
        with pytest.raises(BudgetExhausted, match="settled 10 cells"):
            cost_to_go(Terrain(np.ones((9, 9))), (4, 4), planners.Budget(expansions=10), queue=queue)
