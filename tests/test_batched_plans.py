"""K rovers as arrays: the batched Plan, its compiled builders and the harness's batched judge, against plain references."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from reference import networkx_costs_to, random_map

import planners
import terrain
from compare.execution.worker import plan_problem
from compare.results.metrics import MapContext, length_and_turning, score_plan, score_rover
from planners import STATUSES, Plan, RoverBatch, RoverPlan, Status
from planners.seeds import rover_seeds
from terrain.moves import pairwise_sum, path_cost, path_costs


def _numpy_path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    """The move rule's path cost summed by numpy (how costs were computed before the compiled kernels)."""
    if len(path) < 2:
        return 0.0
    cells = cost[path[:, 0], path[:, 1]]
    lengths = np.where(np.all(path[1:] != path[:-1], axis=1), math.sqrt(2.0), 1.0)
    return float(np.sum(lengths * 0.5 * (cells[1:] + cells[:-1])))


def test_pairwise_sum_is_numpy_sum_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    for n in [*range(0, 300), 511, 512, 513, 1000, 4097, 70_001]:
        values = rng.random(n + 9) * rng.choice([1e-3, 1.0, 1e6])
        assert pairwise_sum(values, 0, n) == np.sum(values[:n])
        assert pairwise_sum(values, 9, n) == np.sum(values[9 : 9 + n])  # from an offset, as for a ragged array


def test_path_costs_of_a_ragged_array_equal_numpy_and_fsum() -> None:
    rng = np.random.default_rng(1)
    cost = rng.uniform(1.0, 9.0, size=(40, 40))
    moves = np.array([(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)])
    paths = [np.clip(np.cumsum(moves[rng.integers(0, 8, size=int(n))], axis=0) + 20, 0, 39) for n in rng.integers(0, 400, size=60)]
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in paths])])
    costs = path_costs(cost, np.concatenate(paths), offsets)
    for path, got in zip(paths, costs):
        assert got == _numpy_path_cost(cost, path) == path_cost(cost, path)
        steps = [(math.sqrt(2.0) if (a != b).all() else 1.0) * 0.5 * (cost[tuple(a)] + cost[tuple(b)]) for a, b in zip(path[:-1], path[1:])]
        assert got == pytest.approx(math.fsum(steps), rel=1e-12, abs=0.0)


def test_rover_seeds_are_seedsequence_spawns() -> None:
    for seed in [0, 1, 2**31 + 7, 2**32, 2**64 + 5, 2**130 + 11]:
        for count in [0, 1, 9, 300]:
            children = np.random.SeedSequence(seed).spawn(count)
            expected = [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]
            assert rover_seeds(seed, count).tolist() == expected


def test_dijkstra_batch_equals_one_walk_per_rover_and_networkx() -> None:
    rng = np.random.default_rng(2)
    for _ in range(15):
        cost = random_map(rng, max_side=30)
        world = terrain.Terrain(cost)
        free = np.argwhere(world.free)
        if len(free) < 2:
            continue
        goal = tuple(int(v) for v in free[rng.integers(len(free))])
        starts = free[rng.integers(0, len(free), size=200)]  # repeats, the goal itself and unreachable cells included
        plan = planners.make("dijkstra").plan(world, goal, starts)
        field = planners.dijkstra.cost_to_go(world, goal)
        exact = networkx_costs_to(cost, goal)
        for k, start in enumerate(starts):
            rover = plan.rovers[k]
            path = field.path_from(tuple(start))
            if path is None:
                assert rover.status is Status.NO_PATH and len(rover.path) == 0 and math.isinf(rover.cost)
                assert math.isinf(exact[tuple(start)])
                continue
            assert rover.status is Status.SOLVED
            np.testing.assert_array_equal(rover.path, path)
            assert rover.cost == _numpy_path_cost(cost, path)
            assert rover.cost == pytest.approx(exact[tuple(start)], rel=1e-9)


def test_invalid_starts_keep_their_places_in_the_batch() -> None:
    world = terrain.make("grid-rects-v1", size=24, seed=3)
    free, blocked = np.argwhere(world.free), np.argwhere(~world.free)
    goal = tuple(int(v) for v in free[0])
    starts = np.array([free[5], blocked[0], free[9], (-1, 3), (2, 99), free[11]])
    for name in ("dijkstra", "astar", "dstar_lite"):
        plan = planners.make(name).plan(world, goal, starts)
        alone = [planners.make(name).plan(world, goal, start).rovers[0] for start in starts[[0, 2, 5]]]
        assert plan.statuses[1] is plan.statuses[3] is plan.statuses[4] is Status.INVALID
        assert "on an obstacle" in plan.rovers[1].message and "outside the map" in plan.rovers[3].message
        for got, expected in zip([plan.rovers[i] for i in (0, 2, 5)], alone):
            assert got.status is expected.status and got.cost == expected.cost
            np.testing.assert_array_equal(got.path, expected.path)
        assert [len(plan.batch.path(i)) for i in (1, 3, 4)] == [0, 0, 0]


def test_the_per_rover_view_is_made_on_demand_and_not_pickled() -> None:
    world = terrain.make("grid-rects-v1", size=32, seed=4)
    free = np.argwhere(world.free)
    plan = planners.make("dijkstra").plan(world, tuple(free[0]), free[1:300])
    assert "rovers" not in plan.__dict__
    first = plan.rovers[7]
    assert "rovers" in plan.__dict__ and first is plan.rovers[7]
    clone = pickle.loads(pickle.dumps(plan))
    assert "rovers" not in clone.__dict__
    np.testing.assert_array_equal(clone.batch.points, plan.batch.points)
    assert [r.cost for r in clone.rovers] == [r.cost for r in plan.rovers]
    packed = RoverBatch.from_rovers(list(plan.rovers))
    for name in ("starts", "codes", "costs", "offsets", "points", "expansions", "samples"):
        np.testing.assert_array_equal(getattr(packed, name), getattr(plan.batch, name))


def test_from_rovers_keeps_float_cells_for_the_judge_and_refuses_bad_shapes() -> None:
    floats = RoverBatch.from_rovers([RoverPlan((0, 0), Status.SOLVED, np.array([[0.0, 0.0], [0.0, 1.0]]), 1.0)])
    assert floats.points.dtype == np.float64
    with pytest.raises(ValueError, match="rover 1's path has shape"):
        RoverBatch.from_rovers([RoverPlan((0, 0), Status.NO_PATH), RoverPlan((0, 0), Status.SOLVED, np.zeros(3), 1.0)])


def _mixed_plan(world: terrain.Terrain, goal: tuple[int, int], starts: np.ndarray) -> Plan:
    """Good, corner-cutting, short, wrong-start, empty and failed paths, each as a planner might return them."""
    field = planners.dijkstra.cost_to_go(world, goal)
    rovers = []
    for k, start in enumerate(starts):
        path = field.path_from(tuple(start))
        kind = k % 5
        if kind == 1:
            rovers.append(RoverPlan(tuple(start), Status.SOLVED, path[:-1], 0.0))
        elif kind == 2:
            rovers.append(RoverPlan(tuple(start), Status.SOLVED, path[::-1], 0.0, message="reversed"))
        elif kind == 3:
            rovers.append(RoverPlan(tuple(start), Status.LOOP, path, message="went round"))
        elif kind == 4:
            jump = np.vstack([path[:1], path[-1:]])
            rovers.append(RoverPlan(tuple(start), Status.SOLVED, jump, 1.0))
        else:
            rovers.append(RoverPlan(tuple(start), Status.SOLVED, path, 0.0))
    return Plan("mixed", goal, RoverBatch.from_rovers(rovers), 0.0, 0.0)


def test_the_batched_judge_equals_the_judge_of_each_rover() -> None:
    world = terrain.make("grid-random-v1", size=(21, 33), density=0.2, cost_range=(1.0, 4.0), seed=5)
    free = np.argwhere(world.free)
    goal = tuple(int(v) for v in free[len(free) // 2])
    field = planners.dijkstra.cost_to_go(world, goal)
    starts = free[field.reachable[free[:, 0], free[:, 1]]][::7][:60]
    optima = field.cost[starts[:, 0], starts[:, 1]]
    context = MapContext.of(world)
    mixed, any_angle = _mixed_plan(world, goal, starts), planners.make("theta_star").plan(world, goal, starts)
    for plan in (mixed, any_angle):
        scored = score_plan(context, plan, starts, optima)
        for k, rover in enumerate(plan.rovers):
            assert scored.row(k) == score_rover(context, rover, goal, float(optima[k]), plan.any_angle)
    mixed_scores = score_plan(context, mixed, starts, optima)
    assert mixed_scores.success.tolist() == [k % 5 == 0 for k in range(len(starts))]
    assert "reversed; the path starts at" in mixed_scores.message[2] and mixed_scores.message[3] == "went round"
    assert score_plan(context, any_angle, starts, optima).success.all()


def test_the_worker_names_what_is_wrong_with_a_plan() -> None:
    world = terrain.make("grid-rects-v1", size=16, seed=6)
    free = np.argwhere(world.free)
    plan = planners.make("dijkstra").plan(world, tuple(free[0]), free[1:5])
    assert plan_problem(plan, 4) == ""
    assert "not a planners.Plan" in plan_problem(None, 4)
    assert "starts has shape (4, 2), not (5, 2)" in plan_problem(plan, 5)
    bad_codes = RoverBatch.build(plan.batch.starts, np.full(4, len(STATUSES)), plan.batch.costs, plan.batch.offsets, plan.batch.points)
    assert "status codes" in plan_problem(Plan("x", plan.goal, bad_codes, 0.0, 0.0), 4)
    assert "setup_seconds" in plan_problem(Plan("x", plan.goal, plan.batch, float("nan"), 0.0), 4)
    short = RoverBatch.build(plan.batch.starts, plan.batch.codes, plan.batch.costs, plan.batch.offsets, plan.batch.points[:-1])
    assert "offsets say" in plan_problem(Plan("x", plan.goal, short, 0.0, 0.0), 4)


def test_judged_lengths_turns_and_clearances_are_those_of_each_path() -> None:
    world = terrain.make("grid-random-v1", size=(30, 41), density=0.25, cost_range=(1.0, 3.0), seed=7)
    free = np.argwhere(world.free)
    goal = tuple(int(v) for v in free[len(free) // 3])
    field = planners.dijkstra.cost_to_go(world, goal)
    starts = free[field.reachable[free[:, 0], free[:, 1]]][::5]
    plan = planners.make("dijkstra").plan(world, goal, starts)
    context = MapContext.of(world)
    scored = score_plan(context, plan, starts, field.cost[starts[:, 0], starts[:, 1]])
    assert scored.success.all()
    for k in range(len(starts)):
        cells = plan.batch.path(k)
        length, turning = length_and_turning(np.ascontiguousarray(cells[:, ::-1] + 0.5))
        assert (scored.length_cells[k], scored.smoothness[k]) == (length, turning)
        assert scored.cost[k] == _numpy_path_cost(world.cost, cells)
        assert scored.clearance[k] == context.clearance[cells[:, 0], cells[:, 1]].min()


def test_learned_failure_messages_are_made_when_read() -> None:
    world = terrain.make("grid-rects-v1", size=32, seed=8)
    free = np.argwhere(world.free)
    # rollouts of at most 3 steps: the rovers farther than that from the goal fail, whatever the weights
    plan = planners.make("vin", max_steps=3).plan(world, tuple(free[0]), free[1::9])
    failed = [k for k, status in enumerate(plan.statuses) if status is not Status.SOLVED]
    assert failed and sorted(plan.batch.messages) == failed and not isinstance(plan.batch.messages, dict)
    assert all(plan.rovers[k].message for k in failed)
    assert plan_problem(plan, len(free[1::9])) == ""
    listed = Plan("x", plan.goal, RoverBatch.build(plan.batch.starts, plan.batch.codes, plan.batch.costs, plan.batch.offsets,
                                                   plan.batch.points, messages=["no"]), 0.0, 0.0)  # fmt: skip
    assert "not a mapping" in plan_problem(listed, len(free[1::9]))
